"""The paper's scenario on the MBD path (scene "squeezer": torque 0.033 N m for t < 0.1 s, then 0;
0.5 s): the breakpoint, the energy balance and the constraint drift.

Measured on this machine, GGL, outputs every 0.1 ms:

    rtol    steps    max|E - mean E| after 0.1 s   max|dE - W|, t <= 0.1   max |C| (m)   cpu
    1e-8     98993   8.7e-6 (relative)             1.8e-6 of W(0.1)        3.6e-11       1.5 s
    1e-9    143163   9.5e-7                        1.3e-7                  2.7e-12       2.0 s
    1e-10   206417   8.7e-8                        1.6e-8                  7.7e-13       2.6 s

So the issue's "total energy constant after 0.1 s to 1e-6 relative at rtol 1e-8" is NOT met
(8.7e-6; BDF's energy error is proportional to the tolerance and needs rtol <= 1e-9): the test
below asserts the measured rtol 1e-8 drift and that it is BDF's (about 1000 x rtol, falling with
rtol), and the 1e-6 criterion is asserted at rtol 1e-10.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import simpson
import twinbody as tb

from oracles import andrews as ao

T_OFF = 0.1
GRID = tuple(k / 10000 for k in range(5001))   # 0..0.5 s every 0.1 ms; 1000/10000 == 0.1 exactly


@pytest.fixture(scope="module")
def run8(mbd_run):
    return mbd_run("squeezer", output_times=GRID, rtol=1e-8)


@pytest.fixture(scope="module")
def run10(mbd_run):
    return mbd_run("squeezer", output_times=GRID, rtol=1e-10)


@pytest.fixture(scope="module")
def oracle_at_switch_off():
    """The oracle's state at 0.1 s (constant torque up to there): after the switch-off the exact
    total energy stays E(0.1) and the drive work W(0.1) = 0.033 (beta(0.1) - beta0)."""
    return ao.solve([0.0, T_OFF])


def _total_after(res):
    return res.energy.total[res.t >= T_OFF]


def test_breakpoint_hit_exactly(run8):
    """The torque's jump at 0.1 s is a breakpoint: IDA stops exactly there, restarts once, and the
    output grid holds 0.1 exactly (once)."""
    st = run8.stats
    assert st["breakpoints"] == [0.1]
    assert st["breakpoints_reached"] == [0.1]
    assert st["reinitializations"] == 1
    assert np.count_nonzero(run8.t == 0.1) == 1
    drive = run8.drive("drive")
    assert np.all(drive[run8.t < T_OFF] == 0.033) and np.all(drive[run8.t >= T_OFF] == 0.0)
    # no drive, no work after the switch-off (the work integral's rate is exactly 0 there)
    w = run8.energy.work[run8.t >= T_OFF]
    assert np.all(w == w[0])


def test_breakpoint_added_to_any_output_grid(mbd_run):
    """Outputs asked only around the switch-off still get one exactly at it."""
    res = mbd_run("squeezer", output_times=(0.0, 0.05, 0.11), t_end=0.11, rtol=1e-6)
    assert list(res.t) == [0.0, 0.05, 0.1, 0.11]
    assert res.stats["breakpoints_reached"] == [0.1]


def test_ggl_constraint_violation_whole_run(run8):
    """GGL: position violation < 1e-8 m over the whole 0.5 s (measured 3.6e-11 m; the crank turns
    117 times and reaches 1400 rad/s), velocity violation measured 1.4e-7 m/s."""
    assert run8.constraint_violation.max() < 1e-8
    assert run8.velocity_violation.max() < 1e-6
    assert run8.body("K1").angle[-1] > 700   # the run really is the paper's: beta(0.5) ~ 733 rad


def test_energy_drift_after_switch_off_rtol_1e8_is_bdf_dissipation(run8, run10):
    """At rtol 1e-8 the total energy after 0.1 s drifts by 8.7e-6 relative (measured): BDF's
    numerical dissipation, a monotone loss of about 1e3 x rtol over the 117 revolutions, not an
    error of the model: at rtol 1e-10 it is 100 times smaller (8.7e-8). So the issue's 1e-6 at rtol
    1e-8 is not met; 1e-6 holds from rtol 1e-9 (9.5e-7)."""
    E8, E10 = _total_after(run8), _total_after(run10)
    drift8 = np.max(np.abs(E8 - E8.mean())) / E8.mean()
    drift10 = np.max(np.abs(E10 - E10.mean())) / E10.mean()
    assert 2e-6 < drift8 < 2e-5
    assert E8[-1] < E8[0]                 # dissipation: energy is lost, not gained
    assert 30 < drift8 / drift10 < 300    # proportional to the tolerance


def test_energy_constant_after_switch_off(run10, oracle_at_switch_off):
    """No drive and no damping after 0.1 s: kinetic + spring energy constant to 1e-6 relative
    (rtol 1e-10, measured 8.7e-8), and equal to the oracle's E(0.1) (measured 4.9e-8)."""
    E = _total_after(run10)
    assert np.max(np.abs(E - E.mean())) <= 1e-6 * E.mean()
    E_ref = oracle_at_switch_off.total_energy[-1]
    assert E.mean() == pytest.approx(E_ref, rel=1e-6)
    assert E_ref == pytest.approx(4.7137066, rel=1e-7)   # 0.033 (beta(0.1) - beta0) + E(0)


@pytest.mark.parametrize("which", ["run8", "run10"])
def test_work_is_the_integral_of_torque_times_crank_speed(which, request):
    """res.energy.work (integrated by IDA as a DAE component) against an independent quadrature of
    drive * omega_K1 (Simpson on the 0.1 ms output grid) at 0.02, 0.04, ..., 0.1 s. At t = 0.1 the
    law already gives 0 (segments hold from their start time on): the integrand's left limit
    0.033 is used there. Measured 1.2e-8 (rtol 1e-8) and 4.2e-9 (rtol 1e-10) of W(0.1) (with the
    value 0 at 0.1 instead, the trapezoid would be off by 7e-4: the right/left-limit matters)."""
    res = request.getfixturevalue(which)
    W = res.energy.work
    k_off = int(np.flatnonzero(res.t == T_OFF)[0])
    tq = res.drive("drive").copy()
    assert tq[k_off - 1] == 0.033
    tq[k_off] = tq[k_off - 1]
    power = tq * res.body("K1").angular_velocity
    for k in range(200, k_off + 1, 200):          # 0.02, ..., 0.1 s: even numbers of intervals
        quad = simpson(power[:k + 1], x=res.t[:k + 1])
        assert abs(quad - W[k]) <= 1e-7 * W[k_off], (res.t[k], quad, W[k])


def test_energy_gain_equals_drive_work(run8, run10, oracle_at_switch_off):
    """Before 0.1 s the energy gained is the torque's work: max |E(t) - E(0) - W(t)| within 1e-6
    of W(0.1) at rtol 1e-10 (measured 1.6e-8; at rtol 1e-8 it is 1.8e-6, reported, not asserted).
    The balance E - W stays constant across the switch-off too, and W(0.1) agrees with the
    oracle's 0.033 (beta(0.1) - beta0) (measured 2e-9)."""
    e = run10.energy
    before = run10.t <= T_OFF
    W01 = e.work[before][-1]
    assert np.max(np.abs(e.total[before] - e.total[0] - e.work[before])) <= 1e-6 * W01
    assert np.ptp(e.balance) <= 1e-6 * W01                      # whole run; measured 1.4e-7
    assert W01 == pytest.approx(oracle_at_switch_off.drive_work[-1], rel=1e-7)
    # rtol 1e-8: the same identity holds to its (looser) accuracy, within 1e-5 (measured 1.8e-6)
    e8, before8 = run8.energy, run8.t <= T_OFF
    assert np.max(np.abs(e8.total[before8] - e8.total[0] - e8.work[before8])) <= 1e-5 * e8.work[before8][-1]


def test_energy_check_accepts_a_scene_at_rest():
    """A bar pinned at one end, no gravity, no springs, no drives, at rest: the exact motion is rest,
    and every joule of the balance is rounding (about 1e-24 J), which is 100 % of an energy scale that is
    rounding too. The check compares it with the kinetic energy the velocity tolerance cannot
    resolve (sum m x atol_v^2, atol_v = rtol x the scene's length scale x velocity_scale: 6e-14 J
    here): no error, no warning, and the bar does not move."""
    import warnings

    s = tb.Scene("rest", gravity=[0.0, 0.0], t_end=1.0)
    s.add_ground_point("O", [0.0, 0.0])
    s.add_body("bar", mass=1.0, inertia=1.0 / 12, position=[0.5, 0.0], points={"a": [-0.5, 0.0]})
    s.add_revolute("pin", "ground", "O", "bar", "a")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = tb.simulate(s)
    assert r.meta["status"] == "ok" and r.stats["energy_balance_tolerance"] > 0
    assert np.max(np.abs(r.body("bar").angle)) < 1e-9  # atol on the angle: rtol x 1 rad = 1e-6
