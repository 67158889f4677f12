"""beside.Beside: a stage's work in a thread of its own gives what the call inline gives."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from usd_autorig.beside import Beside


def test_result_is_the_inline_result_and_the_time_is_recorded():
    rng = np.random.default_rng(1)
    a = rng.random((300, 300))
    job = Beside(np.linalg.matrix_power, a, 3)
    assert np.array_equal(job.result(), np.linalg.matrix_power(a, 3))
    assert job.seconds > 0


def test_an_error_reaches_the_caller_of_result():
    def broken():
        raise ValueError("decimation failed")

    job = Beside(broken)
    with pytest.raises(ValueError, match="decimation failed"):
        job.result()


def test_the_thread_is_a_daemon_so_a_refused_character_does_not_wait_for_it():
    release = threading.Event()
    job = Beside(release.wait, 10)
    assert job._thread.daemon and job._thread.is_alive()
    release.set()
    assert job.result() is True


def test_inline_runs_at_once_in_the_calling_thread():
    seen = []
    job = Beside.inline(lambda: seen.append(threading.current_thread()) or 7)
    assert seen == [threading.current_thread()]
    assert job.result() == 7
