"""The AutoRigAPI schema (schemas/schema.usda): where its USD plugin lives, registering it, and
authoring it on a SkelRoot.

The schema is codeless: USD learns it from ``plugInfo.json`` and ``generatedSchema.usda``, found
through ``Plug.Registry().RegisterPlugins`` (done when ``usd_autorig`` is imported) or through
``PXR_PLUGINPATH_NAME`` naming :func:`plugin_folder` (for usdview and DCCs that never import us).
USD builds its schema registry once, on first use: a process that opened a stage before importing
``usd_autorig`` does not see the schema in it (set PXR_PLUGINPATH_NAME there).  Writing does not
depend on that: the schema is applied and its attributes authored by name and type, so OUT is the
same bytes either way.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass

# numpy and pxr are imported where used: ``import usd_autorig`` registers the schema and stays light.
SCHEMA = "AutoRigAPI"
PLUGIN_NAME = "usdAutoRig"
# Read in 1 MiB blocks: an input file may be large (a usdz of textures).
_HASH_BLOCK = 1 << 20


@dataclass(frozen=True)
class RigRecord:
    """What AutoRigAPI records about one rig besides the tool, the profile and the input."""

    up: np.ndarray | None = None  # world-space unit vectors
    up_source: str = ""
    forward: np.ndarray | None = None
    forward_source: str = ""
    joint_confidence: np.ndarray | None = None  # (J,) in the Skeleton's joint order
    confidence: float | None = None
    warnings: tuple[str, ...] = ()


def plugin_folder() -> str | None:
    """The folder holding the schema's plugInfo.json: ``usd_autorig/schemas`` in an installed
    package, the top-level ``schemas/`` in a source checkout; None if neither has it."""
    here = os.path.dirname(os.path.abspath(__file__))
    for folder in (os.path.join(here, "schemas"), os.path.join(os.path.dirname(here), "schemas")):
        if os.path.isfile(os.path.join(folder, "plugInfo.json")):
            return folder
    return None


def register() -> bool:
    """Tell USD's plugin registry about the schema; False if the plugin folder is missing."""
    folder = plugin_folder()
    if folder is None:
        return False
    from pxr import Plug

    Plug.Registry().RegisterPlugins(folder)
    return True


def file_sha256(path: str) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(_HASH_BLOCK):
            digest.update(block)
    return digest.hexdigest()


def author(prim, *, version: str, profile: str, input_layer: str, input_sha256: str,
           record: RigRecord | None, joint_count: int, where: str) -> None:
    """Apply AutoRigAPI to the SkelRoot ``prim`` and author its values (those known)."""
    import numpy as np
    from pxr import Gf, Sdf, Vt

    from .errors import RigFailure

    # AddAppliedSchema, not ApplyAPI: the same edit, without needing the schema registered here.
    prim.AddAppliedSchema(SCHEMA)
    names = Sdf.ValueTypeNames

    def put(name, type_name, value):
        attr = prim.CreateAttribute(f"autorig:{name}", type_name, False, Sdf.VariabilityUniform)
        attr.Set(value)

    put("version", names.String, version)
    put("namingProfile", names.String, profile)
    put("inputLayer", names.String, input_layer)
    put("inputSha256", names.String, input_sha256)
    if record is None:
        return
    for axis, vector, source in (("up", record.up, record.up_source), ("forward", record.forward, record.forward_source)):
        if vector is not None:
            put(f"{axis}Axis", names.Vector3d, Gf.Vec3d(*(float(c) for c in vector)))
            put(f"{axis}Source", names.String, source)
    if record.joint_confidence is not None:
        confidence = np.asarray(record.joint_confidence, dtype=np.float32).ravel()
        if len(confidence) != joint_count:
            raise RigFailure(f"{where}: {len(confidence)} joint confidences for {joint_count} joints")
        put("jointConfidence", names.FloatArray, Vt.FloatArray.FromNumpy(confidence))
    if record.confidence is not None:
        put("confidence", names.Float, float(record.confidence))
    put("warnings", names.StringArray, Vt.StringArray(list(record.warnings)))
