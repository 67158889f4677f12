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
import time
import traceback
from dataclasses import dataclass
from types import SimpleNamespace
from pathlib import Path
from typing import Callable

import numpy as np

if __package__ in (None, ""):  # run as a script: make `benchmarks` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from usd_autorig import template  # noqa: E402
from usd_autorig.errors import AutoRigError  # noqa: E402

from benchmarks import common  # noqa: E402

# Detected forward within this angle of the artist's counts as agreeing.
FORWARD_AGREES_DEG = 30.0
# A skeleton refused by the checks whose every scored joint lies within this (% of height) of the
# artist's was a good rig refused: a false alarm.  (The issue's bar for a rig: within 10 %.)
REFUSED_GOOD_PCT = 10.0

SHORT = {
    "hips": "hips", "neck": "neck", "head": "head",
    "l_upperarm": "lUArm", "r_upperarm": "rUArm", "l_elbow": "lElb", "r_elbow": "rElb",
    "l_wrist": "lWri", "r_wrist": "rWri", "l_hip": "lHip", "r_hip": "rHip",
    "l_knee": "lKnee", "r_knee": "rKnee", "l_ankle": "lAnk", "r_ankle": "rAnk",
}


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


def predicted_roles(result) -> dict[str, tuple[float, float, float]]:
    """A pipeline Rig -> {role: world xyz} for every role whose template joint it has."""
    skeleton = result.skeleton
    positions = np.asarray(skeleton.positions, dtype=np.float64)
    out = {}
    for role, joint in template.ROLE_TO_JOINT.items():
        if joint in skeleton.names:
            out[role] = tuple(float(c) for c in positions[skeleton.index(joint)])
    return out


# ---------------------------------------------------------------------------------------- predictors


@dataclass
class Prediction:
    roles: dict  # role -> xyz
    forward: np.ndarray | None  # the detected world forward, None if the predictor has none
    forward_given: bool = False  # the predictor was handed the artist's forward (not a detection)
    confidence: dict | None = None  # role -> the rig's confidence in that joint
    min_confidence: float | None = None  # the rig's weakest joint's confidence
    overall_confidence: float | None = None  # the rig's overall confidence


def predict_rig(asset: common.Asset, joints: dict, turn: float = 0.0) -> tuple[Prediction, float]:
    """The rigger's joints; ``turn`` degrees about up turns the character away from its file's
    convention first (in the session layer: the file is untouched), and the joints and forward
    found are turned back, to be scored against the artist's."""
    from usd_autorig.pipeline import rig
    from usd_autorig.read import open_stage

    stage = open_stage(str(asset.usda))
    back = _turn_stage(stage, joints, turn) if turn else None
    start = time.perf_counter()
    result = rig(stage)
    elapsed = time.perf_counter() - start
    frame = getattr(result, "frame", None)
    forward = None if frame is None else np.asarray(frame.forward, dtype=np.float64)
    roles = predicted_roles(result)
    if back is not None:
        roles = {role: tuple(float(c) for c in np.asarray(p) @ back) for role, p in roles.items()}
        forward = None if forward is None else forward @ back
    conf = getattr(result, "confidence", None)
    roles_conf = min_conf = overall = None
    if conf is not None:
        from usd_autorig import confidence

        names = result.skeleton.names
        roles_conf = {role: float(conf[names.index(j)]) for role, j in template.ROLE_TO_JOINT.items() if j in names}
        min_conf, overall = float(np.min(conf)), confidence.overall(conf)
    return Prediction(roles, forward, confidence=roles_conf, min_confidence=min_conf,
                      overall_confidence=overall), elapsed


def _turn_stage(stage, joints: dict, degrees: float) -> np.ndarray:
    """Turn every root prim by ``degrees`` about the world up axis (a rotate op outermost, in the
    session layer); returns the 3x3 matrix turning world points back (row vectors: p @ back)."""
    from pxr import Gf, Usd, UsdGeom

    up = common.up_vector(joints)
    turn = Gf.Matrix4d().SetRotate(Gf.Rotation(Gf.Vec3d(*up), degrees))
    with Usd.EditContext(stage, stage.GetSessionLayer()):
        for prim in stage.GetPseudoRoot().GetChildren():
            xformable = UsdGeom.Xformable(prim)
            if not xformable:
                raise ValueError(f"{prim.GetPath()}: not xformable, cannot be turned")
            order = xformable.GetOrderedXformOps()
            op = xformable.AddTransformOp(opSuffix="benchmarkTurn")
            op.Set(turn)
            xformable.SetXformOpOrder([op] + list(order), xformable.GetResetXformStack())
    rot = np.array([[turn[i][j] for j in range(3)] for i in range(3)])
    return rot.T  # rotations: the inverse is the transpose


def predict_gt(asset: common.Asset, joints: dict) -> tuple[Prediction, float]:
    start = time.perf_counter()
    roles = {role: tuple(p) for role, p in common.artist_roles(joints).items()}
    return Prediction(roles, common.forward_vector(joints), forward_given=True), time.perf_counter() - start


# Fixed fractions for the bbox baseline: (left, up) with left a fraction of the bbox width from its
# centre (+ = the character's left) and up a fraction of the height from the floor; depth = the
# bbox's middle.  Adult proportions (Drillis & Contini, template.py) for a T-pose whose span is ~1.08
# x height: shoulder joint 0.10 H out, elbow +0.186 H, wrist +0.146 H; shoulder height 0.818 H,
# hip 0.53 H, knee 0.285 H, ankle 0.039 H.
BBOX_FRACTIONS: dict[str, tuple[float, float]] = {
    "hips": (0.0, 0.53), "spine": (0.0, 0.60), "chest": (0.0, 0.70), "neck": (0.0, 0.83), "head": (0.0, 0.87),
    "l_shoulder": (0.05, 0.81), "l_upperarm": (0.09, 0.81), "l_elbow": (0.26, 0.81), "l_wrist": (0.40, 0.81),
    "l_hip": (0.045, 0.50), "l_knee": (0.045, 0.285), "l_ankle": (0.045, 0.039), "l_toe": (0.045, 0.01),
}
BBOX_FRACTIONS.update({"r_" + r[2:]: (-x, y) for r, (x, y) in list(BBOX_FRACTIONS.items()) if r.startswith("l_")})


def predict_bbox(asset: common.Asset, joints: dict) -> tuple[Prediction, float]:
    from usd_autorig.read import open_stage, read_character

    start = time.perf_counter()
    mesh = read_character(open_stage(str(asset.usda)))
    up, fwd, left = common.up_vector(joints), common.forward_vector(joints), common.left_vector(joints)
    basis = np.stack([left, up, fwd])  # rows
    local = mesh.vertices @ basis.T
    lo, hi = local.min(axis=0), local.max(axis=0)
    mid, size = (lo + hi) / 2, hi - lo
    roles = {}
    for role, (fx, fy) in BBOX_FRACTIONS.items():
        q = np.array([mid[0] + fx * size[0], lo[1] + fy * size[1], mid[2]])
        roles[role] = tuple(q @ basis)
    return Prediction(roles, fwd, forward_given=True), time.perf_counter() - start


PREDICTORS: dict[str, Callable] = {"rig": predict_rig, "gt": predict_gt, "bbox": predict_bbox}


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


def group_of(row: dict) -> str:
    if row.get("variant_of") is None:
        return "characters"
    return f"variants {row['pose']}"


def summarise(rows: list[dict]) -> dict:
    ok = [r for r in rows if r["status"] == "ok"]
    means = [r["mean"] for r in ok if math.isfinite(r["mean"])]
    worst = max(ok, key=lambda r: r["mean"], default=None)
    fwd = [r["forward_ok"] for r in ok if r.get("forward_ok") is not None]
    return {
        "characters": len(rows),
        "rigged": len(ok),
        "failed": len(rows) - len(ok),
        "failed_names": [r["name"] for r in rows if r["status"] != "ok"],
        "mean": float(np.mean(means)) if means else None,
        "max_mean": worst["mean"] if worst else None,
        "max_mean_name": worst["name"] if worst else None,
        "forward_agreed": int(sum(fwd)),
        "forward_checked": len(fwd),
        "median_time_s": float(np.median([r["time_s"] for r in ok])) if ok else None,
        # Refused by the skeleton checks, each with how far off the refused skeleton was.
        "refused_by_checks": {r["name"]: r["refused_worst_error"] for r in rows if "refused_worst_error" in r},
        "false_alarms": [r["name"] for r in rows if r.get("false_alarm")],
    }


def confidence_report(rows: list[dict]) -> dict | None:
    """How well the rigs' confidence predicts their error (rigged characters with a confidence).

    Per joint: Spearman rank correlation between confidence and error, over every scored joint
    (``joint_spearman``) and against the error less its role's median over the set
    (``joint_spearman_within_role``: the artists' conventions put some roles, the hips above all, a
    few per cent off on every character, which no evidence of one rig can know); the mean error of
    the joints below ``confidence.JOINT_REVIEW_BELOW`` and above it.  Per character: Spearman
    between overall (and weakest-joint) confidence and mean error; the characters flagged under
    ``confidence.REVIEW_BELOW`` and their mean error against the others'.  Negative correlations
    are what a confidence should show: less sure, larger error.
    """
    from scipy.stats import spearmanr

    from usd_autorig import confidence

    rigs = [r for r in rows if r["status"] == "ok" and r.get("confidence")]
    if len(rigs) < 3:
        return None
    conf = np.array([r["confidence"][role] for r in rigs for role in r["confidence"]])
    err = np.array([r["errors"][role] for r in rigs for role in r["confidence"]])
    role_of = [role for r in rigs for role in r["confidence"]]
    median = {role: float(np.median([e for e, ro in zip(err, role_of) if ro == role])) for role in set(role_of)}
    relative = err - np.array([median[ro] for ro in role_of])
    low = conf < confidence.JOINT_REVIEW_BELOW
    overall = np.array([r["overall_confidence"] for r in rigs])
    weakest = np.array([r["min_confidence"] for r in rigs])
    means = np.array([r["mean"] for r in rigs])
    flagged = overall < confidence.REVIEW_BELOW
    return {
        "joints": int(len(conf)),
        "joint_spearman": float(spearmanr(conf, err)[0]),
        "joint_spearman_within_role": float(spearmanr(conf, relative)[0]),
        "joint_threshold": confidence.JOINT_REVIEW_BELOW,
        "joints_below": int(low.sum()),
        "error_below": float(err[low].mean()) if low.any() else None,
        "error_above": float(err[~low].mean()) if (~low).any() else None,
        "characters": len(rigs),
        "character_spearman_overall": float(spearmanr(overall, means)[0]),
        "character_spearman_weakest": float(spearmanr(weakest, means)[0]),
        "rig_threshold": confidence.REVIEW_BELOW,
        "flagged": [r["name"] for r, f in zip(rigs, flagged) if f],
        "flagged_mean_error": float(means[flagged].mean()) if flagged.any() else None,
        "passed_mean_error": float(means[~flagged].mean()) if (~flagged).any() else None,
        "passed_max_mean_error": float(means[~flagged].max()) if (~flagged).any() else None,
    }


def print_confidence(report: dict | None, out=None) -> None:
    out = sys.stdout if out is None else out
    if report is None:
        return
    r = report
    print(f"confidence vs error over {r['joints']} joints: Spearman {r['joint_spearman']:+.3f} "
          f"(within each role {r['joint_spearman_within_role']:+.3f}); {r['joints_below']} joints below "
          f"{r['joint_threshold']:g} err {_fmt(r['error_below'], '.2f')}% vs {_fmt(r['error_above'], '.2f')}% above", file=out)
    print(f"confidence vs error over {r['characters']} characters: Spearman overall {r['character_spearman_overall']:+.3f}, "
          f"weakest joint {r['character_spearman_weakest']:+.3f}; {len(r['flagged'])} flagged below {r['rig_threshold']:g} "
          f"mean err {_fmt(r['flagged_mean_error'], '.2f')}% vs {_fmt(r['passed_mean_error'], '.2f')}% "
          f"(passed at most {_fmt(r['passed_max_mean_error'], '.2f')}%): {', '.join(r['flagged']) or '-'}", file=out)


def _fmt(x, spec=".1f") -> str:
    return common.fmt(x, spec)


def print_table(rows: list[dict], summaries: dict[str, dict], out=None) -> None:
    out = sys.stdout if out is None else out
    roles = template.CORE_ROLES
    name_w = max([len("character")] + [len(r["name"]) for r in rows])
    head = f"{'character':<{name_w}} {'pose':>4} " + " ".join(f"{SHORT[r]:>5}" for r in roles)
    head += f" {'mean':>6} {'worst':>13} {'fwd':>4} {'time s':>7}"
    print("joint error, % of character height (- = role not scored)", file=out)
    print(head, file=out)
    print("-" * len(head), file=out)
    for r in rows:
        lead = f"{r['name']:<{name_w}} {str(r.get('pose') or ''):>4} "
        if r["status"] != "ok" and "errors" not in r:
            print(lead + f"{r['status'].upper()}: {r['error']}", file=out)
            continue
        cells = " ".join(f"{_fmt(r['errors'].get(role)):>5}" for role in roles)
        worst = f"{SHORT.get(r['worst_role'], r['worst_role'] or '-')} {_fmt(r['worst_error'])}"
        fwd = "-" if r.get("forward_ok") is None else ("yes" if r["forward_ok"] else "NO")
        line = lead + cells + f" {_fmt(r['mean'], '.2f'):>6} {worst:>13} {fwd:>4} {_fmt(r['time_s'], '.2f'):>7}"
        if r["status"] != "ok":
            line += f"  {r['status'].upper()}: {r['error']}"
        print(line, file=out)
    print(file=out)
    for group, s in summaries.items():
        fwd = f"forward agreed {s['forward_agreed']}/{s['forward_checked']}" if s["forward_checked"] else "forward -"
        print(
            f"{group}: overall mean {_fmt(s['mean'], '.2f')}% (mean of {s['rigged']} character means), "
            f"max character mean {_fmt(s['max_mean'], '.2f')}% ({s['max_mean_name'] or '-'}), "
            f"failed {s['failed']}/{s['characters']}, {fwd}, median rig time {_fmt(s['median_time_s'], '.2f')} s",
            file=out,
        )
    failed = [r for r in rows if r["status"] != "ok"]
    for r in failed:
        print(f"{r['status'].upper()} {r['name']}: {r['error']}", file=out)
        if "refused_worst_error" in r:
            verdict = "FALSE ALARM" if r["false_alarm"] else "a wrong rig refused"
            print(f"  refused skeleton: mean {_fmt(r['refused_mean'], '.2f')}%, worst "
                  f"{SHORT.get(r['refused_worst_role'], r['refused_worst_role'])} {_fmt(r['refused_worst_error'])}%: {verdict}",
                  file=out)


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
            "confidence": confidence,
        }
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(common.json_safe(payload), fh, indent=1)
    return 1 if any(r["status"] != "ok" for r in rows) else 0


if __name__ == "__main__":
    sys.exit(main())
