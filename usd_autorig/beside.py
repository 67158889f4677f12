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

    def __init__(self, function, *args, **kwargs):
        self.seconds = 0.0  # how long the function ran in its thread
        self._result = self._error = None
        self._thread = threading.Thread(target=self._run, args=(function, args, kwargs), daemon=True)
        self._thread.start()

    def _run(self, function, args, kwargs):
        start = time.perf_counter()
        try:
            self._result = function(*args, **kwargs)
        except BaseException as exc:  # raised where the result is asked for
            self._error = exc
        self.seconds = time.perf_counter() - start

    def result(self):
        self._thread.join()
        if self._error is not None:
            raise self._error
        return self._result
