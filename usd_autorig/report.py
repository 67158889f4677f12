"""``--report FILE.json``: what a run did, for a batch log or a supervisor's tool to read.

One JSON object per run: the input and output, the result with its exit code and reason, the
versions that made it, and per character rigged its stage timings, frame (and how each axis was
decided), joints (name, world position, confidence where the method gave one), a weights summary,
the skeleton checks and the warnings.

A refused or failed run also gets a report (``result`` "rejected", "usage" or "failed", the exit
code and the one-line reason, no characters): a batch then finds every file's verdict in one place
without parsing logs.  The report is written atomically, like OUT.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.metadata
import json
import os
import platform

import numpy as np

from . import __version__

SCHEMA = "usd-autorig-report/1"
RESULTS = {0: "rigged", 2: "usage", 3: "rejected", 4: "failed", 130: "interrupted"}
# Distributions whose versions decide the bytes and the joints of a rig.
_DISTRIBUTIONS = ("usd-core", "numpy", "scipy", "embreex", "scikit-image", "pillow", "trimesh")


def versions() -> dict:
    out = {"usd_autorig": __version__, "python": platform.python_version()}
    try:
        from pxr import Usd

        out["pxr"] = ".".join(map(str, Usd.GetVersion()))
    except ImportError:  # a report of a failure to import pxr is still a report
        out["pxr"] = None
    for name in _DISTRIBUTIONS:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = None
    return out


def overall_confidence(rig) -> float | None:
    """The weakest joint's confidence: a rig is as trustworthy as its worst joint."""
    if rig.confidence is None or len(rig.confidence) == 0:
        return None
    return float(np.min(rig.confidence))


def character_report(rig, write_report=None) -> dict:
    names = list(rig.skeleton.names)
    conf = None if rig.confidence is None else np.asarray(rig.confidence, dtype=float)
    joints = []
    for j, name in enumerate(names):
        entry = {"name": name, "position": [float(c) for c in rig.skeleton.positions[j]]}
        if conf is not None:
            entry["confidence"] = float(conf[j])
        joints.append(entry)
    fr = rig.frame
    out = {
        "skel_root": write_report.skel_root if write_report else None,
        "skeleton": write_report.skeleton if write_report else None,
        "bound_meshes": list(write_report.bound_meshes) if write_report else [],
        "notes": list(write_report.notes) if write_report else [],
        "root_prim": rig.character.root_path,
        "timings": {stage: round(float(s), 6) for stage, s in rig.timings.items()},
        "frame": {
            "up": [float(c) for c in fr.up],
            "up_source": fr.up_source,
            "forward": [float(c) for c in fr.forward],
            "forward_source": fr.forward_source,
            "left": [float(c) for c in fr.left],
            "height": float(fr.height),
            "meters_per_unit": float(rig.character.meters_per_unit),
        },
        "confidence": overall_confidence(rig),
        "joints": joints,
        "weights": weights_summary(rig.weights, names),
        "checks": _jsonable(rig.checks),
        "warnings": list(rig.warnings),
    }
    return out


def weights_summary(skin, names) -> dict | None:
    if skin is None:
        return None
    w = np.asarray(skin.weights)
    idx = np.asarray(skin.indices)
    used = w > 0
    per_vertex = used.sum(axis=1)
    weighted_joints = np.unique(idx[used])
    return {
        "vertices": int(len(w)),
        "max_influences": int(w.shape[1]) if w.ndim == 2 else 0,
        "influences_per_vertex": {str(k): int(n) for k, n in enumerate(np.bincount(per_vertex, minlength=w.shape[1] + 1))},
        "mean_influences": float(per_vertex.mean()) if len(w) else 0.0,
        "unweighted_vertices": int((per_vertex == 0).sum()),
        "joints_with_weight": [names[j] for j in weighted_joints],
        "joints_without_weight": [n for j, n in enumerate(names) if j not in set(weighted_joints.tolist())],
    }


def build(input_path: str, output_path: str, exit_code: int, reason: str | None, seconds: float,
          rigs=(), write_reports=(), options=None, preview: str | None = None) -> dict:
    reports = list(write_reports) + [None] * (len(rigs) - len(write_reports))
    return {
        "schema": SCHEMA,
        "input": os.path.abspath(input_path),
        "input_sha256": file_sha256(input_path),
        "output": os.path.abspath(output_path),
        "preview": os.path.abspath(preview) if preview else None,
        "result": RESULTS.get(exit_code, "failed"),
        "exit_code": int(exit_code),
        "reason": reason,
        "seconds": round(float(seconds), 6),
        "options": _jsonable(dataclasses.asdict(options)) if options is not None else None,
        "versions": versions(),
        "confidence": min((c for c in (overall_confidence(r) for r in rigs) if c is not None), default=None),
        "characters": [character_report(r, w) for r, w in zip(rigs, reports)],
    }


def file_sha256(path: str) -> str | None:
    """The input file's content hash (its root layer only), so a report names the exact bytes it rigged."""
    try:
        digest = hashlib.sha256()
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                digest.update(block)
        return digest.hexdigest()
    except OSError:  # a missing or unreadable input: its report says why elsewhere
        return None


def write(path: str, report: dict) -> str:
    """Write ``report`` as JSON at ``path`` atomically; return the absolute path."""
    from .write import atomic_output

    path = os.path.abspath(path)
    with atomic_output(path) as tmp:
        with open(tmp, "w", encoding="utf-8") as f:
            json.dump(report, f, indent=1, allow_nan=False)
            f.write("\n")
    return path


def _jsonable(value):
    """Plain JSON values for the dataclasses, arrays and tuples the stages hand back."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _jsonable(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer, int)):
        return int(value)
    if isinstance(value, (np.floating, float)):
        return float(value) if np.isfinite(value) else None
    if value is None or isinstance(value, str):
        return value
    return str(value)
