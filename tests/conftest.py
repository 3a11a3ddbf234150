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


# ---- perturbed runs: the spread that a test's bound must sit outside ---------------------------------
#
# `python -m pytest --perturb K` (K a small nonzero integer) runs the suite with every MBD run's rtol
# scaled by (1 + K 1e-7) and every FE run's penalty damping ratio by (1 + K 1e-9): changes far below
# anything a test asserts, which move IDA's step sequence and the FE trajectory the way another CPU's
# or compiler's rounding does. A test that passes with K = 0 but fails for some K asserts a value
# that only one set of bits gives (docs/testing.md). Not part of CI's passes: a study for reviews.


def pytest_addoption(parser):
    parser.addoption("--perturb", type=int, default=0,
                     help="scale MBD rtol by (1 + K 1e-7) and the FE damping ratio by (1 + K 1e-9) (docs/testing.md)")


@pytest.fixture(autouse=True, scope="session")
def _perturbed_runs(request):
    k = request.config.getoption("--perturb")
    if not k:
        yield
        return
    import inspect

    from twinbody.solvers import explicit, ida
    from twinbody.solvers.simulate import solver_options

    mbd, fe = ida.solve, explicit.solve
    rtol0 = inspect.signature(mbd).parameters["rtol"].default
    zeta0 = inspect.signature(fe).parameters["damping_ratio"].default

    @functools.wraps(mbd)  # simulate() reads the options from the signature
    def mbd_perturbed(cs, **options):
        rtol = options.get("rtol", rtol0)
        if isinstance(rtol, (int, float)) and rtol > 0:
            options["rtol"] = rtol * (1 + k * 1e-7)
        return mbd(cs, **options)

    @functools.wraps(fe)
    def fe_perturbed(scene, **options):
        zeta = options.get("damping_ratio", zeta0)
        if isinstance(zeta, (int, float)) and zeta > 0:
            options["damping_ratio"] = zeta * (1 + k * 1e-9)
        return fe(scene, **options)

    solver_options.cache_clear()
    ida.solve, explicit.solve = mbd_perturbed, fe_perturbed
    yield
    ida.solve, explicit.solve = mbd, fe
    solver_options.cache_clear()
