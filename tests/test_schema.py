"""The AutoRigAPI schema: its files agree with their source, it ships, and a process that never
imports usd_autorig finds it (and its values on a rigged SkelRoot) through PXR_PLUGINPATH_NAME."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from pxr import Sdf, Usd

import usd_autorig
from usd_autorig import autorigapi
from usd_autorig.pipeline import rig, rig_file
from usd_autorig.read import open_stage
from usd_autorig.write import RigRecord, write_rig

REPO = Path(__file__).resolve().parent.parent
SCHEMAS = REPO / "schemas"
EXAMPLE = REPO / "examples" / "capsule_hero.usda"
GENERATOR = Path(Usd.__file__).parent / "usdGenSchema.py"

# Reads an output in a process that has only the plugin path: prints what USD says about it.
READER = r"""
import json, sys
from pxr import Usd, UsdSkel
out = {"imported": "usd_autorig" in sys.modules}
definition = Usd.SchemaRegistry().FindAppliedAPIPrimDefinition("AutoRigAPI")
out["defined"] = definition is not None
out["properties"] = sorted(definition.GetPropertyNames()) if definition else []
out["can_only_apply_to"] = list(Usd.SchemaRegistry.GetAPISchemaCanOnlyApplyToTypeNames("AutoRigAPI"))
if len(sys.argv) > 1:
    stage = Usd.Stage.Open(sys.argv[1])
    roots = [p for p in stage.Traverse() if p.IsA(UsdSkel.Root)]
    out["roots"] = []
    for root in roots:
        skel = UsdSkel.BindingAPI(root).GetSkeletonRel().GetTargets()[0]
        values = {}
        for name in (definition.GetPropertyNames() if definition else []):
            attr = root.GetAttribute(name)
            value = attr.Get()
            values[name] = {"authored": attr.HasAuthoredValue(),
                            "value": list(value) if hasattr(value, "__len__") and not isinstance(value, str) else value}
        out["roots"].append({"path": str(root.GetPath()), "has_api": root.HasAPI("AutoRigAPI"),
                             "applied": list(root.GetAppliedSchemas()), "values": values,
                             "joints": len(UsdSkel.Skeleton(stage.GetPrimAtPath(skel)).GetJointsAttr().Get())})
print(json.dumps(out))
"""


def _fresh_read(path=None, plugin_path=True):
    """Run READER in a new interpreter with a bare environment: no PYTHONPATH, so usd_autorig cannot
    be what registers the schema there."""
    env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "HOME": os.environ.get("HOME", "/tmp")}
    if plugin_path:
        env["PXR_PLUGINPATH_NAME"] = autorigapi.plugin_folder()
    args = [sys.executable, "-c", READER] + ([str(path)] if path else [])
    done = subprocess.run(args, capture_output=True, text=True, env=env, timeout=300, cwd="/")
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def _declared(layer_path: Path) -> dict:
    """{property: (type, variability, default)} of the AutoRigAPI class in a schema layer."""
    layer = Sdf.Layer.FindOrOpen(str(layer_path))
    spec = layer.GetPrimAtPath("/AutoRigAPI")
    assert spec, f"{layer_path}: no AutoRigAPI class"
    out = {}
    for prop in spec.properties:
        default = prop.default
        out[prop.name] = (str(prop.typeName), str(prop.variability),
                          list(default) if hasattr(default, "__len__") and not isinstance(default, str) else default)
    return out


def test_generated_schema_declares_what_the_source_declares():
    source = _declared(SCHEMAS / "schema.usda")
    assert source == _declared(SCHEMAS / "generatedSchema.usda")
    assert all(name.startswith("autorig:") for name in source)
    assert {"autorig:version", "autorig:namingProfile", "autorig:upAxis", "autorig:upSource",
            "autorig:forwardAxis", "autorig:forwardSource", "autorig:inputLayer", "autorig:inputSha256",
            "autorig:jointConfidence", "autorig:confidence", "autorig:warnings"} <= set(source)
    info = json.loads("".join(line for line in (SCHEMAS / "plugInfo.json").read_text().splitlines(True)
                              if not line.lstrip().startswith("#")))
    (plugin,) = info["Plugins"]
    assert plugin["Name"] == autorigapi.PLUGIN_NAME and plugin["Type"] == "resource"
    types = plugin["Info"]["Types"]
    (entry,) = [t for t in types.values() if t["schemaIdentifier"] == "AutoRigAPI"]
    assert entry["schemaKind"] == "singleApplyAPI" and entry["apiSchemaCanOnlyApplyTo"] == ["SkelRoot"]


def test_generated_files_are_what_usdGenSchema_makes(tmp_path):
    if not GENERATOR.is_file():
        pytest.skip(f"usdGenSchema is not shipped with this pxr ({GENERATOR} missing)")
    pytest.importorskip("jinja2", reason="usdGenSchema needs jinja2")
    for name in ("schema.usda", "generatedSchema.usda", "plugInfo.json"):
        shutil.copy(SCHEMAS / name, tmp_path / name)
    # --validate: fails if regenerating would change either file.
    done = subprocess.run([sys.executable, str(GENERATOR), "--validate", "-q", "schema.usda", "."],
                          cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr


def test_schema_unknown_without_plugin_path():
    # The control for the tests below: a bare process does not know AutoRigAPI by itself.
    assert _fresh_read(plugin_path=False)["defined"] is False


def test_import_registers_the_schema():
    code = "import usd_autorig; from pxr import Usd; print(Usd.SchemaRegistry().FindAppliedAPIPrimDefinition('AutoRigAPI') is not None)"
    env = {k: v for k, v in os.environ.items() if k != "PXR_PLUGINPATH_NAME"}
    env["PYTHONPATH"] = str(REPO)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert done.stdout.strip() == "True", done.stderr


def test_rigged_example_carries_autorigapi_found_without_importing_us(tmp_path):
    out = tmp_path / "hero_rig.usda"
    (result,), _ = rig_file(str(EXAMPLE), str(out))
    seen = _fresh_read(out)
    assert seen["imported"] is False and seen["defined"] is True
    assert seen["can_only_apply_to"] == ["SkelRoot"]
    (root,) = seen["roots"]
    assert root["path"] == "/CapsuleHero/Geo" and root["has_api"] and "AutoRigAPI" in root["applied"]
    values = {name.split(":", 1)[1]: v["value"] for name, v in root["values"].items()}
    authored = {name.split(":", 1)[1] for name, v in root["values"].items() if v["authored"]}
    assert values["version"] == usd_autorig.__version__
    assert values["namingProfile"] == "mixamo"
    assert values["inputSha256"] == hashlib.sha256(EXAMPLE.read_bytes()).hexdigest()
    assert (out.parent / values["inputLayer"]).resolve() == EXAMPLE.resolve()
    assert np.allclose(values["upAxis"], result.frame.up) and values["upSource"] == result.frame.up_source
    assert np.allclose(values["forwardAxis"], result.frame.forward)
    assert values["forwardSource"] == result.frame.forward_source
    assert values["warnings"] == list(result.warnings)
    if result.confidence is None:
        # The pipeline has not measured it: left at the schema's fallbacks, not invented.
        assert "jointConfidence" not in authored and "confidence" not in authored
    else:
        assert len(values["jointConfidence"]) == root["joints"]
        assert values["confidence"] == pytest.approx(min(result.confidence))


def test_confidence_and_warnings_written_in_joint_order(tmp_path):
    stage = open_stage(str(EXAMPLE))
    r = rig(stage)
    joints = len(r.skeleton.names)
    confidence = np.linspace(0.25, 1.0, joints).astype(np.float32)
    record = RigRecord(up=r.frame.up, up_source="given", forward=r.frame.forward, forward_source="given",
                       joint_confidence=confidence, confidence=0.25, warnings=("left hand: low confidence",))
    out = tmp_path / "hero_rig.usdc"
    write_rig(stage, str(EXAMPLE), str(out), r.character, r.skeleton, r.weights, record=record, profile="ue5")
    (root,) = _fresh_read(out)["roots"]
    values = {name.split(":", 1)[1]: v["value"] for name, v in root["values"].items()}
    assert root["joints"] == joints
    assert np.array_equal(np.asarray(values["jointConfidence"], dtype=np.float32), confidence)
    assert values["confidence"] == 0.25 and values["upSource"] == "given"
    assert values["warnings"] == ["left hand: low confidence"] and values["namingProfile"] == "ue5"


def test_wrong_confidence_length_refused(tmp_path):
    stage = open_stage(str(EXAMPLE))
    r = rig(stage)
    out = tmp_path / "hero_rig.usda"
    with pytest.raises(usd_autorig.RigFailure, match="joint confidences for 27 joints"):
        write_rig(stage, str(EXAMPLE), str(out), r.character, r.skeleton, r.weights,
                  record=RigRecord(joint_confidence=np.ones(3)))
    assert not out.exists()


def test_plugin_path_printed_by_cli():
    done = subprocess.run([sys.executable, "-m", "usd_autorig.cli", "--plugin-path"], capture_output=True, text=True,
                          env={**os.environ, "PYTHONPATH": str(REPO)}, timeout=300)
    assert done.returncode == 0, done.stderr
    assert (Path(done.stdout.strip()) / "plugInfo.json").is_file()
    assert Path(done.stdout.strip()).resolve() == SCHEMAS.resolve()


def test_installed_package_carries_every_schema_file():
    # The wheel maps schemas/ to usd_autorig/schemas, where plugin_folder() looks first.
    setuptools = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert setuptools["package-dir"]["usd_autorig.schemas"] == "schemas"
    assert "usd_autorig.schemas" in setuptools["packages"]
    shipped = set(setuptools["package-data"]["usd_autorig.schemas"])
    assert {p.name for p in SCHEMAS.iterdir() if p.is_file()} <= shipped
