"""Opening a USD file for reading, and refusing it in one line when it is broken.

Everything a user can get wrong before any geometry is read -- a missing path, a directory, a pipe,
an empty file, an extension no USD format reads, a file USD cannot parse or compose -- is answered
here, with USD's own reason and without its C++ locations.
"""

from __future__ import annotations

import os
import re
import stat

from pxr import Sdf, Tf, Usd

from .errors import InputError, UsageError


def open_stage(path: str) -> Usd.Stage:
    """Open a stage for reading, with payloads loaded; refuse it in one line if it is broken."""
    if not os.path.exists(path):
        raise UsageError(f"{path}: no such file")
    if os.path.isdir(path):
        raise UsageError(f"{path}: is a directory, not a USD file")
    if not stat.S_ISREG(os.stat(path).st_mode):
        # A pipe or a device would block the read, or never end.
        raise InputError(f"{path}: not a regular file (a pipe, socket or device)")
    if os.path.getsize(path) == 0:
        raise InputError(f"{path}: empty file")
    extension = os.path.splitext(path)[1].lstrip(".")
    if not extension or Sdf.FileFormat.FindByExtension(extension) is None:
        raise InputError(f"{path}: no USD file format reads {('.' + extension) if extension else 'a file without an extension'} "
                         "(expected .usd, .usda, .usdc or .usdz)")
    # USD reports through its diagnostic system (printed to stderr); collect instead, so that
    # a refusal is one line of ours.
    from pxr import UsdUtils

    diagnostics = UsdUtils.CoalescingDiagnosticDelegate()
    stage = None
    try:
        stage = Usd.Stage.Open(path, Usd.Stage.LoadAll)
    except Tf.ErrorException as exc:
        reason = _tf_commentary(exc) or _diagnostic_text(diagnostics)
        raise InputError(f"{path}: not a readable USD file ({reason})") from None
    finally:
        said = _diagnostic_text(diagnostics)
        del diagnostics
    if stage is None:
        raise InputError(f"{path}: not a readable USD file ({said})")
    problems = [str(e) for e in _composition_errors(stage)]
    if problems or said:
        raise InputError(f"{path}: composition errors: {_first_line(problems[0] if problems else said)}")
    return stage



def _composition_errors(stage: Usd.Stage) -> list:
    getter = getattr(stage, "GetCompositionErrors", None)
    return list(getter()) if getter is not None else []


def _diagnostic_text(delegate) -> str:
    """The first USD diagnostic's own words (no C++ function or file:line), or ''."""
    for item in delegate.TakeUncoalescedDiagnostics():
        text = item.commentary if hasattr(item, "commentary") else str(item)
        if text:
            return _first_line(text)
    return ""


def _tf_commentary(exc) -> str:
    """USD's reason from a Tf.ErrorException, without the C++ location prefix."""
    text = " ".join(str(exc).split())
    for marker in ("Error in ", "Coding Error in ", "Runtime Error in "):
        if marker in text and " -- " in text:
            text = text.split(" -- ", 1)[1]
    # "Error in 'Func' at line N in file F : 'reason'"
    text = re.sub(r"^.*?Error in '[^']*' at line \d+ in file \S+ : ", "", text)
    # pxr also adds "(in 'Func' at line N of 'file')" clauses: drop them.
    text = re.sub(r"\(in '[^']*' at line \d+ of '[^']*'\)", "", text)
    text = re.sub(r"\s+", " ", text).strip(" -:")
    return _first_line(text)


def _first_line(value) -> str:
    text = " ".join(str(value).split())
    return text if len(text) <= 160 else text[:157] + "..."
