"""The FE path's a-posteriori accuracy check (solvers/explicit_checks.py, accuracy_check): too coarse
steps (penalties planned from them too soft for the motion) no longer pass silently."""
from __future__ import annotations

import warnings

import numpy as np
import pytest

import twinbody as tb
from twinbody import _core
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


@pytest.mark.parametrize("generic", [False, True])
@pytest.mark.parametrize("name, dt, t_end", [("squeezer", 4e-6, 0.01), ("slider-crank", 1e-4, 0.2),
                                             ("robot", 3.75e-5, 0.1), ("bricard", 1e-4, 0.1)])
def test_check_maxima_are_those_of_the_result_columns(name, dt, t_end, generic):
    """The check's energy scale and penalty share (explicit_checks.EnergyMaxima: the stepper's own
    energies and largest joint reaction at each row, kept while recording) against the same maxima
    taken over the Result's derived columns (max |K|, max |V - V0|, max |W|, max D, the largest
    |reaction_force| times the length scale): the same quantities evaluated in another order, so
    equal to rounding: within 64 eps of the sum of the terms' magnitudes (measured: equal, or 1 ulp
    apart). Planar point joints (the fast kernel), a prismatic joint and a motion (the generic rows;
    the motion's force is no reaction), spatial joints; ``generic``: every joint on the generic
    rows (the core's joint evaluation); row block by row block (a progress callback: a C++ call per
    1 % of the run)."""
    ts = np.linspace(0.0, t_end, 301)
    calls = []
    r = tb.simulate(name, method="fe", dt=dt, t_end=t_end, output_times=ts, progress=calls.append, generic=generic)
    assert len(calls) > 50
    E, L = r.energy, explicit_checks.length_scale(tb.model.compile_scene(tb.load_scene(name)))
    F = np.asarray(r.reaction_force)
    terms = [np.abs(E.kinetic).max(), np.abs(E.potential - E.potential[0]).max(), np.abs(E.work).max(),
             np.abs(E.dissipated).max(), L * np.sqrt(np.sum(F * F, axis=-1)).max()]
    scale = sum(terms)
    big = sum(np.abs(x).max() for x in (E.kinetic, E.potential, E.work, E.dissipated)) + terms[-1]
    share = E.penalty.max() / scale
    assert scale > 0 and terms[-1] > 0 and share > 0
    assert abs(r.stats["penalty_energy_share"] - share) <= 64 * np.finfo(float).eps * big / scale * share


def _deflections_numpy(sep, e, length, rot, first, count, angles):
    """The deflection maxima as numpy forms them (the Python check before it moved into C++):
    ratio = sep / length, np.maximum with each rotational joint's np.linalg.norm of its rows,
    np.argmax over the rows flattened, the angles' largest by np.fmax."""
    ratio = sep / length
    for a, j in enumerate(rot):
        ang = np.linalg.norm(e[:, first[a]:first[a] + count[a]], axis=1)
        angles[j] = np.fmax(angles[j], np.fmax.reduce(ang))
        ratio[:, j] = np.maximum(ratio[:, j], ang)
    i = int(np.argmax(ratio)) if ratio.size else -1
    return (float(ratio.flat[i]) if i >= 0 else -np.inf), i


@pytest.mark.parametrize("case", range(6))
def test_the_deflection_maxima_are_numpys(case):
    """_core.deflection_maxima (explicit_run.cpp), the FE accuracy check's pass over its rows,
    against numpy's forms of the same maxima on random rows: the same largest ratio and index (first
    largest; a NaN first, as np.argmax), and the same angle maxima (NaN rows skipped, as np.fmax), to
    the bit for the values (the same divisions, squares summed in row order, square roots). Cases
    with ties, NaN rows and joints without rotational rows."""
    rng = np.random.default_rng(case)
    n, nj = int(rng.integers(1, 40)), int(rng.integers(1, 9))
    counts = [int(c) for c in rng.integers(0, 4, nj)]
    rot = [j for j in range(nj) if counts[j]]
    first, ne = [], 0
    for j in range(nj):
        ne += int(rng.integers(0, 3))
        if counts[j]:
            first.append(ne)
            ne += counts[j]
    sep, e = rng.random((n, nj)), rng.normal(size=(n, ne)) * 0.3
    if case % 2:
        sep[rng.integers(0, n), :] = sep.max()  # ties: the first wins
    if case >= 4:
        e[rng.integers(0, n), :] = np.nan  # a NaN row: it wins the ratio, the angles skip it
        sep[rng.integers(0, n), 0] = np.nan
    count = [counts[j] for j in rot]
    a_cpp, a_np = np.zeros(nj), np.zeros(nj)
    got = _core.deflection_maxima(sep, e, 0.7, rot, first, count, a_cpp)
    want = _deflections_numpy(sep, e, 0.7, rot, first, count, a_np)
    assert got[1] == want[1]
    assert (got[0] == want[0]) or (np.isnan(got[0]) and np.isnan(want[0]))
    np.testing.assert_array_equal(a_cpp, a_np)
    with pytest.raises(ValueError, match="out of range"):
        _core.deflection_maxima(sep, e, 0.7, [0], [ne], [1], a_cpp)


@pytest.mark.parametrize("case", range(4))
def test_the_energy_maxima_are_numpys(case):
    """_core.energy_maxima (explicit_run.cpp), the FE accuracy check's pass over its totals rows
    (work, dissipated, penalty energy, kinetic, potential, reaction), against numpy: np.max of
    |W|, |D|, |K|, |V - V0| and the reaction (a NaN propagates), np.argmax of the penalty energy
    (first largest, or the first NaN); the same values bit for bit (abs, one subtraction, maxima)."""
    rng = np.random.default_rng(100 + case)
    n = int(rng.integers(1, 50))
    tot = rng.normal(size=(n, 6))
    if case % 2:
        tot[rng.integers(0, n), 2] = tot[:, 2].max()  # a tie: the first wins
    if case >= 2:
        tot[rng.integers(0, n), int(rng.integers(0, 6))] = np.nan
    v0 = float(tot[0, 4])
    got = _core.energy_maxima(tot, v0)
    a = np.abs(tot[:, :5])
    a[:, 4] = np.abs(tot[:, 4] - v0)
    m = a.max(axis=0)
    want = (m[0], m[1], m[3], m[4], tot[:, 5].max(), tot[int(np.argmax(tot[:, 2])), 2], int(np.argmax(tot[:, 2])))
    np.testing.assert_array_equal(np.array(got[:6]), np.array(want[:6]))
    assert got[6] == want[6]
    with pytest.raises(ValueError, match="n x 6"):
        _core.energy_maxima(tot[:, :5], v0)
