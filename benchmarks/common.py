"""Helpers shared by the benchmarks: where the ground truth lives, what it holds, how it is read.

The ground-truth folder (``shared/assets``, described by its FORMAT.md) sits beside the repository:
``<repo>/../shared/assets``, resolved from this file so the benchmarks run from any directory.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from usd_autorig import template

REPO_ROOT = Path(__file__).resolve().parent.parent
SHARED_ASSETS = REPO_ROOT.parent / "shared" / "assets"
SHARED_MISSING = (
    "../shared/assets not found: shared ground-truth tests need the project's shared folder beside the repo"
)

UP_VECTORS = {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0), "Z": (0.0, 0.0, 1.0)}


@dataclass(frozen=True)
class Asset:
    """One ground-truth character: NAME.usda, NAME.joints.json and (optionally) NAME.weights.npz."""

    name: str
    usda: Path
    joints_json: Path
    weights: Path | None = None
    variant_of: str | None = None  # set for generated variants (benchmarks.variants)

    def joints(self) -> dict:
        return load_joints(self.joints_json)


def shared_assets_dir(path: str | Path | None = None) -> Path:
    """The folder to read characters from: ``path`` if given, else ``<repo>/../shared/assets``."""
    return Path(path).resolve() if path is not None else SHARED_ASSETS


def has_shared_assets(directory: str | Path | None = None) -> bool:
    d = shared_assets_dir(directory)
    return d.is_dir() and any(d.glob("*.joints.json"))


def assets_for_run(path: str | Path | None, with_weights: bool = False) -> list[Asset] | None:
    """The characters a benchmark run reads, or None once the reason there are none is printed
    (a missing folder, no characters, no artist weights when ``with_weights``)."""
    import sys

    directory = shared_assets_dir(path)
    try:
        assets = find_assets(directory)
    except FileNotFoundError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return None
    if with_weights and not any(a.weights is not None for a in assets):
        print(f"error: {directory}: no character with NAME.joints.json + NAME.usda + NAME.weights.npz", file=sys.stderr)
        return None
    if not assets:
        print(f"error: {directory}: no NAME.joints.json + NAME.usda characters", file=sys.stderr)
        return None
    return assets


def pipeline_importable() -> bool:
    """Whether usd_autorig.pipeline imports; if not, the reason is printed."""
    import sys

    try:
        import usd_autorig.pipeline  # noqa: F401
    except ImportError as exc:
        print(f"error: usd_autorig.pipeline cannot be imported ({exc})", file=sys.stderr)
        return False
    return True


def find_assets(directory: str | Path | None = None) -> list[Asset]:
    """Every character in a folder (a NAME.joints.json with its NAME.usda), sorted by name."""
    d = shared_assets_dir(directory)
    if not d.is_dir():
        raise FileNotFoundError(f"{d}: no such folder")
    out = []
    for joints_path in sorted(d.glob("*.joints.json")):
        name = joints_path.name[: -len(".joints.json")]
        usda = d / f"{name}.usda"
        if not usda.is_file():
            continue
        weights = d / f"{name}.weights.npz"
        out.append(Asset(name, usda, joints_path, weights if weights.is_file() else None))
    return sorted(out, key=lambda a: a.name)


def find_asset(directory: str | Path | None, name: str) -> Asset:
    for asset in find_assets(directory):
        if asset.name == name:
            return asset
    raise FileNotFoundError(f"{shared_assets_dir(directory)}: no character {name!r}")


def load_joints(path: str | Path) -> dict:
    with open(path, encoding="utf-8") as fh:
        return json.load(fh)


def unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    n = float(np.linalg.norm(v))
    if not np.isfinite(n) or n == 0:
        raise ValueError(f"not a direction: {v}")
    return v / n


def up_vector(joints: dict) -> np.ndarray:
    return np.array(UP_VECTORS[str(joints["up_axis"]).upper()])


def forward_vector(joints: dict) -> np.ndarray:
    return unit(joints["forward"])


def left_vector(joints: dict) -> np.ndarray:
    """The character's own left: up x forward (FORMAT.md)."""
    return unit(np.cross(up_vector(joints), forward_vector(joints)))


def scored_roles(joints: dict) -> tuple[str, ...]:
    """template.CORE_ROLES the character has (``semantic``) and does not exclude, in CORE_ROLES order."""
    semantic = joints.get("semantic", {})
    exclude = joints.get("exclude", {}) or {}
    return tuple(r for r in template.CORE_ROLES if r in semantic and r not in exclude)


def role_position(joints: dict, role: str) -> np.ndarray:
    """The artist joint's world position for a semantic role."""
    return np.asarray(joints["joints"][joints["semantic"][role]], dtype=np.float64)


def artist_roles(joints: dict) -> dict[str, np.ndarray]:
    """Every semantic role the character has -> its artist joint's world position."""
    return {role: role_position(joints, role) for role in joints.get("semantic", {})}


def descendants(joints: dict, root: str) -> set[str]:
    """``root`` and every joint below it, from the ``parents`` map."""
    children: dict[str, list[str]] = {}
    for joint, parent in joints["parents"].items():
        if parent is not None:
            children.setdefault(parent, []).append(joint)
    out, stack = set(), [root]
    while stack:
        j = stack.pop()
        if j in out:
            continue
        out.add(j)
        stack.extend(children.get(j, ()))
    return out


def fmt(x, spec: str = ".1f") -> str:
    """A number for a table cell; '-' for a missing or non-finite one."""
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, spec)


def json_safe(x):
    """Plain JSON values: numpy scalars unwrapped, non-finite floats as null."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        return json_safe(x.item())
    return x
