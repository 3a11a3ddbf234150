"""The FE path (penalty joints + central differences) on Andrews' squeezer, against the MBD path and
the minimal-coordinate oracle: the checks of the FE-path issue, with measured numbers.

References: the MBD path at rtol 1e-9 (its own error against the oracle over the 0.5 s paper
scenario: 2.3e-4 rad in K1, 4.3e-5 in K3, 4.7e-6 in K5, under 1 % of the FE differences asserted
here) and tests/oracles/andrews.py (IVP test set problem, t = 0.03 s). The paper (Jayakumar & Wasfy,
Figs. 6-8) gives the qualitative observations measured here: FE reactions oscillate about the MBD
ones, the time average matches, the amplitude is smaller and the frequency higher at dt = 1e-6
than at 4e-6, and smoothed inputs remove the oscillation.

All FE runs use the defaults unless stated: kp from dt (the largest stable values at 0.9 of the
critical step), penalty damping ratio 0.1.
"""
import numpy as np
import pytest

import twinbody as tb
from twinbody import analysis as an
from oracles import andrews as ao

DTS = (4e-6, 1e-6)
T_END = 0.5
COARSE = 5e-4                         # s: the common output grid of every run (multiple of both dt)
DENSE = [(0.0, 0.010), (0.2, 0.203), (0.4, 0.403)]   # windows recorded at every step
WINDOW = 5e-4                         # s: the moving-average window (>= 2.7 periods of the slowest
                                      # penalty mode that shows at B: 5.4 kHz at dt = 4e-6)
OSC = (0.75e-3, 9.5e-3)               # s: where the oscillations are compared (after the 0.5 ms ramps)
RAMP = 5e-4                           # s: the paper's smoothing time (Fig. 8)


def grid(dt, windows=DENSE, t_end=T_END):
    pts = [np.arange(0.0, t_end + 1e-12, COARSE)]
    pts += [a + dt * np.arange(int(round((min(b, t_end) - a) / dt)) + 1) for a, b in windows if a < t_end]
    return np.unique(np.round(np.concatenate(pts) / dt) * dt)


@pytest.fixture(scope="module")
def mbd():
    return tb.simulate("squeezer", method="mbd", rtol=1e-9, output_times=grid(4e-6))


@pytest.fixture(scope="module")
def fe():
    return {dt: tb.simulate("squeezer", method="fe", dt=dt, output_times=grid(dt)) for dt in DTS}


@pytest.fixture(scope="module")
def variants():
    """Step input, the paper's linear ramp, the cosine ramp and the equilibrium start, 0.03 s."""
    out = {}
    for dt in DTS:
        g = grid(dt, [(0.0, 0.010)], t_end=0.03)
        out[dt] = {
            "step": tb.simulate("squeezer", method="fe", dt=dt, t_end=0.03, output_times=g),
            "linear": tb.simulate("squeezer", method="fe", dt=dt, t_end=0.03, output_times=g, smoothing=RAMP),
            "cosine": tb.simulate("squeezer", method="fe", dt=dt, t_end=0.03, output_times=g, smoothing=RAMP,
                                  smoothing_shape="cosine"),
            "equilibrium": tb.simulate("squeezer", method="fe", dt=dt, t_end=0.03, output_times=g,
                                       equilibrium_start=True),
        }
    return out


def on_coarse(res, values):
    ts = np.arange(0.0, res.t[-1] + 1e-12, COARSE)
    return ts, values[[res.at(t) for t in ts]]


def angle_errors(res, ref):
    out = {}
    for b in ("K1", "K3", "K5"):
        ts, a = on_coarse(res, res.body(b).angle)
        _, r = on_coarse(ref, ref.body(b).angle)
        out[b] = float(np.max(np.abs(a - r)))
    return out


# ----------------------------------------------------------------------------- motion
def test_output_times_are_the_requested_ones(fe, mbd):
    for dt, r in fe.items():
        ts, t = on_coarse(r, r.t)
        assert np.max(np.abs(t - ts)) < 1e-12
        assert r.stats["steps"] == round(T_END / dt)
        assert r.stats["dt"] == dt and r.meta["method"] == "fe"


def test_angles_agree_with_mbd_and_improve_with_dt(fe, mbd):
    """Max |angle error| over the 0.5 s run, on a 0.5 ms grid. Measured (rad):
    dt = 4e-6: K1 0.673, K3 0.112, K5 0.0142;  dt = 1e-6: K1 0.0341, K3 0.00538, K5 0.000682.
    K1 turns through 731 rad, so 0.67 rad is 0.09 % of the crank angle (a phase error, from the
    penalty compliance, the scheme's error and the 0.0028 J the penalty dampers take out). The
    errors fall by 20-21x for 4x smaller dt (penalty deflection and the scheme's error are both
    O(dt^2))."""
    e4, e1 = angle_errors(fe[4e-6], mbd), angle_errors(fe[1e-6], mbd)
    for b, tol in (("K1", 0.75), ("K3", 0.125), ("K5", 0.016)):
        assert e4[b] < tol, (b, e4[b])
    for b, tol in (("K1", 0.038), ("K3", 0.006), ("K5", 0.00076)):
        assert e1[b] < tol, (b, e1[b])
    for b in e4:
        assert e1[b] < e4[b] / 15, (b, e4[b], e1[b])        # the trend: better than 15x for 4x dt


def test_testset_against_the_oracle():
    """IVP test-set problem (constant torque) at t = 0.03 s against the minimal-coordinate oracle.
    Measured at dt = 1e-6: absolute angles within 2.4e-4 rad (K1: 15.8 rad), angular velocities
    within 0.121 rad/s (1.1e-4 of the largest, 1140 rad/s); at dt = 2e-6 both are 4x larger."""
    ref = ao.solve([0.0, 0.03])
    err = {}
    for dt in (2e-6, 1e-6):
        r = tb.simulate("squeezer-testset", method="fe", dt=dt, output_times=[0.0, 0.03])
        k = r.at(0.03)
        assert abs(r.t[k] - 0.03) < 1e-12
        phi = np.array([r.body(f"K{i}").angle[k] for i in range(1, 8)])
        om = np.array([r.body(f"K{i}").angular_velocity[k] for i in range(1, 8)])
        err[dt] = (np.max(np.abs(phi - ref.phi[-1])), np.max(np.abs(om - ref.omega[-1])))
    assert err[1e-6][0] < 3e-4
    assert err[1e-6][1] < 1.5e-4 * np.max(np.abs(ref.omega[-1]))
    assert 3.5 < err[2e-6][0] / err[1e-6][0] < 4.5        # second order in dt
    assert 3.5 < err[2e-6][1] / err[1e-6][1] < 4.5


# ----------------------------------------------------------------------------- reaction at B
def test_b_reaction_time_average_matches_mbd(fe, mbd):
    """Time averages of the raw FE reaction at B (ground on K3) over 0.5 ms windows against the
    MBD reaction averaged over the same windows. Measured: at dt = 4e-6 within 3.2 % of |F| in the
    first windows (where a 26 N oscillation is still decaying) and 0.035 % at 8 ms; at dt = 1e-6
    within 0.26 %, and 2.0 % at 0.2 s and 1.0 % at 0.4 s, where the motion's phase error shows
    (at 4e-6 the phase error makes those late windows differ by 20-40 %: not asserted)."""
    FBm = mbd.joint("B").force
    for dt, windows, tol in ((4e-6, [(1e-3, 1.5e-3), (2e-3, 2.5e-3), (4e-3, 4.5e-3)], 0.04),
                             (4e-6, [(8e-3, 8.5e-3)], 0.002),
                             (1e-6, [(1e-3, 1.5e-3), (2e-3, 2.5e-3), (4e-3, 4.5e-3), (8e-3, 8.5e-3)], 0.004),
                             (1e-6, [(0.2, 0.2005), (0.4, 0.4005)], 0.03)):
        r = fe[dt]
        for a, b in windows:
            f = an.window_mean(r.t, r.joint("B").force, a, b)
            m = an.window_mean(mbd.t, FBm, a, b)
            assert np.linalg.norm(f - m) < tol * np.linalg.norm(m), (dt, a, f, m)


def test_b_reaction_oscillation_smaller_and_faster_at_smaller_dt(fe, mbd):
    """Paper, Fig. 7: smaller amplitude and higher frequency at dt = 1e-6 than at 4e-6. Amplitude:
    sqrt(2) x RMS of the deviation from the 0.5 ms moving average over 0.75-9.5 ms. Measured:
    (Fx, Fy) = (7.7, 14.9) N at 4e-6 and (2.0, 3.8) N at 1e-6 (the MBD reaction under the same
    measure, its own curvature: (0.04, 0.15) N); dominant frequency 5.4 kHz and 21.3 kHz (4x, as kp
    grows 16x: the penalty frequencies scale with 1/dt). Fig. 6: the amplitude falls with time."""
    amp = {dt: an.oscillation_amplitude(r.t, r.joint("B").force, WINDOW, *OSC) for dt, r in fe.items()}
    freq = {dt: an.dominant_frequency(r.t, r.joint("B").force[:, 1], WINDOW, *OSC) for dt, r in fe.items()}
    floor = an.oscillation_amplitude(mbd.t, mbd.joint("B").force, WINDOW, *OSC)
    assert np.all(floor < [0.1, 0.3])
    assert np.all(amp[4e-6] > [6.0, 12.0]) and np.all(amp[4e-6] < [9.5, 18.0])
    assert np.all(amp[1e-6] < amp[4e-6] / 3)
    assert 4.5e3 < freq[4e-6] < 6.5e3
    assert 3.5 < freq[1e-6] / freq[4e-6] < 4.5
    # the amplitude decays: early window against late window, and faster at the smaller dt
    for dt, r in fe.items():
        early = an.oscillation_amplitude(r.t, r.joint("B").force, WINDOW, 0.75e-3, 3e-3)
        late = an.oscillation_amplitude(r.t, r.joint("B").force, WINDOW, 6e-3, 9.5e-3)
        assert np.all(late < early / 5), (dt, early, late)
    late4 = an.oscillation_amplitude(fe[4e-6].t, fe[4e-6].joint("B").force, WINDOW, 6e-3, 9.5e-3)
    late1 = an.oscillation_amplitude(fe[1e-6].t, fe[1e-6].joint("B").force, WINDOW, 6e-3, 9.5e-3)
    assert np.all(late1 < late4 / 5)


# ----------------------------------------------------------------------------- smoothing
def _b_amplitude(res):
    return an.oscillation_amplitude(res.t, res.joint("B").force, WINDOW, *OSC)


def test_equilibrium_start_removes_the_oscillation(variants):
    """Penalty joints preloaded with the MBD reactions at t0: no oscillation beyond the measure's
    floor. Measured (Fx, Fy): 4e-6: (7.7, 14.9) N -> (0.037, 0.145) N, 100-200x; 1e-6: (2.0, 3.8)
    -> (0.037, 0.145), 26-54x (the MBD reaction itself gives (0.037, 0.145) under this measure)."""
    for dt in DTS:
        step, eq = _b_amplitude(variants[dt]["step"]), _b_amplitude(variants[dt]["equilibrium"])
        assert np.all(eq < step / 10), (dt, step, eq)
        assert np.all(eq < [0.05, 0.2])


def test_cosine_ramp_removes_the_oscillation(variants):
    """Drives and spring ramped over the paper's 0.5 ms with (1 - cos(pi t/T))/2. Measured: 52x
    (4e-6) and 36-55x (1e-6) smaller than the step-input run."""
    for dt in DTS:
        step, cos = _b_amplitude(variants[dt]["step"]), _b_amplitude(variants[dt]["cosine"])
        assert np.all(cos < step / 10), (dt, step, cos)


def test_linear_ramp_as_in_the_paper(variants):
    """The paper's linear ramp (Fig. 8): 19-21x smaller at dt = 1e-6, but only 8.4x at 4e-6. Why:
    a linear ramp of duration T leaves |sin(pi f T) / (pi f T)| of a step's oscillation in a mode of
    frequency f; the mode that dominates at B is at f = 5.4 kHz at dt = 4e-6, so pi f T = 8.5, near a
    maximum of that function (0.09: a factor 11 in a single undamped mode; 8.4 measured with the
    other modes and the floor); at 1e-6, f = 21 kHz and pi f T = 33.5. The cosine ramp of the same
    duration (above) does not depend on that luck."""
    r4 = _b_amplitude(variants[4e-6]["step"]) / _b_amplitude(variants[4e-6]["linear"])
    r1 = _b_amplitude(variants[1e-6]["step"]) / _b_amplitude(variants[1e-6]["linear"])
    assert np.all(r1 > 10), r1
    assert np.all((r4 > 7) & (r4 < 10)), r4
    f = an.dominant_frequency(variants[4e-6]["step"].t, variants[4e-6]["step"].joint("B").force[:, 1],
                              WINDOW, *OSC)
    x = np.pi * f * RAMP
    assert 0.5 < (1 / r4.min()) / abs(np.sin(x) / x) < 2.0


def test_cost_of_smoothing_in_motion(variants):
    """The ramps delay the motion by T/2 (both the linear and the cosine ramp reach the full load
    at T with their centre of load at T/2): K1 lags the MBD run by (T/2) omega_K1, 0.28 rad at
    0.03 s (oracle omega_K1(0.03) = 1140 rad/s), 70x (4e-6) and 1100x (1e-6) the step-input run's
    error; the equilibrium start costs nothing: measured 1.6e-3 (4e-6) and 1.1e-4 rad (1e-6), less
    than the step input's 4.1e-3 and 2.4e-4 rad."""
    ref = ao.solve([0.03])
    omega = ref.omega[-1, 0]
    lag = 0.5 * RAMP * omega
    for dt in DTS:
        v = variants[dt]
        err = {}
        for name, r in v.items():
            k = r.at(0.03)
            err[name] = abs(r.body("K1").angle[k] - ref.phi[-1, 0])
        for name in ("linear", "cosine"):
            assert abs(err[name] / lag - 1) < 0.05, (dt, name, err[name], lag)
        assert err["equilibrium"] < err["step"]
    assert err["step"] < 3e-4 and err["equilibrium"] < 1.5e-4          # dt = 1e-6, last in the loop


# ----------------------------------------------------------------------------- energy
def test_energy_after_drive_switch_off(fe):
    """After 0.1 s (no drive, no physical damper) the total energy K + V_spring + V_penalty stays
    within 1e-3 (dt = 4e-6; measured 5.4e-4) and 1e-5 (1e-6; measured 4.8e-6) of its value at 0.1 s.
    At 4e-6 it is mostly what the penalty dampers dissipate (2.6 mJ): total + dissipated stays within
    3e-5 (measured 1.9e-5; the rest is the scheme's energy error, see test_energy_balance_before...);
    at 1e-6 the dampers take 40 uJ and both stay within 1e-5 (measured 4.8e-6)."""
    for dt, tol, tol_bal in ((4e-6, 1e-3, 3e-5), (1e-6, 1e-5, 1e-5)):
        r = fe[dt]
        e = r.energy
        assert an.energy_drift(r.t, e.total, 0.1) < tol
        assert an.energy_drift(r.t, e.total + e.dissipated, 0.1) < tol_bal
        k = r.at(0.1)
        assert np.all(np.diff(e.work[k + 1:]) == 0.0)


def test_energy_balance_before_switch_off(fe):
    """total - work + dissipated is constant while the drive works (0 - 0.1 s): its spread is
    4.9e-6 (4e-6) and 2.8e-7 (1e-6) of the 3.28 J of drive work. Without penalty damping the error
    is the bounded oscillation of central differences (O(dt^2)); with it, it also drifts slowly at
    4e-6 (-32 uJ over 0.5 s): a penalty mode near the stability limit (omega dt ~ 1.6) has a discrete
    energy that differs from K + V_pen by O((omega dt)^2 / 4), so the damper work counted per step
    differs by that fraction from what K + V_pen loses."""
    for dt, tol in ((4e-6, 1e-5), (1e-6, 1e-6)):
        r = fe[dt]
        before = r.t <= 0.1
        k = r.at(0.1)
        w = r.energy.work[k]
        assert w == pytest.approx(3.28, rel=0.01)
        assert np.ptp(r.energy.balance[before]) < tol * w
        # the drive work is the torque times the crank's rotation (0.033 N m, reaction on ground)
        assert w == pytest.approx(0.033 * (r.body("K1").angle[k] - r.body("K1").angle[0]), rel=1e-6)


def test_penalty_diagnostics(fe):
    """Joint separation (the penalty deflection) and penalty energy are in the Result: at most
    6.0e-6 m and 4.5e-3 J at dt = 4e-6, 3.7e-7 m and 2.8e-4 J at 1e-6 (kp 16x larger)."""
    r4, r1 = fe[4e-6], fe[1e-6]
    assert r4.constraint_violation.max() < 7e-6 and r1.constraint_violation.max() < 5e-7
    assert r4.energy.penalty.max() < 5e-3 and r1.energy.penalty.max() < 3.5e-4
    # the reaction is the penalty force: lambda = kp e + damping, reported as -lambda (body1 on body2)
    jb = r4.joint("B")
    assert np.array_equal(jb.force, -jb.multipliers)
    kp = r4.stats["kp"]["B"]
    k = r4.at(0.25)
    assert np.linalg.norm(jb.force[k]) == pytest.approx(kp * jb.violation[k], rel=0.05)


def test_critical_step_along_the_motion(mbd):
    """The critical step is estimated at t0, but the effective masses of joints between two moving
    bodies depend on their relative angle. With the penalties of dt = 4e-6 (critical 4.444e-6 s at
    t0), evaluated at 100 states of the MBD motion (velocities' terms left out): it stays within
    4.35e-6 .. 4.45e-6 s (-2.1 % .. +0.1 %), well inside the default safety factor 0.9."""
    from twinbody.solvers import explicit, penalty

    S = explicit._Setup("squeezer", dt=4e-6, kp=None, damping_ratio=0.1, safety=0.9, smoothing=None,
                        equilibrium_start=False)
    p = S.plan
    idx = np.linspace(0, len(mbd.t) - 1, 100).astype(int)
    crit = np.array([penalty.critical_step(S.sys, 0.0, mbd.q[i], 0 * mbd.v[i], p.kp, p.cp, p.offset).dt
                     for i in idx])
    assert crit.min() > 0.97 * p.critical_dt and crit.max() < 1.01 * p.critical_dt
