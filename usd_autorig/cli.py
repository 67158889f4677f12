"""``usdautorig IN OUT``: a thin shell over :func:`usd_autorig.pipeline.rig_file`;
``usdautorig batch IN... -o DIR`` (:mod:`usd_autorig.batch`) runs the same :func:`run` per file.

Exit codes: 0 rigged; 2 usage (bad arguments, missing input, bad output path); 3 input rejected
(broken, nothing to rig, not a humanoid); 4 rigging failed on an input that looked riggable.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import traceback
from dataclasses import dataclass, field

from . import __version__
from .errors import AutoRigError, RigFailure, UsageError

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
        "raycasts (Lopez & Poirel 2013), compute skin weights, and author UsdSkel.  "
        "`usdautorig batch --help` rigs many files.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("input", metavar="IN", help="input stage (.usd, .usda, .usdc, .usdz)")
    p.add_argument("output", metavar="OUT", help="output stage (.usd, .usda, .usdc; .usdz with --flatten)")
    add_rig_arguments(p)
    p.add_argument("--debug", default=None, metavar="DIR",
                   help="write PNG images of what each stage saw (silhouette, body map, slices, joints)")
    p.add_argument("--report", default=None, metavar="FILE.json",
                   help="write what the run did as JSON (timings, frame, joints, weights, warnings, "
                   "versions); also on a refused input, with the reason")
    p.add_argument("--preview", default=None, metavar="FILE.png",
                   help="write one review image: front and side, weights as colours, the skeleton over them")
    p.add_argument("--verbose", action="store_true", help="print diagnostics, and a traceback on errors")
    p.add_argument("--version", action="version", version=f"usdautorig {__version__}")
    p.add_argument("--plugin-path", action=_PrintPluginPath,
                   help="print the folder of the AutoRigAPI schema's USD plugin (for PXR_PLUGINPATH_NAME) and exit")
    return p


class _PrintPluginPath(argparse.Action):
    def __init__(self, option_strings, dest, **kwargs):
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None):
        from .autorigapi import plugin_folder

        folder = plugin_folder()
        if folder is None:
            raise RigFailure("usdautorig: the AutoRigAPI schema's plugin folder is missing from this installation")
        print(folder)
        parser.exit()


def add_rig_arguments(p: argparse.ArgumentParser) -> None:
    """The options that decide the rig itself, shared by a single run and a batch."""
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
    p.add_argument("--profile", default="mixamo", metavar="NAME|FILE.json",
                   help="joint names: mixamo (default), vrm (VRM 1.0 humanoid), ue5 (Unreal mannequin), "
                   "or a JSON file mapping our joint names to yours")
    p.add_argument("--skin-only", action="store_true",
                   help="bind the meshes to the Skeleton already on the stage (kept exactly) instead of placing joints")
    p.add_argument("--max-influences", type=int, default=4, metavar="N",
                   help="joints per vertex in the skin weights, sorted and normalised (default 4)")
    p.add_argument("--min-confidence", type=float, default=None, metavar="X",
                   help="refuse (exit 3) a rig whose least sure joint has a confidence below X (0..1)")


def rig_options(args, debug_dir=None):
    from .pipeline import RigOptions

    if args.max_influences < 1:
        raise UsageError(f"--max-influences must be at least 1, not {args.max_influences}")
    if args.min_confidence is not None and not 0.0 <= args.min_confidence <= 1.0:
        raise UsageError(f"usdautorig: --min-confidence {args.min_confidence:g} is not between 0 and 1")
    return RigOptions(time=args.time, up=args.up, forward=args.forward, prim=args.prim, debug_dir=debug_dir,
                      profile=args.profile, max_influences=args.max_influences, skin_only=args.skin_only,
                      min_confidence=args.min_confidence)


@dataclass
class Outcome:
    """What one run did: the exit code and, when it failed, the one-line reason."""

    input: str
    output: str
    exit_code: int
    reason: str | None = None  # the error line without the "usdautorig: error:" prefix
    seconds: float = 0.0
    rigs: list = field(default_factory=list)
    write_reports: list = field(default_factory=list)
    report: str | None = None
    preview: str | None = None

    @property
    def confidence(self) -> float | None:
        from .report import overall_confidence

        values = [c for c in (overall_confidence(r) for r in self.rigs) if c is not None]
        return min(values) if values else None


def run(input_path: str, output_path: str, options=None, *, flatten: bool = False, replace: bool = False,
        report: str | None = None, preview: str | None = None, verbose: bool = False) -> Outcome:
    """Rig one file as ``usdautorig IN OUT`` does, mapping every failure to an exit code and a line.

    KeyboardInterrupt passes through (the caller decides what an interrupt means).
    """
    from .pipeline import rig_file

    start = time.perf_counter()
    outcome = Outcome(input=input_path, output=output_path, exit_code=0, report=report, preview=preview)
    report_writable = False
    try:
        if report is not None:
            _check_side_output(report, "--report", ".json", (input_path, output_path))
            report_writable = True
        if preview is not None:
            _check_side_output(preview, "--preview", ".png", (input_path, output_path, report))
        outcome.rigs, outcome.write_reports = rig_file(input_path, output_path, options, flatten=flatten,
                                                       replace=replace)
        if preview is not None:
            _write_preview(preview, outcome, verbose)
    except AutoRigError as exc:
        if verbose:
            traceback.print_exc()
        outcome.exit_code, outcome.reason = exc.exit_code, str(exc)
    except Exception as exc:  # never a bare traceback in a batch log
        if verbose:
            traceback.print_exc()
        first = " ".join(str(exc).split())[:200]
        outcome.exit_code = 4
        outcome.reason = (f"{input_path}: rigging failed on an input that looked riggable "
                          f"(internal error: {type(exc).__name__}: {first})")
    outcome.seconds = time.perf_counter() - start
    if report_writable:
        from . import report as report_module

        data = report_module.build(input_path, output_path, outcome.exit_code, outcome.reason, outcome.seconds,
                                   outcome.rigs, outcome.write_reports, options,
                                   preview=preview if outcome.exit_code == 0 else None)
        try:
            report_module.write(report, data)
        except (OSError, AutoRigError) as exc:
            if outcome.exit_code == 0:
                outcome.exit_code, outcome.reason = 2, f"{report}: cannot write the report: {exc}"
    return outcome


def _write_preview(preview: str, outcome: Outcome, verbose: bool) -> None:
    from . import review

    try:
        review.write_preview(preview, outcome.rigs, title=os.path.basename(outcome.input))
    except Exception as exc:  # OUT is whole and written: say so, and that only the picture failed
        if verbose:
            traceback.print_exc()
        first = " ".join(str(exc).split())[:200]
        raise RigFailure(f"{preview}: could not draw the preview ({type(exc).__name__}: {first}); "
                         f"the rig was written to {outcome.output}") from exc


def _check_side_output(path: str, what: str, ext: str, inputs) -> None:
    """A report or preview path must be writable before any work is done."""
    absolute = os.path.abspath(path)
    parent = os.path.dirname(absolute)
    if not path.lower().endswith(ext):
        raise UsageError(f"{path}: {what} needs a {ext} file name")
    if not os.path.isdir(parent):
        raise UsageError(f"{path}: {what} directory {parent} does not exist")
    if os.path.isdir(absolute):
        raise UsageError(f"{path}: {what} is a directory")
    if not os.access(parent, os.W_OK):
        raise UsageError(f"{path}: {what} directory {parent} is not writable")
    if any(p is not None and os.path.abspath(p) == absolute for p in inputs):
        raise UsageError(f"{path}: {what} is the input or the output file")


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "batch":  # a file named "batch" is ./batch
        from . import batch

        return batch.main(argv[1:])
    verbose = "--verbose" in argv
    try:
        args = build_parser().parse_args(argv)
        outcome = run(args.input, args.output, rig_options(args, args.debug), flatten=args.flatten,
                      replace=args.replace, report=args.report, preview=args.preview, verbose=verbose)
    except AutoRigError as exc:
        if verbose:
            traceback.print_exc()
        _error(f"usdautorig: error: {exc}")
        return exc.exit_code
    except KeyboardInterrupt:
        _error("usdautorig: interrupted; nothing was written")
        return 130
    if outcome.exit_code != 0:
        _error(f"usdautorig: error: {outcome.reason}")
        return outcome.exit_code
    results, reports = outcome.rigs, outcome.write_reports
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


def entry() -> None:
    """The ``usdautorig`` command: :func:`main`, then out of the process at once.

    Once the rig is written and the output flushed there is nothing left to keep: tearing the
    interpreter down (freeing the meshes' arrays, unloading USD's plugins and the compiled
    modules) took 0.1 s of a 1.5 s rig at 117k triangles.  A batch keeps the normal exit, where
    its worker pool and a Dask client shut down, and so does a process under a profiler or
    coverage, which write their data then.  :func:`main` itself returns, for callers in a
    process of their own.
    """
    argv = sys.argv[1:]
    code = main(argv)
    if (argv and argv[0] == "batch") or sys.getprofile() is not None or sys.gettrace() is not None:
        sys.exit(code)  # a profiler or coverage watching the process writes its data at exit
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a reader that went away (`| head`) or a closed stream
            pass
    os._exit(code)


if __name__ == "__main__":
    entry()
