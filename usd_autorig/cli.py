"""``usdautorig IN OUT``: a thin shell over :func:`usd_autorig.pipeline.rig_file`.

Exit codes: 0 rigged; 2 usage (bad arguments, missing input, bad output path); 3 input rejected
(broken, nothing to rig, not a humanoid); 4 rigging failed on an input that looked riggable.
"""

from __future__ import annotations

import argparse
import sys
import traceback

from . import __version__
from .errors import AutoRigError, UsageError

EPILOG = """\
exit codes:
  0  rigged
  2  usage: bad arguments, missing input path, output path that cannot be written
  3  input rejected: the file opened but is broken, has nothing to rig, or is not a humanoid
  4  rigging failed on an input that looked riggable (a bug: please report it)

By default OUT is a new layer that sublayers IN by a relative path and holds only the rig; IN is
never modified.  OUT appears atomically: a failed run leaves an existing OUT as it was.
"""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse's own errors are usage errors: exit 2, one line
        raise UsageError(f"usdautorig: {message} (see usdautorig --help)")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="usdautorig",
        description="Rig a humanoid USD character: place a skeleton inside its meshes with Embree "
        "raycasts (Lopez & Poirel 2013), compute skin weights, and author UsdSkel.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("input", metavar="IN", help="input stage (.usd, .usda, .usdc, .usdz)")
    p.add_argument("output", metavar="OUT", help="output stage (.usd, .usda, .usdc; .usdz with --flatten)")
    p.add_argument("--flatten", action="store_true",
                   help="write one self-contained stage instead of a layer over IN")
    p.add_argument("--time", type=float, default=None, metavar="T",
                   help="time code to read the meshes at (default: the default time)")
    p.add_argument("--up", default=None, metavar="AXIS",
                   help="override the stage's upAxis: Y, Z, -Z, or x,y,z")
    p.add_argument("--forward", default=None, metavar="AXIS",
                   help="override the detected facing direction: +Z, -Y, or x,y,z")
    p.add_argument("--prim", default=None, metavar="PATH",
                   help="rig only the meshes under this prim (e.g. one character of several)")
    p.add_argument("--replace", action="store_true",
                   help="rig an input that already holds a UsdSkel Skeleton, replacing it")
    p.add_argument("--debug", default=None, metavar="DIR",
                   help="write PNG images of what each stage saw (silhouette, body map, slices, joints)")
    p.add_argument("--min-confidence", type=float, default=None, metavar="X",
                   help="refuse (exit 3) a rig whose least sure joint has a confidence below X (0..1)")
    p.add_argument("--verbose", action="store_true", help="print diagnostics, and a traceback on errors")
    p.add_argument("--version", action="version", version=f"usdautorig {__version__}")
    return p


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    verbose = "--verbose" in argv
    try:
        args = build_parser().parse_args(argv)
        from .pipeline import RigOptions, rig_file

        if args.min_confidence is not None and not 0.0 <= args.min_confidence <= 1.0:
            raise UsageError(f"usdautorig: --min-confidence {args.min_confidence:g} is not between 0 and 1")
        options = RigOptions(time=args.time, up=args.up, forward=args.forward, prim=args.prim,
                             debug_dir=args.debug, min_confidence=args.min_confidence)
        results, reports = rig_file(args.input, args.output, options, flatten=args.flatten, replace=args.replace)
    except AutoRigError as exc:
        if verbose:
            traceback.print_exc()
        _error(f"usdautorig: error: {exc}")
        return exc.exit_code
    except KeyboardInterrupt:
        _error("usdautorig: interrupted; nothing was written")
        return 130
    except Exception as exc:  # never a bare traceback in a batch log
        if verbose:
            traceback.print_exc()
        first = " ".join(str(exc).split())[:200]
        _error(f"usdautorig: error: {args_input(argv)}: rigging failed on an input that looked riggable "
               f"(internal error: {type(exc).__name__}: {first})")
        return 4
    if len(results) > 1:
        print(f"usdautorig: {args.input} holds {len(results)} characters standing apart: rigging each under its own SkelRoot")
    for result, report in zip(results, reports):
        print(f"usdautorig: rigged {report.skel_root} -> {report.output_path} "
              f"({len(result.skeleton.names)} joints, {len(report.bound_meshes)} meshes bound; {result.frame.describe()})")
        for warning in result.warnings:
            print(f"usdautorig: warning: {warning}")
        if verbose:
            for key, value in result.diagnostics.items():
                print(f"  {key}: {value}")
            for note in report.notes:
                print(f"  note: {note}")
    return 0


# A batch log line stays readable: the file name leads, the rest is cut.
MAX_LINE = 299


def _error(line: str) -> None:
    print(fit_line(line), file=sys.stderr)


def fit_line(line: str, limit: int = MAX_LINE) -> str:
    """One line of at most ``limit`` characters that still says what is wrong: the middles of the
    longest paths (a prim 200 Xforms deep, a file in a deep folder) give way first, the end last."""
    words = " ".join(line.split()).split(" ")
    for _ in range(len(words)):  # one path shortened per round
        excess = len(" ".join(words)) - limit
        if excess <= 0:
            break
        k = max(range(len(words)), key=lambda i: len(words[i]) if "/" in words[i] else 0)
        word = words[k]
        keep = max(_PATH_KEEP, len(word) - excess - 3)
        if "/" not in word or keep >= len(word) - 3:
            break
        head = keep // 3
        words[k] = word[:head] + "..." + word[len(word) - (keep - head):]
    line = " ".join(words)
    return line if len(line) <= limit else line[: limit - 3] + "..."


# A shortened path keeps this many of its characters (its root and its last few names).
_PATH_KEEP = 40


def args_input(argv) -> str:
    positional = [a for a in argv if not a.startswith("-")]
    return positional[0] if positional else "IN"


if __name__ == "__main__":
    sys.exit(main())
