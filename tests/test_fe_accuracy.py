"""The FE path's a-posteriori accuracy check (solvers/explicit_checks.py, accuracy_check): too coarse
steps (penalties planned from them too soft for the motion) no longer pass silently."""
from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

import twinbody as tb
from twinbody.solvers import explicit_checks


def test_squeezer_at_a_coarse_step_is_refused():
    """The issue's case: the squeezer at dt = 1e-4 s over 0.05 s came back ok with the crank at
    22.7 rad where MBD has 33.8. Now the run stops (the penalty dampers absorb the motion), and
    with that check off the accuracy check refuses it: joint deflection 1.9 % of the length
    scale (limit 1 %), with the Result in .partial."""
    with pytest.raises(tb.SolverError):
        tb.simulate("squeezer", method="fe", dt=1e-4, t_end=0.05)
    with pytest.raises(tb.SolverError, match=r"did not hold its joints: joint '\w+' opened by 0\.01\d") as ei:
        tb.simulate("squeezer", method="fe", dt=1e-4, t_end=0.05, max_dissipation=None)
    part = ei.value.partial
    assert part.meta["status"] == "failed" and part.t[-1] == pytest.approx(0.05)
    assert explicit_checks.DEFLECTION_RAISE < part.stats["max_deflection_ratio"] < 0.03


def test_squeezer_at_a_marginal_step_warns_and_at_the_papers_step_is_quiet():
    """dt = 3e-5 s: the crank is 0.53 rad off MBD at 0.05 s; deflection ratio 2.3e-3 (between the
    warning at 1e-3 and the error at 1e-2): an AccuracyWarning, the Result returned. dt = 4e-6 s
    (the paper's): 3.7e-5 and 2.4e-5, no warning."""
    with pytest.warns(tb.AccuracyWarning, match="did not hold its joints"):
        r = tb.simulate("squeezer", method="fe", dt=3e-5, t_end=0.05)
    assert explicit_checks.DEFLECTION_WARN < r.stats["max_deflection_ratio"] < explicit_checks.DEFLECTION_RAISE
    with warnings.catch_warnings():
        warnings.simplefilter("error", tb.AccuracyWarning)
        r = tb.simulate("squeezer", method="fe", dt=4e-6, t_end=0.05)
    assert r.stats["max_deflection_ratio"] < 1e-4 and r.stats["penalty_energy_share"] < 1e-4
    off = tb.simulate("squeezer", method="fe", dt=1e-4, t_end=0.05, max_dissipation=None, accuracy="off")
    assert off.meta["status"] == "ok" and off.stats["max_deflection_ratio"] > explicit_checks.DEFLECTION_RAISE


def test_a_step_longer_than_the_run_is_refused():
    """`run --method fe --dt 1` on a 0.2 s run took 0 steps and said ok."""
    with pytest.raises(tb.SolverError, match=r"dt = 1 s is longer than the run .* not take a single step"):
        tb.simulate("pendulum", method="fe", dt=1.0, t_end=0.2)
    with pytest.raises(tb.SolverError, match="unknown accuracy='loose'"):
        tb.simulate("pendulum", method="fe", dt=1e-3, t_end=0.2, accuracy="loose")


@pytest.mark.parametrize("shape", [(400, 10, 2), (400, 3, 3), (5, 2, 1), (6, 0, 3), (0, 4, 3)])
def test_largest_reaction_norm_is_numpys(shape):
    """The check's largest joint reaction (explicit_checks._largest_norm) is np.max of np.linalg.norm over
    the last axis, bit for bit (the squares summed in the same order; sqrt is monotonic and
    correctly rounded, so the root of the largest square is the largest root), 0 without joints,
    NaN when a reaction is NaN: magnitudes over 16 decades."""
    rng = np.random.default_rng(7)
    x = rng.standard_normal(shape) * 10.0 ** rng.integers(-8, 8, shape)
    assert explicit_checks._largest_norm(x) == float(np.max(np.linalg.norm(x, axis=-1), initial=0.0))
    if x.size:
        x.flat[x.size // 2] = np.nan
        assert math.isnan(explicit_checks._largest_norm(x))
