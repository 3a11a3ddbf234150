"""Shared fixtures: MBD runs cached for the whole session (several test files read the same run)."""
from __future__ import annotations

import contextlib
import functools
import signal

import pytest

import twinbody as tb


@functools.lru_cache(maxsize=None)
def _mbd_run(scene: str, output_times: tuple | None = None, **options):
    opts = {k: (list(v) if isinstance(v, tuple) else v) for k, v in options.items()}
    return tb.simulate(scene, method="mbd", output_times=None if output_times is None else list(output_times),
                       **opts)


@pytest.fixture(scope="session")
def mbd_run():
    """``mbd_run(scene, output_times=tuple|None, **options)``: tb.simulate on the MBD path, each
    distinct call run once per session. Treat the Result as read-only."""
    return _mbd_run


@contextlib.contextmanager
def _time_limit(seconds: int):
    """Raise TimeoutError in the block after `seconds` (where SIGALRM exists): a solver that loops
    for ever calls back into Python, which is where the alarm lands."""
    if not hasattr(signal, "SIGALRM"):
        yield
        return

    def alarm(signum, frame):
        raise TimeoutError(f"still running after {seconds} s")

    old = signal.signal(signal.SIGALRM, alarm)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


@pytest.fixture(scope="session")
def time_limit():
    """``with time_limit(seconds): ...`` fails a block that hangs instead of waiting for ever."""
    return _time_limit
