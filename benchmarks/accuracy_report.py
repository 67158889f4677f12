"""The summaries and the printed table of benchmarks/accuracy.py: per group of characters (the
characters, each variant pose, all), the confidence report, and the table itself.
"""

from __future__ import annotations

import math
import sys

import numpy as np

from usd_autorig import template

from benchmarks import common


SHORT = {
    "hips": "hips", "neck": "neck", "head": "head",
    "l_upperarm": "lUArm", "r_upperarm": "rUArm", "l_elbow": "lElb", "r_elbow": "rElb",
    "l_wrist": "lWri", "r_wrist": "rWri", "l_hip": "lHip", "r_hip": "rHip",
    "l_knee": "lKnee", "r_knee": "rKnee", "l_ankle": "lAnk", "r_ankle": "rAnk",
}


# ------------------------------------------------------------------------------------------ summaries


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


def role_breakdown(rows: list[dict]) -> dict[str, dict]:
    """Which roles carry the overall mean: per role, the mean error over the rigs that score it and
    its share of the overall mean (the overall mean is the mean of the characters' means, so a role
    of a character scoring n roles weighs 1/n of that character; the shares sum to the mean)."""
    ok = [r for r in rows if r["status"] == "ok" and r.get("errors")]
    out: dict[str, dict] = {}
    for role in template.CORE_ROLES:
        errs = [r["errors"][role] for r in ok if role in r["errors"]]
        if errs:
            share = sum(r["errors"][role] / len(r["errors"]) for r in ok if role in r["errors"]) / len(ok)
            out[role] = {"mean": float(np.mean(errs)), "rigs": len(errs), "share": float(share)}
    return out


def print_breakdown(breakdown: dict[str, dict], out=None) -> None:
    out = sys.stdout if out is None else out
    if not breakdown:
        return
    order = sorted(breakdown, key=lambda role: -breakdown[role]["share"])
    print("by role, share of the overall mean (mean error over the rigs scoring it): " + ", ".join(
        f"{SHORT[role]} {breakdown[role]['share']:.2f} ({breakdown[role]['mean']:.1f}%)" for role in order), file=out)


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
