"""A stage's work run in a thread beside the main line of stages, for the machine's second core.

The pipeline's main line (silhouette, body map, slices, joints) is mostly many small ray casts and
Python; work that does not depend on it -- the weights' proxy, the parts' orientation -- is mostly
large numpy passes, which let go of the GIL, so the two share the cores.  The work is a plain
function of its arguments: the result is the same as called inline, on any number of cores.
"""

from __future__ import annotations

import threading
import time


class Beside:
    """``function(*args, **kwargs)`` started at once in a daemon thread (a character refused before
    the result is needed does not wait for it); :meth:`result` waits for it and returns it, or
    raises what it raised."""

    def __init__(self, function, *args, _inline: bool = False, **kwargs):
        self.seconds = 0.0  # how long the function ran in its thread
        self._result = self._error = None
        self._thread = threading.Thread(target=self._run, args=(function, args, kwargs), daemon=True)
        if _inline:
            self._run(function, args, kwargs)
        else:
            self._thread.start()

    @classmethod
    def inline(cls, function, *args, **kwargs) -> "Beside":
        """The same, run at once in the calling thread: for work too short to be worth a thread, or
        that would wait in one for the GIL (Embree's scene commit and casts hold it)."""
        return cls(function, *args, _inline=True, **kwargs)

    def _run(self, function, args, kwargs):
        start = time.perf_counter()
        try:
            self._result = function(*args, **kwargs)
        except BaseException as exc:  # raised where the result is asked for
            self._error = exc
        self.seconds = time.perf_counter() - start

    def result(self):
        if self._thread.is_alive():
            self._thread.join()
        if self._error is not None:
            raise self._error
        return self._result
