"""Hard cases on the FE path (issue "hard cases"): the N-four-bar chain through its singular
passages against the 1-DOF oracle and the MBD path, the stiff squeezer's critical step and cost,
and the FE path's cost per step on chain-N.

The measured numbers quoted below come from benchmarks/hard_cases.py (which also runs the longer
and finer cases: four step sizes on the four-bar chain, the kp sweep of the squeezer, chain-N up
to N = 1000 over 1 s). FE runs use kp planned from dt (0.9 of the critical step, damping ratio
0.1) unless a kp is given.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

import twinbody as tb
from twinbody import _core
from twinbody.model import compile_scene
from twinbody.scenes import registry
from twinbody.solvers import explicit, penalty

from oracles import chain, four_bar

# ---- N-four-bar chain --------------------------------------------------------------------------

FB_TIMES = np.linspace(0.0, 20.0, 2001)  # multiples of both FE steps: outputs at the requested times


@pytest.fixture(scope="module")
def fb():
    th, _, B0 = four_bar.solve(FB_TIMES)
    fe = {dt: tb.simulate("four-bar-chain", method="fe", dt=dt, output_times=FB_TIMES) for dt in (1e-4, 5e-5)}
    mbd = tb.simulate("four-bar-chain", rtol=1e-8, output_times=FB_TIMES)  # B0 within 3.3e-4 m of the oracle
    return th, B0, fe, mbd


def test_four_bar_chain_fe_follows_the_oracle_and_the_mbd_path(fb):
    """20 s, dt = 1e-4 (critical step 1.1e-4 s): all 20 passages of the horizontal position on the
    physical branch. Measured: B0 within 0.0484 m of the oracle (tests/oracles/four_bar.py) and
    0.0487 m of MBD GGL at rtol 1e-8 (itself 3.3e-4 m from the oracle); branch spread 3.3e-4 rad
    (a branch change would be of order 1 rad); energy balance K + V + V_pen + D to 4.5e-4 J;
    0.140 J of the 620 J of motion taken by the penalty dampers (the phase error behind the B0
    error). Asserted with a margin of about 1.3."""
    th, B0, fe, mbd = fb
    r = fe[1e-4]
    assert r.t[-1] == 20.0 and four_bar.passages(r.body("V0").angle) == four_bar.passages(th) == 20
    P = four_bar.b0_of(r)
    assert np.linalg.norm(P - B0, axis=1).max() < 0.065
    assert np.linalg.norm(P - four_bar.b0_of(mbd), axis=1).max() < 0.065
    assert four_bar.branch_spread(r).max() < 5e-4
    Eb = r.energy.balance
    assert np.abs(Eb - Eb[0]).max() < 6e-4
    assert 0.0 < r.energy.dissipated[-1] < 0.19
    E = r.energy.total
    assert E[-1] - E[0] == pytest.approx(-r.energy.dissipated[-1], abs=6e-4)


def test_four_bar_chain_fe_at_its_singular_passages(fb):
    """Where MBD loses rank (the 41 output times within 2.9 deg of the horizontal), the penalties
    just carry on: the deflections there (measured 4.0e-6 m at dt 1e-4) are below those elsewhere
    (6.2e-6 m), the vertical links stay parallel (spread 3.0e-4 rad) and the passages take 2.2e-4 of
    the energy the dampers dissipate (2 % of the time). What does change there is the critical step:
    with the t0 penalties it falls to 0.859 of its t0 value (measured on the MBD state at the first
    passage; the joints' effective masses fall from 0.2 to 0.125 kg), which dt = 0.9 x critical
    would exceed; follow_masses softens kp (to 0.90 of its t0 value at 20 s, measured)."""
    th, _, fe, mbd = fb
    r = fe[1e-4]
    sing = four_bar.near_singular(th)
    d = r.constraint_violation
    assert d[sing].max() < 5e-6 and d[sing].max() < d[~sing].max() < 8e-6
    assert four_bar.branch_spread(r)[sing].max() < 4e-4
    D = np.diff(r.energy.dissipated)
    assert D[sing[1:]].sum() < 1e-3 * r.energy.dissipated[-1]
    p = explicit.plan("four-bar-chain", dt=1e-4)
    sys_ = _core.ExplicitSystem(compile_scene(tb.load_scene("four-bar-chain")).model)
    i = int(np.argmax(np.diff(np.floor(th / np.pi)) != 0))  # last output before the first passage
    crit = penalty.critical_step(sys_, mbd.t[i], mbd.q[i], mbd.v[i], p.kp_rows, p.cp_rows, p.offset)
    assert 0.84 < crit.dt / p.critical_dt < 0.88
    assert r.stats["follow_masses"] and 0.85 < min(r.stats["kp_end"][k] / r.stats["kp"][k] for k in r.stats["kp"]) < 0.95


def test_four_bar_chain_fe_error_falls_with_the_step(fb):
    """dt 1e-4 -> 5e-5 (kp x 4): max B0 error against the oracle 0.0484 -> 0.0452 m, deflections
    6.2e-6 -> 2.4e-6 m, balance error 4.5e-4 -> 1.6e-4 J, dissipated 0.140 -> 0.128 J (measured).
    The B0 error falls slowly (order 0.1 here; 0.73 from 1e-4 to 1.25e-5 in benchmarks/hard_cases.py):
    it is the phase error of the energy the penalty dampers take, which barely depends on the
    damping ratio (0.136 J at 0.3) - energy flows from the motion into the penalty modes (undamped,
    damping_ratio 0, the run loses the motion to them: B0 2 m off at 20 s)."""
    th, B0, fe, _ = fb
    err = {dt: np.linalg.norm(four_bar.b0_of(r) - B0, axis=1).max() for dt, r in fe.items()}
    dev = {dt: r.constraint_violation.max() for dt, r in fe.items()}
    bal = {dt: np.ptp(r.energy.balance) for dt, r in fe.items()}
    assert err[5e-5] < err[1e-4]
    assert dev[1e-4] / dev[5e-5] > 2.0
    assert bal[1e-4] / bal[5e-5] > 2.0
    assert fe[5e-5].energy.dissipated[-1] < fe[1e-4].energy.dissipated[-1]


# ---- stiff squeezer ----------------------------------------------------------------------------

SQ_DT = 4e-6  # s: the squeezer's FE step (tests/test_fe_squeezer.py)


def test_stiff_squeezer_fe_step_is_set_by_the_penalties():
    """kp planned from dt = 4e-6 s: the critical step is 4.444e-6 s with the spring k and with 1000 k
    (ratio 1.0000, measured; joint 'B' limits it, the spring holds 7e-7 of the critical mode). The
    spring's own stable step 2 / sqrt(k / m_eff) shrinks by exactly sqrt(1000) (analytic: same m_eff,
    0.0213 kg), from 4.3e-3 to 1.37e-4 s, still 31 times the penalties' step, so it never limits."""
    p1, p2 = (explicit.plan(registry.stiff_squeezer(f), dt=SQ_DT) for f in (1.0, 1000.0))
    assert p2.critical_dt / p1.critical_dt == pytest.approx(1.0, abs=1e-3)
    assert p1.limiting.startswith("joint") and p2.limiting.startswith("joint")
    assert p2.shares["spring 'spring'"] < 1e-3
    assert p2.spring_dt[0] / p1.spring_dt[0] == pytest.approx(1.0 / math.sqrt(1000.0), rel=1e-9)
    assert p2.spring_dt[0] > 25 * p2.critical_dt


def test_stiff_squeezer_fe_step_shrinks_by_sqrt_1000_only_where_the_spring_sets_it():
    """Given kp at every joint: the ratio of the critical steps (1000 k / k) is 1.0000 at kp = 1e9
    and 0.9963 at 1e6 N/m (penalties limit), 0.24 at 1e4 N/m (the spring limits with 1000 k only) and
    0.0333 = 1/30.0 at 1e2 N/m (measured), where the spring limits both; the theory's limit as kp -> 0
    is 1/sqrt(1000) = 1/31.6 from above (the penalties still lower the k model's step a little):
    asserted within [1/31.6, 1/25]. At kp = 1e2 N/m the joints no longer hold (the run stops at
    t = 0.017 s: a deflection above max_separation, benchmarks/hard_cases.py)."""
    ratio = {}
    for kp in (1e9, 1e6, 1e4, 1e2):
        p1, p2 = (explicit.plan(registry.stiff_squeezer(f), kp=kp) for f in (1.0, 1000.0))
        ratio[kp] = p2.critical_dt / p1.critical_dt
        if kp == 1e2:
            assert p1.limiting == p2.limiting == "spring 'spring'"
    assert ratio[1e9] == pytest.approx(1.0, abs=1e-3) and ratio[1e6] == pytest.approx(1.0, abs=1e-2)
    assert 0.15 < ratio[1e4] < 0.35
    assert 1.0 / math.sqrt(1000.0) <= ratio[1e2] < 1.0 / 25.0


def test_stiff_squeezer_costs_the_fe_path_the_same_at_the_same_step():
    """Same dt (4e-6 s, kp from it), same 125000 steps, the same work per step: the CPU ratio of the
    stepping loops (1000 k / k) is 1 in theory, 0.94 measured (minimum of 3 runs each); asserted
    within [0.5, 2]. (The cost does not grow, but the accuracy falls: K1's error over 0.5 s against
    MBD at rtol 1e-10 is 0.35 rad with 1000 k against a 0.38 rad range of motion, benchmarks/hard_cases.py.)"""
    cpu, steps = {}, {}
    for f in (1.0, 1000.0):
        runs = [tb.simulate(registry.stiff_squeezer(f), method="fe", dt=SQ_DT) for _ in range(3)]
        cpu[f] = min(r.stats["cpu_time_stepping"] for r in runs)
        steps[f] = runs[0].stats["steps"]
    assert steps[1.0] == steps[1000.0] == 125000
    assert 0.5 < cpu[1000.0] / cpu[1.0] < 2.0


# ---- chain-N -----------------------------------------------------------------------------------

CHAIN_KP = chain.FE_KP  # N/m: the FE column of the chain-N study (benchmarks/hard_cases.py)


def test_stiff_squeezer_with_its_preload_x1000_jams_the_fe_path_and_it_stops():
    """Same free length, spring 1000 x stiffer (1436 J of spring energy): at dt = 4e-6 the penalty
    dampers take 424 J in the first 1 ms (902 J by 0.05 s, measured with the check off) and the
    crank jams (-2.6 rad at 0.5 s where MBD turns 545 rad): the run stops at the first energy check
    past max_dissipation = 0.1 with a SolverError and .partial; with that check off the accuracy
    check refuses the run at its end (joint E23 opens by 1.8 % of the length scale: the limit is 1 %);
    with both off (accuracy='warn') it runs on into that wrong answer, with an AccuracyWarning.
    At dt = 1e-7 the dampers take 0.064 J in 0.05 s and it runs."""
    scene = registry.stiff_squeezer(1000.0, keep_preload=False)
    with pytest.raises(tb.SolverError, match="penalty dampers absorbed more than max_dissipation") as e:
        tb.simulate(scene, method="fe", dt=4e-6)
    assert 0.0 < e.value.time <= 2e-3 and e.value.partial is not None
    with pytest.raises(tb.SolverError, match="did not hold its joints: joint 'E23' opened by 0.018"):
        tb.simulate(scene, method="fe", dt=4e-6, t_end=0.05, max_dissipation=None)
    with pytest.warns(tb.AccuracyWarning, match="did not hold its joints"):
        r = tb.simulate(scene, method="fe", dt=4e-6, t_end=0.05, max_dissipation=None, accuracy="warn")
    assert r.energy.dissipated[-1] > 800.0
    r = tb.simulate(scene, method="fe", dt=1e-7, t_end=0.05)
    assert 0.0 < r.energy.dissipated[-1] < 0.1


def test_chain_fe_accuracy_matches_mbd_at_rtol_1e6():
    """chain-10 over 1 s, kp = 1e9 N/m at 0.9 x the critical step (dt 4.64e-6 s): the largest
    link-centre position error against MBD at rtol 1e-10 is 2.1e-6 m (the same in every perturbed
    run: the FE step is fixed), that of MBD at rtol 1e-6 2.9e-6 .. 7.9e-6 m (a global error no
    tolerance bounds: the spread of 10 runs with rtol perturbed at the 1e-7 level, docs/testing.md):
    the same order, the accuracy at which the scaling study compares the two paths' costs. Bounds
    3x above the largest seen; the ratio within a decade either way."""
    e_fe, e_mbd, _ = chain.errors(10, CHAIN_KP)
    assert e_fe < 3e-6 and e_mbd < 2.4e-5 and 0.1 < e_fe / e_mbd < 10.0


def test_chain_fe_cost_per_step_is_linear_and_its_step_does_not_shrink():
    """kp = 1e9 N/m: the critical step is 5.11e-6 s at N = 100 and 1000 (5.15e-6 at N = 10: a chain's
    highest penalty frequency saturates), so the steps per simulated second do not grow with N, and
    the cost per step grows like N: 22-23 ns per step and link from N = 100 to 2000 (measured), a
    ratio of 10.4 between N = 1000 and N = 100 (linear: 10), asserted within [5, 20]. Minimum of
    3 runs of 0.05 s each (10870 steps); critical step by Lanczos for both (cheap setup)."""
    us, crit = {}, {}
    for n in (100, 1000):
        runs = [tb.simulate(f"chain-{n}", method="fe", kp=CHAIN_KP, t_end=0.05, critical_method="lanczos")
                for _ in range(3)]
        us[n] = min(r.stats["us_per_step"] for r in runs)
        crit[n] = runs[0].stats["critical_dt"]
    assert crit[1000] == pytest.approx(crit[100], rel=1e-3)
    assert 5.0 < us[1000] / us[100] < 20.0
