"""Output paths and atomic files: refuse an OUT that cannot be written, and make it appear whole.

The file appears atomically (temp file in OUT's directory, then ``os.replace``): a failure or a
SIGINT/SIGTERM leaves an existing OUT byte-identical and no temp file behind.
"""

from __future__ import annotations

import os
import signal
import tempfile
import threading
import time as time_module
from contextlib import contextmanager

from pxr import Sdf, Tf, UsdUtils

from .errors import RigFailure, UsageError

EXTENSIONS = (".usda", ".usdc", ".usd", ".usdz")

# usdz entries carry the file's mtime as a local-time DOS date: a fixed local date keeps two
# packagings byte-identical, in any time zone.
_USDZ_DATE = (2000, 1, 1, 0, 0, 0, 0, 0, -1)


def check_output_path(input_path: str, output_path: str, flatten: bool) -> str:
    """Refuse an OUT that cannot be written as asked; return its absolute path."""
    out = os.path.abspath(output_path)
    ext = extension(out)
    if ext not in EXTENSIONS:
        raise UsageError(f"{output_path}: unknown output extension {ext or '(none)'!r}; use one of {', '.join(EXTENSIONS)}")
    if ext == ".usdz" and not flatten:
        raise UsageError(f"{output_path}: .usdz output needs --flatten (a package cannot sublayer its input)")
    parent = os.path.dirname(out)
    if not os.path.exists(parent):
        raise UsageError(f"{output_path}: output directory {parent} does not exist")
    if not os.path.isdir(parent):
        raise UsageError(f"{output_path}: {parent} is not a directory")
    if os.path.isdir(out):
        raise UsageError(f"{output_path}: is a directory")
    if not os.access(parent, os.W_OK):
        raise UsageError(f"{output_path}: output directory {parent} is not writable")
    if same_file(input_path, out):
        raise UsageError(f"{output_path}: output is the input file; IN is never overwritten")
    return out


def check_input_layer(stage, input_path: str, output_path: str, out: str):
    """The stage's root layer, checked to be IN as it is on disk, and OUT none of the layers it
    depends on (writing it would change IN)."""
    in_layer = stage.GetRootLayer()
    if not same_file(in_layer.realPath or in_layer.identifier, input_path):
        raise RigFailure(f"{output_path}: the stage given is not opened on {input_path}")
    if in_layer.dirty:
        raise RigFailure(f"{input_path}: the input layer has unsaved edits in memory; OUT would not match IN")
    if any(same_file(layer.realPath, out) for layer in stage.GetUsedLayers() if layer.realPath):
        raise UsageError(f"{output_path}: is a layer the input depends on; writing it would change IN")
    return in_layer


@contextmanager
def atomic_output(path: str):
    """Yield a hidden temp path next to ``path``; on success it replaces ``path`` atomically.

    On any exception, and on SIGINT/SIGTERM (handlers installed for the duration, old ones
    restored), the temp file is removed and an existing ``path`` is left untouched.  SIGINT then
    raises KeyboardInterrupt, SIGTERM SystemExit(143).
    """
    path = os.path.abspath(path)
    directory, name = os.path.split(path)
    tmp = os.path.join(directory, f".{name}.tmp-{os.getpid()}{extension(name)}")

    def remove_tmp():
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass

    def on_signal(signum, _frame):
        remove_tmp()
        if signum == signal.SIGINT:
            raise KeyboardInterrupt
        raise SystemExit(128 + signum)

    previous = {}
    # signal.signal only works in the main thread; elsewhere the exception path still cleans up.
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, on_signal)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        remove_tmp()
        raise
    finally:
        for sig, handler in previous.items():
            # None: a handler installed outside Python; the default is the nearest we can restore.
            signal.signal(sig, signal.SIG_DFL if handler is None else handler)


def export(root: Sdf.Layer, out: str, in_layer, input_path: str, flatten: bool, where: str) -> None:
    ext = extension(out)
    if not flatten:
        # A copy, so that the working stage does not recompose against an unresolvable path.
        final = Sdf.Layer.CreateAnonymous(ext)
        final.TransferContent(root)
        final.subLayerPaths.clear()
        final.subLayerPaths.append(input_reference(input_path, out))
    else:
        final = root
    try:
        with atomic_output(out) as tmp:
            if ext == ".usdz":
                with tempfile.TemporaryDirectory(dir=os.path.dirname(out), prefix=".autorig-") as scratch:
                    # Named after OUT: the name is the package's root layer entry.
                    inner = os.path.join(scratch, os.path.splitext(os.path.basename(out))[0] + ".usdc")
                    if not final.Export(inner):
                        raise RigFailure(f"{where}: could not write the layer to package")
                    stamp = time_module.mktime(_USDZ_DATE)
                    os.utime(inner, (stamp, stamp))
                    if not UsdUtils.CreateNewUsdzPackage(Sdf.AssetPath(inner), tmp):
                        raise RigFailure(f"{where}: could not create the usdz package")
            elif not final.Export(tmp):
                raise RigFailure(f"{where}: could not write the layer")
    except Tf.ErrorException as exc:
        raise UsageError(f"{where}: cannot write: {first_line(exc)}") from None
    except OSError as exc:
        raise UsageError(f"{where}: cannot write: {exc.strerror or exc}") from None


def input_reference(input_path: str, out: str) -> str:
    """IN as OUT refers to it: relative to OUT's folder, so that the pair can move together."""
    rel = os.path.relpath(os.path.abspath(input_path), os.path.dirname(out)).replace(os.sep, "/")
    return rel if rel.startswith("../") else f"./{rel}"


def extension(path: str) -> str:
    return os.path.splitext(path)[1].lower()


def same_file(a: str, b: str) -> bool:
    if not a or not b:
        return False
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def first_line(value) -> str:
    return " ".join(str(value).split())[:300]
