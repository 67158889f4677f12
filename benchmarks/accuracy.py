"""Joint-placement accuracy against the artists' joints of the shared ground-truth characters.

    python benchmarks/accuracy.py [--assets DIR] [--json OUT] [--variants [--degrees D ...]] [--runs N] [--turn DEG]

Rigs every character in the folder (default ``<repo>/../shared/assets``) in-process and prints, per
character: each core joint's error, the character's mean, its worst joint, whether the detected
forward agreed with the artist's, and the rig time; then the overall mean (the mean of the
characters' means), the largest character mean, and how many characters failed to rig.  Exit code 1
if any failed.

Error of a joint = distance(our joint for the role, the artist's joint for the role) / the
character's height x 100, over ``template.CORE_ROLES`` the character has (joints.json ``semantic``)
and does not exclude (``exclude``).  ``--variants`` adds the lowered-arm variants of the T-pose
characters (``benchmarks.variants``), summarised apart; ``--degrees`` lowers them by other angles
(a robustness probe beyond the issue's 45 and 70).  ``--turn DEG`` turns every character DEG
degrees about up before rigging (no ``--forward``): a facing that follows the file's convention
instead of the geometry shows as "fwd NO".

A hidden ``--predictor {rig,gt,bbox}`` swaps the rigger for a stand-in: ``gt`` answers the artist's
joints (error 0), ``bbox`` places every joint at fixed fractions of the mesh's bounding box in the
character's frame (given the artist's forward), the floor any method has to beat.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import statistics
import sys
import traceback
from types import SimpleNamespace
from pathlib import Path
from typing import Callable

import numpy as np

if __package__ in (None, ""):  # run as a script: make `benchmarks` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from usd_autorig import template  # noqa: E402
from usd_autorig.errors import AutoRigError  # noqa: E402

from benchmarks import common  # noqa: E402
# The rooms of this script, their names re-exported from here (the tests use them):
# accuracy_predictors what is scored, accuracy_report the summaries and the table.
from benchmarks.accuracy_predictors import (  # noqa: E402,F401
    BBOX_FRACTIONS,
    PREDICTORS,
    Prediction,
    _turn_stage,
    predict_bbox,
    predict_gt,
    predict_rig,
    predicted_roles,
)
from benchmarks.accuracy_report import (  # noqa: E402,F401
    SHORT,
    _fmt,
    confidence_report,
    group_of,
    print_breakdown,
    print_confidence,
    print_table,
    role_breakdown,
    summarise,
)

# Detected forward within this angle of the artist's counts as agreeing.
FORWARD_AGREES_DEG = 30.0
# A skeleton refused by the checks whose every scored joint lies within this (% of height) of the
# artist's was a good rig refused: a false alarm.  (The bar for a rig: within 10 %.)
REFUSED_GOOD_PCT = 10.0

# ------------------------------------------------------------------------------------------ scoring


def score_character(joints_json: dict, predicted: dict) -> dict:
    """Score one character: ``predicted`` maps role -> world xyz (extra roles are ignored).

    Returns ``name``, ``height``, ``roles`` (the scored roles), ``errors`` {role: % of height},
    ``missing`` (scored roles with no finite prediction: not in ``errors``), ``mean`` (over
    ``errors``; NaN if empty), ``worst_role`` and ``worst_error``.
    """
    height = float(joints_json["height"])
    if not (math.isfinite(height) and height > 0):
        raise ValueError(f"{joints_json.get('name')}: height {height!r} is not positive")
    roles = common.scored_roles(joints_json)
    errors: dict[str, float] = {}
    missing: list[str] = []
    for role in roles:
        value = predicted.get(role)
        p = None if value is None else np.asarray(value, dtype=np.float64).reshape(-1)
        if p is None or p.shape != (3,) or not np.isfinite(p).all():
            missing.append(role)
            continue
        errors[role] = float(np.linalg.norm(p - common.role_position(joints_json, role)) / height * 100.0)
    worst = max(errors, key=errors.__getitem__) if errors else None
    return {
        "name": joints_json.get("name"),
        "height": height,
        "roles": list(roles),
        "errors": errors,
        "missing": missing,
        "mean": float(np.mean(list(errors.values()))) if errors else float("nan"),
        "worst_role": worst,
        "worst_error": errors[worst] if worst else float("nan"),
    }


# ------------------------------------------------------------------------------------------- running


def angle_deg(a, b) -> float:
    a, b = common.unit(a), common.unit(b)
    return math.degrees(math.acos(float(np.clip(a @ b, -1.0, 1.0))))


def evaluate(asset: common.Asset, predictor: Callable, runs: int = 1) -> dict:
    """Rig one character ``runs`` times (scoring the first) and score it; never raises for the
    character's own failure: ``status`` is "ok", "failed" (an AutoRigError, with its one-line
    message) or "crashed" (any other exception: a bug; its traceback goes to stderr)."""
    joints = asset.joints()
    row: dict = {"name": asset.name, "variant_of": asset.variant_of, "pose": joints.get("pose"),
                 "forward_truth": [float(c) for c in common.forward_vector(joints)]}
    times: list[float] = []
    prediction = None
    try:
        for _ in range(max(1, runs)):
            pred, elapsed = predictor(asset, joints)
            times.append(elapsed)
            prediction = prediction or pred
    except AutoRigError as exc:
        row = {**row, "status": "failed", "error": f"{type(exc).__name__}: {exc}", "times_s": times}
        refused = getattr(exc, "refused_skeleton", None)
        if refused is not None:
            # Refused by the skeleton checks: how wrong was the skeleton they kept from being
            # written?  (A refused skeleton within REFUSED_GOOD_PCT of the artist's everywhere is a
            # false alarm.)
            score = score_character(joints, predicted_roles(SimpleNamespace(skeleton=refused)))
            row.update(refused_errors=score["errors"], refused_mean=score["mean"],
                       refused_worst_role=score["worst_role"], refused_worst_error=score["worst_error"],
                       false_alarm=bool(score["worst_error"] < REFUSED_GOOD_PCT))
        return row
    except Exception as exc:  # noqa: BLE001 - a bug in the rigger must not stop the benchmark
        print(f"--- {asset.name}: crashed ---", file=sys.stderr)
        traceback.print_exc(file=sys.stderr)
        message = " ".join(str(exc).split())[:300]
        return {**row, "status": "crashed", "error": f"{type(exc).__name__}: {message}", "times_s": times}

    score = score_character(joints, prediction.roles)
    row.update(score)
    row["name"] = asset.name
    row["times_s"] = times
    row["time_s"] = statistics.median(times)
    if prediction.confidence is not None:
        row["confidence"] = {role: prediction.confidence[role] for role in score["errors"] if role in prediction.confidence}
        row["min_confidence"] = prediction.min_confidence
        row["overall_confidence"] = prediction.overall_confidence
    if prediction.forward is not None:
        ang = angle_deg(prediction.forward, joints["forward"])
        row.update(forward_detected=[float(c) for c in prediction.forward], forward_angle_deg=ang,
                   forward_ok=ang <= FORWARD_AGREES_DEG, forward_given=prediction.forward_given)
    else:
        row.update(forward_detected=None, forward_angle_deg=None, forward_ok=None, forward_given=False)
    if score["missing"]:
        row["status"] = "failed"
        row["error"] = f"no joint predicted for scored role(s) {', '.join(score['missing'])}"
    else:
        row["status"] = "ok"
    return row


def run(assets: list[common.Asset], predictor: str = "rig", runs: int = 1,
        turn: float = 0.0) -> tuple[list[dict], dict[str, dict]]:
    fn = PREDICTORS[predictor]
    if turn:
        if predictor != "rig":
            raise ValueError("--turn probes the rigger only")
        fn = functools.partial(predict_rig, turn=turn)
    rows = [evaluate(a, fn, runs) for a in sorted(assets, key=lambda a: a.name)]
    groups: dict[str, list[dict]] = {}
    for r in rows:
        groups.setdefault(group_of(r), []).append(r)
    summaries = {g: summarise(groups[g]) for g in sorted(groups, key=lambda g: (g != "characters", g))}
    if len(groups) > 1:
        summaries["all"] = summarise(rows)
    return rows, summaries


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Joint-placement accuracy against the shared ground-truth characters.")
    ap.add_argument("--assets", default=None, help=f"ground-truth folder (default: {common.SHARED_ASSETS})")
    ap.add_argument("--json", default=None, metavar="OUT", help="write every number to this JSON file")
    ap.add_argument("--variants", action="store_true", help="add the lowered-arm (45, 70 degree) variants of the T-pose characters")
    ap.add_argument("--degrees", type=float, nargs="+", default=None, metavar="D",
                    help="with --variants: lower the arms by these angles instead (a probe beyond the issue's 45 and 70)")
    ap.add_argument("--runs", type=int, default=1, help="rig each character N times; time = the median")
    ap.add_argument("--turn", type=float, default=0.0, metavar="DEG",
                    help="turn every character DEG degrees about up first (a facing probe: no --forward is given)")
    ap.add_argument("--predictor", choices=sorted(PREDICTORS), default="rig", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.runs < 1:
        ap.error("--runs must be at least 1")

    directory = common.shared_assets_dir(args.assets)
    assets = common.assets_for_run(directory)
    if assets is None or (args.predictor == "rig" and not common.pipeline_importable()):
        return 2
    if args.variants:
        from benchmarks import variants

        assets = assets + variants.variant_assets(assets, tuple(args.degrees or variants.VARIANT_DEGREES))
    elif args.degrees:
        ap.error("--degrees needs --variants")

    if args.turn and args.predictor != "rig":
        ap.error("--turn probes the rigger only")
    rows, summaries = run(assets, args.predictor, args.runs, args.turn)
    turned = f", turned {args.turn:g} degrees about up" if args.turn else ""
    print(f"predictor {args.predictor}, {len(rows)} characters from {directory}, runs {args.runs}{turned}")
    print_table(rows, summaries)
    breakdown = role_breakdown(rows)
    print_breakdown(breakdown)
    confidence = confidence_report(rows)
    print_confidence(confidence)
    if args.json:
        payload = {
            "predictor": args.predictor,
            "assets": str(directory),
            "runs": args.runs,
            "turn_deg": args.turn,
            "core_roles": list(template.CORE_ROLES),
            "forward_agrees_deg": FORWARD_AGREES_DEG,
            "characters": rows,
            "summary": summaries,
            "by_role": breakdown,
            "confidence": confidence,
        }
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(common.json_safe(payload), fh, indent=1)
    return 1 if any(r["status"] != "ok" for r in rows) else 0


if __name__ == "__main__":
    sys.exit(main())
