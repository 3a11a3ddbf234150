"""The FE path on spatial scenes: bodies with a unit quaternion and the NO_SQUISH rotation update,
spatial penalty joints (point coincidence with eq. 6, a . d and a . u rows with their own kp),
joint actuators (spatial and planar), drive laws averaged over the kick at their jumps, and
penalties that soften with the effective masses.

References: the robot's minimal-coordinate oracle (tests/oracles/robot.py, scipy DOP853 at rtol
1e-12), the MBD path (which matches the oracle to 1e-6, test_spatial_mbd.py), analytic
invariants (free body: energy, world angular momentum), analytic motion under a jumping force,
the planar FE path (the spatial double pendulum's twin), finite differences of the stepper's own
forces, and the amplification matrix of the scheme. Measured numbers are stated where asserted.
"""
from __future__ import annotations

import numpy as np
import pytest

import twinbody as tb
from twinbody.model import quat_to_matrix
from twinbody.scenes.elements import JOINT_INFO
from twinbody.solvers import explicit, explicit_checks, penalty

from oracles import robot as robot_oracle
from test_spatial_mbd import _double_pendulum, _free_body, _joint_coordinates
from helpers import amplification_matrix, fe_allocations, flutter_radius, joint_fields

DT = 3.75e-5              # the paper's FE step for the robot
ROBOT_T = np.linspace(0.0, 2.0, 201)


@pytest.fixture(scope="module")
def robot_fe():
    return {dt: tb.simulate("robot", method="fe", dt=dt, output_times=ROBOT_T) for dt in (DT, DT / 2)}


# ----------------------------------------------------------------------------- robot: motion
def test_robot_joint_coordinates_against_the_oracle(robot_fe):
    """Z1, GA1, Y2, BE2, AL3 over the whole run against the oracle at the Result's times (the
    nearest step times, at most dt/2 from the requested ones). Measured (m, rad):
    dt = 3.75e-5: 1.74e-6, 2.2e-7, 1.08e-5, 2.2e-6, 5.2e-6 (the benchmark target: 1e-4 for Z1, GA1,
    Y2); dt = 1.875e-5: 4.3e-7, 5.4e-8, 2.7e-6, 5.4e-7, 1.3e-6: second order, 4.0x for 2x dt.
    The rates carry the penalty model's ringing: after the jumps at 1.5 s the whole robot rocks on
    the base joint's rotational penalty rows (the lowest penalty mode of the linearized model at
    1.5 s: 359 Hz, damping ratio 0.0074, its damping planned for body 1's own 10 kg m^2 but
    carrying the extended arm; the rates' error spectrum peaks at 360 Hz): Z1' 8.3e-4 m/s, AL3'
    1.6e-3 rad/s at 3.75e-5, half that at dt / 2 (the other rates: < 1e-4)."""
    err, rate = {}, {}
    for dt, r in robot_fe.items():
        ref = robot_oracle.solve(r.t)
        assert np.max(np.abs(r.t - ROBOT_T)) <= dt / 2 + 1e-12
        q, qd = _joint_coordinates(r)
        err[dt] = np.max(np.abs(q - ref.q), axis=0)
        rate[dt] = np.max(np.abs(qd - ref.qd), axis=0)
    assert np.all(err[DT] < [3e-6, 4e-7, 1.5e-5, 4e-6, 8e-6])
    assert np.all(err[DT / 2] < [8e-7, 1e-7, 4e-6, 1e-6, 2e-6])
    assert np.all((err[DT] / err[DT / 2] > 3.6) & (err[DT] / err[DT / 2] < 4.4))
    assert np.all(rate[DT] < [1.2e-3, 1e-5, 1.5e-4, 1e-5, 2.5e-3])
    assert np.all(rate[DT / 2] < [6e-4, 3e-5, 8e-5, 2e-6, 1.2e-3])


def test_robot_quaternions_stay_unit(robot_fe):
    r = robot_fe[DT]
    for b in ("body1", "body2", "body3"):
        np.testing.assert_allclose(np.linalg.norm(r.body(b).orientation, axis=1), 1.0, atol=1e-15)


def test_robot_penalties_follow_the_effective_masses(robot_fe):
    """The arm's transverse rows act at body 2's centre, at the lever arm Y2 from body 1's centre:
    its effective mass falls from 59 to 6 kg as the arm extends, and with the kp of t0 the
    critical step would fall from 4.2e-5 to 1.5e-5 s. Without following, the run at the paper's
    dt goes unstable at 0.56 s (measured 0.5609 s), the arm's deflection caught; with it (the
    default when kp comes from dt) the arm's kp ends at 0.110 x its start (6.05e9 of 5.49e10 N/m,
    = 5.86 kg / (0.9 x 59.1 kg)), the base's and the wrist's stay (their masses do not fall)."""
    r = robot_fe[DT]
    assert r.stats["follow_masses"] is True
    ratio = {j: r.stats["kp_end"][j] / r.stats["kp"][j] for j in ("base", "arm", "wrist")}
    assert ratio["arm"] == pytest.approx(0.110, abs=0.003)
    assert ratio["base"] == pytest.approx(1.0, rel=1e-12) and ratio["wrist"] == pytest.approx(1.0, rel=1e-12)
    with pytest.raises(tb.SolverError, match="joint 'arm'") as ei:
        tb.simulate("robot", method="fe", dt=DT, follow_masses=False, output_times=ROBOT_T)
    assert 0.5 < ei.value.time < 0.62


def test_robot_fast_joint_kernels_match_the_generic_rows():
    """The specialised spatial kernels (rows composed of point, a . d and a . u kinds) against
    every joint through the core's eval_joints() and its G blocks: the same run to rounding."""
    T = np.linspace(0, 0.6, 61)
    a = tb.simulate("robot", method="fe", dt=DT, output_times=T, t_end=0.6)
    b = tb.simulate("robot", method="fe", dt=DT, output_times=T, t_end=0.6, generic=True)
    assert np.max(np.abs(a.q - b.q)) < 1e-12
    assert np.max(np.abs(a.multipliers - b.multipliers)) < 1e-6 * np.max(np.abs(a.multipliers))
    assert np.max(np.abs(a.energy.balance - b.energy.balance)) < 1e-8


# ----------------------------------------------------------------------------- robot: loads, energy
def test_robot_base_reactions_oscillate_about_the_mbd_ones():
    """The paper's Fig. 19: the FE load on the base oscillates after the jumps at 0, 0.5 and
    1.5 s (penalty joints, step inputs) about the MBD one (rtol 1e-9, at the same times). Over
    the 50 ms after each jump (every 4th step recorded), measured at dt = 3.75e-5: the FE - MBD
    difference has a standard deviation of 51, 41, 18-21 N (x, y; the largest single excursion:
    850 N in the first steps) but a mean within 2.9 N (0.05 % of the 6348 N F1Z); in between,
    within 0.03 N (mean) and 1.6 N (max). The z load is F1Z exactly (the cylindrical base carries
    no z force). At dt / 2 the oscillation is smaller (std 36 N after t = 0)."""
    sd = {}
    for dt in (DT, DT / 2):
        T = np.arange(0.0, 2.0 + 1e-12, 4 * dt)
        f = tb.simulate("robot", method="fe", dt=dt, output_times=T)
        m = tb.simulate("robot", method="mbd", rtol=1e-9, output_times=f.t, t_end=f.t[-1])  # (up to 2 + dt/2)
        rows = np.searchsorted(m.t, f.t)  # the MBD grid also holds the breakpoints 0.5 and 1.5 s
        assert np.allclose(m.t[rows], f.t, rtol=0, atol=1e-12)
        Ff, Fm = f.joint("base").total_force, m.joint("base").total_force[rows]
        np.testing.assert_allclose(Ff[:, 2], f.joint("base").actuator_force[:, 2], rtol=0, atol=1e-9)
        np.testing.assert_allclose(Ff[:, 2], Fm[:, 2], rtol=0, atol=1e-9)
        for a, b in ((0.0, 0.05), (0.5, 0.55), (1.5, 1.55)):
            sel = (f.t >= a) & (f.t < b)
            d = Ff[sel, :2] - Fm[sel, :2]
            assert np.all(d.std(axis=0) > 10.0), (a, d.std(axis=0))     # it oscillates
            assert np.all(np.abs(d.mean(axis=0)) < 4.0), (a, d.mean(axis=0))  # about the MBD load
            if a == 0.0:
                sd[dt] = d.std(axis=0)
        for a, b in ((0.1, 0.5), (0.6, 1.5), (1.6, 2.0)):
            sel = (f.t >= a) & (f.t < b)
            d = Ff[sel, :2] - Fm[sel, :2]
            assert np.all(np.abs(d.mean(axis=0)) < 0.05) and np.abs(d).max() < 2.0, (a, d.mean(axis=0))
    assert np.all(sd[DT / 2] < 0.8 * sd[DT])


def test_robot_energy_balance(robot_fe):
    """K + V + V_pen - W + D constant, W the actuators' work (drive part of each kick, dt F . v_n),
    D the penalty dampers' dissipation plus the energy the stiffness updates take out. Measured
    spread: 6.5e-6 J at dt = 3.75e-5 and 1.5e-6 J at 1.875e-5 (O(dt^2)) of the 10617 J of
    actuator work; the work matches the oracle's to 4.4e-3 J (4e-7). The MBD path's balance:
    test_spatial_mbd.py (3.1e-4 J at rtol 1e-8)."""
    ref = robot_oracle.solve(ROBOT_T[-1:])
    for dt, tol in ((DT, 2e-5), (DT / 2, 5e-6)):
        e = robot_fe[dt].energy
        assert np.ptp(e.balance) < tol
        assert e.work[-1] == pytest.approx(ref.actuator_work[-1], abs=1e-2)
        assert 0 < e.dissipated[-1] < 1e-2 and e.penalty.max() < 1e-2


def test_robot_equilibrium_start_carries_the_mbd_reactions():
    """Penalty offsets -lambda0 / kp (per row, translational and rotational): at t0 the FE joint
    reactions and accelerations are the MBD path's consistent ones (measured within 1e-6 N,
    6e-8 m/s^2)."""
    f = tb.simulate("robot", method="fe", dt=DT, t_end=0.01, equilibrium_start=True, output_times=[0.0, 0.01])
    m = tb.simulate("robot", method="mbd", rtol=1e-9, output_times=[0.0, 0.01])
    for j in ("base", "arm", "wrist"):
        np.testing.assert_allclose(f.joint(j).force[0], m.joint(j).force[0], rtol=0, atol=1e-4)
        np.testing.assert_allclose(f.joint(j).torque[0], m.joint(j).torque[0], rtol=0, atol=1e-4)
    assert np.max(np.abs(f.a[0] - m.a[0])) < 1e-6


# ----------------------------------------------------------------------------- robot: critical step
def test_spatial_linearization_against_finite_differences():
    """K = -dF/d(dr, dtheta_B) of the C++ linearization (dual numbers over rotation-vector seeds)
    against central differences of the stepper's own forces (reset() then record(): F = M a), at a
    state with deflected joints and soft penalties so that the geometric terms (lambda ~ 100 N)
    and the actuators' direction terms are a visible part of K."""
    S = explicit._Setup("robot", dt=DT, kp=None, damping_ratio=0.1, safety=0.9, smoothing=None,
                        equilibrium_start=False)
    sys, cs = S.sys, S.cs
    groups = penalty.row_groups(sys)
    kp = np.concatenate([[1e4] * nt + [1e3] * nr for nt, nr in groups])
    rng = np.random.default_rng(3)
    q0 = S.q0.copy()
    for b in range(3):
        q0[7 * b:7 * b + 3] += 1e-2 * rng.normal(size=3)
        q0[7 * b + 3:7 * b + 7] = _rotate(q0[7 * b + 3:7 * b + 7], 1e-2 * rng.normal(size=3))
    sys.set_penalty(kp, 0 * kp, np.zeros(sys.nc), False)
    sys.set_follow(False, 0.9)
    M = penalty._dense_mass(sys)

    def force(q):
        sys.reset(0.0, q, np.zeros(sys.nv), DT)
        return M @ sys.record()["a"]

    h = 1e-7
    Kfd = np.zeros((sys.nv, sys.nv))
    for i in range(sys.nv):
        b, k = divmod(i, 6)
        F = []
        for sgn in (1, -1):
            q = q0.copy()
            if k < 3:
                q[7 * b + k] += sgn * h
            else:
                dth = np.zeros(3)
                dth[k - 3] = sgn * h
                q[7 * b + 3:7 * b + 7] = _rotate(q0[7 * b + 3:7 * b + 7], dth)
            F.append(force(q))
        Kfd[:, i] = -(F[0] - F[1]) / (2 * h)
    K, _ = penalty._matrices(sys, 0.0, q0, np.zeros(sys.nv), kp, 0 * kp, np.zeros(sys.nc), dense=True)
    G = K - penalty._matrices(sys, 0.0, S.q0, np.zeros(sys.nv), kp, 0 * kp, np.zeros(sys.nc), dense=True)[0]
    assert np.max(np.abs(G)) > 1e-3 * np.max(np.abs(K))  # the state-dependent part is tested too
    assert np.max(np.abs(0.5 * (Kfd + Kfd.T) - K)) < 1e-6 * np.max(np.abs(K))


def _rotate(e, dth):
    """e * exp(dth / 2): a body-frame rotation vector applied to a quaternion [e0, e1, e2, e3]."""
    a = np.linalg.norm(dth)
    dq = np.r_[np.cos(a / 2), np.sin(a / 2) * dth / a] if a > 0 else np.array([1.0, 0, 0, 0])
    e0, ev, d0, dv = e[0], np.asarray(e[1:]), dq[0], dq[1:]
    return np.r_[e0 * d0 - ev @ dv, e0 * dv + d0 * ev + np.cross(ev, dv)]


def test_robot_critical_step_is_where_the_scheme_goes_unstable():
    """The robot's penalties for dt = 3.75e-5 given as kp (pairs per joint: N/m, N m/rad), so that
    dt follows: the critical step 4.167e-5 s (the arm limits it). The amplification matrix of the
    scheme (helpers.amplification_matrix, M with the inertia blocks) has spectral radius < 1 at 0.99 x and > 1 at
    1.01 x; the stepper runs 50 ms at 0.9 x without trouble and blows up at 1.5 x, caught within
    a few steps (measured: step 10)."""
    p = explicit.plan("robot", dt=DT)
    kp = {n: (p.kp[j], p.kp_rot[j]) for j, n in enumerate(p.joint_names)}
    S = explicit._Setup("robot", dt=None, kp=kp, damping_ratio=0.1, safety=0.9, smoothing=None,
                        equilibrium_start=False)
    pk = S.plan
    assert pk.critical_dt == pytest.approx(DT / 0.9, rel=1e-6) and pk.limiting == "joint 'arm'"
    def rho(dt):
        return flutter_radius(amplification_matrix(S.sys, S.q0, S.v0, pk.kp_rows, pk.cp_rows, pk.offset, dt))

    assert rho(0.99 * pk.critical_dt) < 1.0 < rho(1.01 * pk.critical_dt) - 1e-3
    r = tb.simulate("robot", method="fe", kp=kp, dt=0.9 * pk.critical_dt, t_end=0.05)
    assert r.constraint_violation.max() < 1e-6            # measured 6.7e-8 m
    with pytest.raises(tb.SolverError, match="went unstable") as ei:
        tb.simulate("robot", method="fe", kp=kp, dt=1.5 * pk.critical_dt, t_end=0.05, allow_unstable=True)
    assert ei.value.time < 2e-3


def test_robot_describe_has_both_row_groups():
    text = explicit.describe("robot", dt=DT)
    assert "rotational rows" in text and "I_eff [kg m^2]" in text and "limited by joint 'arm'" in text
    assert "critical time step of the model at t0: 4.1667e-05 s" in text


def test_inner_loop_does_not_allocate_on_spatial_scenes():
    rc, out = fe_allocations(["robot", "--dt", str(DT)])
    assert rc == 0 and "advance(100000): 0" in out, out


# ----------------------------------------------------------------------------- analytic answers
def test_free_body_spinning_about_the_intermediate_axis():
    """Dzhanibekov body (I = 1, 2, 3, w0 = (1e-3, 2, 1e-3) rad/s, 20 s) on the FE path. NO_SQUISH
    keeps the world angular momentum to rounding (measured 5e-13 of |H| = 4 at dt = 1e-3) and the
    energy to a bounded O(dt^2) (2.8e-8 relative at 1e-3, 2.8e-10 at 1e-4); |e| = 1 to 2e-16; the
    spin about the intermediate axis flips. (The plain explicit update, w += dt I^-1 (T - w x Iw)
    with the lagged w and e <- e exp(dt w / 2), drifts 2.3e-3 in energy and 1.3e-3 in H here.)"""
    dE = {}
    for dt in (1e-3, 1e-4):
        r = tb.simulate(_free_body([1e-3, 2.0, 1e-3]), method="fe", dt=dt, output_times=np.linspace(0, 20, 401))
        b = r.body("T")
        R = np.array([quat_to_matrix(e) for e in b.orientation])
        H = np.einsum("nij,jk,nk->ni", R, np.diag([1.0, 2.0, 3.0]), b.angular_velocity)
        assert np.max(np.linalg.norm(H - H[0], axis=1)) < 1e-11 * np.linalg.norm(H[0])
        E = r.energy.kinetic
        dE[dt] = np.ptp(E) / E[0]
        assert b.angular_velocity[:, 1].min() < -1.9
        np.testing.assert_allclose(np.linalg.norm(b.orientation, axis=1), 1.0, atol=1e-15)
    assert dE[1e-3] < 5e-8 and dE[1e-4] < 5e-10
    assert 80 < dE[1e-3] / dE[1e-4] < 120                 # second order


def test_free_body_in_a_non_principal_frame():
    """The same body with its frame rotated by Q (inertia Q diag(1, 2, 3) Q^T, orientation R Q^T,
    w = Q w0): the stepper works in principal axes internally and reports the scene's frame; the
    motion is the same rotation to 8e-10 (measured) over the 20 s flip."""
    from scipy.spatial.transform import Rotation

    Q = Rotation.from_rotvec([0.3, -0.7, 0.5]).as_matrix()
    s = tb.Scene("dzhanibekov-rotated", dimension=3, t_end=20.0)
    x, y, z, w = Rotation.from_matrix(Q.T).as_quat()
    s.add_body("T", mass=1.0, inertia=(Q @ np.diag([1.0, 2.0, 3.0]) @ Q.T).tolist(), position=[0.0, 0.0, 0.0],
               angular_velocity=list(Q @ np.array([1e-3, 2.0, 1e-3])), orientation=[w, x, y, z])
    T = np.linspace(0, 20, 201)
    r1 = tb.simulate(_free_body([1e-3, 2.0, 1e-3]), method="fe", dt=1e-3, output_times=T)
    r2 = tb.simulate(s, method="fe", dt=1e-3, output_times=T)
    R1 = np.array([quat_to_matrix(e) for e in r1.body("T").orientation])
    R2 = np.array([quat_to_matrix(e) for e in r2.body("T").orientation])
    assert np.max(np.abs(R2 @ Q - R1)) < 1e-8
    w2 = np.einsum("ij,nj->ni", Q.T, r2.body("T").angular_velocity)
    assert np.max(np.abs(w2 - r1.body("T").angular_velocity)) < 1e-8


def test_spatial_double_pendulum_equals_its_planar_twin():
    """The double pendulum as a planar scene and as a spatial one with z-axis revolutes, both on
    the FE path at dt = 1e-5 with the same kp for the point rows (the planar plan's): the in-plane
    penalty dynamics are the same equations, the rotational rows stay unloaded by symmetry and
    the rotation about z is exact in both, so the runs agree to rounding (seen 8e-13 m over
    3 s of a chaotic motion; the penalty forces to 1.7e-5 N of up to 51 N: kp = 2.4e9 N/m times
    differences of rounding size in the joints' 1e-8 m deflections). Both converge to the MBD
    path's motion at the scheme's order: against MBD at rtol 1e-11 (itself within 2e-8 m of a
    1e-12 run) the error at dt = 1e-5 (seen 2.3e-6 m) drops by the factor 4 of a second-order
    scheme when dt halves (kp planned from dt, so the penalty compliance shrinks as dt^2 too),
    asserted within [3, 5.3] (order 2 +- 0.4), and equals the Richardson estimate 4/3 |p(dt) -
    p(dt/2)| within 30 %."""
    times = np.linspace(0, 3, 31)
    p2 = tb.simulate(_double_pendulum(2), method="fe", dt=1e-5, output_times=times)
    kp = {j: (p2.stats["kp"][j], 1e6) for j in ("pivot", "knee")}
    p3 = tb.simulate(_double_pendulum(3), method="fe", dt=1e-5, output_times=times, kp=kp)
    half = tb.simulate(_double_pendulum(2), method="fe", dt=5e-6, output_times=times)
    m2 = tb.simulate(_double_pendulum(2), rtol=1e-11, output_times=times)
    for b in ("L1", "L2"):
        np.testing.assert_allclose(p3.body(b).position[:, :2], p2.body(b).position, rtol=0, atol=1e-10)
        np.testing.assert_allclose(p3.body(b).position[:, 2], 0.0, atol=1e-14)
        np.testing.assert_allclose(p3.body(b).angular_velocity[:, 2], p2.body(b).angular_velocity, rtol=0, atol=1e-8)
    np.testing.assert_allclose(p3.joint("knee").force[:, :2], p2.joint("knee").force, rtol=0, atol=1e-4)
    err = np.max(np.abs(p2.body("L2").position - m2.body("L2").position))
    err_half = np.max(np.abs(half.body("L2").position - m2.body("L2").position))
    richardson = 4 / 3 * np.max(np.abs(p2.body("L2").position - half.body("L2").position))
    assert 3.0 < err / err_half < 5.3, (err, err_half)
    assert abs(err - richardson) < 0.3 * err, (err, richardson)


def test_drive_jump_between_steps_is_applied_as_its_impulse():
    """A free body (1 kg) pushed by a point force of 2 N that jumps to -1 N at t_b = 0.10031 s, a
    time on no step grid: the analytic position at 0.2 s against the FE path. The kick whose
    interval holds t_b applies the law's mean over it, the exact impulse: every half-step velocity
    is exact and the only error is the drift's midpoint rule over the step holding the kink of
    v(t), Delta_a (dt/2 - |s|)^2 / 2 with s the kink's offset from that step's midpoint (1.44e-7 m
    at dt = 1e-3, 5.4e-8 at 5e-4: asserted to rounding). Evaluating the law at t_n instead would
    give an impulse error of 3 N x 1.9e-4 s here, 5.7e-5 m at 0.2 s."""
    tb_, a0, a1 = 0.10031, 2.0, -1.0
    s = tb.Scene("pushed", dimension=3, t_end=0.2)
    s.add_body("B", mass=1.0, inertia=[1.0, 1.0, 1.0], position=[0.0, 0.0, 0.0])
    s.add_force("F", "B", [0.0, 0.0, 0.0], [{"piecewise": [[0.0, a0], [tb_, a1]]}, 0.0, 0.0])
    xb, vb = 0.5 * a0 * tb_ ** 2, a0 * tb_
    x_exact = xb + vb * (0.2 - tb_) + 0.5 * a1 * (0.2 - tb_) ** 2
    for dt in (1e-3, 5e-4):
        r = tb.simulate(s, method="fe", dt=dt, output_times=[0.0, 0.2])
        n = int(tb_ // dt)                      # the drift from t_n to t_n+1 holds t_b
        offset = tb_ - (n + 0.5) * dt
        predicted = (a0 - a1) * (dt / 2 - abs(offset)) ** 2 / 2
        assert r.body("B").position[-1, 0] - x_exact == pytest.approx(predicted, rel=1e-6, abs=1e-15)
        assert predicted <= (a0 - a1) * dt ** 2 / 8
        np.testing.assert_allclose(r.energy.balance, r.energy.balance[0], rtol=0, atol=1e-12)


# ----------------------------------------------------------------------------- joint types, actuators
def _chain(jtype: str) -> tb.Scene:
    """ground -(revolute about z at O)- A -(jtype at P)- B, gravity along -y, A spinning; the
    second joint's axis is tilted in A's frame so that every row is loaded in 3-D."""
    s = tb.Scene(f"chain-{jtype}", dimension=3, gravity=[0.0, -9.81, 0.0], t_end=0.3)
    s.add_ground_point("O", [0.0, 0.0, 0.0])
    s.add_body("A", mass=2.0, inertia=[0.05, 0.2, 0.22], position=[0.5, 0.0, 0.0], angular_velocity=[0.0, 0.0, 3.0],
               velocity=[0.0, 1.5, 0.0], points={"o": [-0.5, 0.0, 0.0], "p": [0.5, 0.0, 0.0]})
    axis = list(np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8]))
    sb = [0.0, -0.4, 0.0] if JOINT_INFO[3][jtype]["point_rows"] else [0.0, 0.0, 0.0]
    s.add_body("B", mass=1.0, inertia=[0.03, 0.01, 0.035], position=[1.0 - sb[0], -sb[1], -sb[2]],
               velocity=[0.0, 3.0, 0.0], angular_velocity=[0.0, 0.0, 3.0], points={"p": sb})
    s.add_joint("pivot", "revolute", "ground", "A", point1="O", point2="o", axis=[0.0, 0.0, 1.0])
    s.add_joint("j", jtype, "A", "B", point1="p", point2="p", **joint_fields(3, jtype, axis, key="axis1"))
    return s


# every spatial joint type of the joint list whose points coincide (a distance joint holds them apart)
@pytest.mark.parametrize("jtype", sorted(kw for kw, i in JOINT_INFO[3].items() if "length" not in i["optional"]))
def test_every_spatial_joint_type_against_the_mbd_path(jtype):
    """Each spatial joint type on the FE path (its fast kernel) against the MBD path (rtol 1e-9)
    and against the generic rows (eval_joints and G), 0.3 s at dt = 2e-5: B's position within
    the penalty compliance of the MBD one (measured < 3e-6 m), the fast kernel equal to the
    generic rows to rounding."""
    s = _chain(jtype)
    T = np.linspace(0, 0.3, 31)
    f = tb.simulate(s, method="fe", dt=2e-5, output_times=T)
    g = tb.simulate(s, method="fe", dt=2e-5, output_times=T, generic=True)
    m = tb.simulate(s, method="mbd", rtol=1e-9, output_times=T)
    assert np.max(np.abs(f.q - g.q)) < 1e-11
    for b in ("A", "B"):
        assert np.max(np.abs(f.body(b).position - m.body(b).position)) < 1e-5, b
    assert np.ptp(f.energy.balance) < 1e-6 * np.abs(f.energy.kinetic).max()
    assert f.joint("j").violation.max() < 1e-5


def _actuated_pendulum(dim: int) -> tb.Scene:
    """One 1 m rod on a revolute joint, gravity along -y, driven by a torque actuator about the
    joint axis with a jump at 0.2503 s (no step grid holds it)."""
    s = tb.Scene(f"actuated-{dim}d", dimension=dim, gravity=[0.0, -9.81] + [0.0] * (dim - 2), t_end=0.6)
    z = [0.0] * (dim - 2)
    s.add_ground_point("O", [0.0, 0.0] + z)
    kw = dict(mass=1.0, position=[0.5, 0.0] + z, points={"a": [-0.5, 0.0] + z})
    if dim == 3:
        s.add_body("rod", inertia=[1e-3, 1.0 / 12, 1.0 / 12], **kw)
    else:
        s.add_body("rod", inertia=1.0 / 12, **kw)
    s.add_joint("pivot", "revolute", "ground", "rod", point1="O", point2="a",
                **({"axis": [0.0, 0.0, 1.0]} if dim == 3 else {}))
    s.add_actuator("motor", "pivot", "torque", {"piecewise": [[0.0, "8*t + 2"], [0.2503, -1.5]]})
    return s


@pytest.mark.parametrize("dim", [2, 3])
def test_revolute_torque_actuator_on_the_fe_path(dim):
    """A torque actuator about a revolute joint (planar and spatial) on the FE path against the
    MBD path (rtol 1e-9): the rod's angle within 2e-6 rad (measured < 6e-7 at dt = 2e-5), the
    actuator torque in the joint's outputs, and the energy balance with the actuator's work
    (measured spread < 1e-9 J of 2.6 J of work)."""
    s = _actuated_pendulum(dim)
    T = np.linspace(0, 0.6, 61)
    f = tb.simulate(s, method="fe", dt=2e-5, output_times=T)
    m = tb.simulate(s, method="mbd", rtol=1e-9, output_times=T)
    cf, cm = f.joint("pivot").coordinates[:, 0], m.joint("pivot").coordinates[:, 0]
    assert np.max(np.abs(cf - cm)) < 2e-6
    at = f.joint("pivot").actuator_torque
    at = at if dim == 2 else at[:, 2]
    np.testing.assert_allclose(at, f.drive("motor"), rtol=0, atol=1e-12)
    assert np.abs(f.energy.work).max() > 1.0
    assert np.ptp(f.energy.balance) < 1e-8 * np.abs(f.energy.work).max() + 1e-9
    assert f.energy.work[-1] == pytest.approx(m.energy.work[-1], rel=1e-5)


def test_spatial_spring_sets_the_critical_step():
    """No joints, one spatial spring: its linearization (dual numbers) gives the critical step of
    an undamped oscillator, 2 sqrt(m / k) (2 kg, 800 N/m: 0.1 s), and the run at 1e-3 is leapfrog:
    energy to (omega dt)^2."""
    s = tb.Scene("oscillator-3d", dimension=3, t_end=1.0)
    s.add_ground_point("O", [0.0, 0.0, 0.0])
    s.add_body("m", mass=2.0, inertia=[0.1, 0.1, 0.1], position=[0.3, 0.0, 0.0])
    s.add_spring("k", "ground", "O", "m", [0.0, 0.0, 0.0], stiffness=800.0, free_length=0.2)
    p = explicit.plan(s, dt=1e-3)
    assert p.critical_dt == pytest.approx(0.1, rel=1e-9) and p.limiting == "spring 'k'"
    r = tb.simulate(s, method="fe", dt=1e-3)
    E = r.energy.total
    assert np.ptp(E) < 2e-4 * E[0]


def test_redundant_loop_on_the_fe_path():
    """Bricard's loop (Grubler 0, mobility 1; the MBD path has to drop a redundant row): on the FE
    path every row is a penalty spring and the redundancy costs nothing. P3 (rod2's far end) at
    10 s against the MBD path at rtol 1e-10: measured 1.1e-4 m at dt = 1e-4, 2.8e-5 at 5e-5
    (second order); energy balance spread 1.1e-6 J."""
    from twinbody.model import quat_to_matrix as q2m

    def p3(r):
        b = r.body("rod2")
        return b.position[-1] + q2m(b.orientation[-1]) @ np.array([0.0, -0.5, 0.0])

    ref = p3(tb.simulate("bricard", rtol=1e-10, output_times=[0.0, 10.0]))
    err = {}
    for dt in (1e-4, 5e-5):
        r = tb.simulate("bricard", method="fe", dt=dt, output_times=[0.0, 5.0, 10.0])
        err[dt] = np.max(np.abs(p3(r) - ref))
        assert np.ptp(r.energy.balance) < 3e-6
    assert err[1e-4] < 2e-4 and err[5e-5] < 5e-5
    assert 3.0 < err[1e-4] / err[5e-5] < 5.0


def test_critical_step_of_a_spatial_chain_dense_and_modal():
    """A chain of 24 spatial bodies on spherical joints at random orientations, every other one
    with a non-principal inertia (full 3x3 blocks in M): the modal (Lanczos, for big models)
    estimate of the critical step equals the dense quadratic eigenproblem's (measured to 1e-14;
    70 bodies, 420 dofs, the same), and a run at the planned step is stable."""
    from twinbody.model import quat_to_matrix as q2m

    rng = np.random.default_rng(1)
    s = tb.Scene("chain3", dimension=3, gravity=[0.0, -9.81, 0.0], t_end=0.01)
    s.add_ground_point("O", [0.0, 0.0, 0.0])
    Q = q2m([0.9, 0.1, 0.3, 0.2])
    for i in range(24):
        e = rng.normal(size=4)
        R = q2m(e / np.linalg.norm(e))
        J = np.diag([0.01, 0.08, 0.085]) if i % 2 else Q @ np.diag([0.01, 0.08, 0.085]) @ Q.T
        s.add_body(f"B{i}", mass=1.0, inertia=J.tolist(), position=[i + 0.5, 0.0, 0.0],
                   orientation=list(e / np.linalg.norm(e)),
                   points={"a": list(R.T @ [-0.5, 0.0, 0.0]), "b": list(R.T @ [0.5, 0.0, 0.0])})
        s.add_joint(f"j{i}", "spherical", "ground" if i == 0 else f"B{i - 1}", f"B{i}",
                    point1="O" if i == 0 else "b", point2="a")
    S = explicit._Setup(s, dt=1e-5, kp=None, damping_ratio=0.1, safety=0.9, smoothing=None, equilibrium_start=False)
    p = S.plan
    assert p.critical_dt == pytest.approx(1e-5 / 0.9, rel=1e-9)
    modal = penalty.critical_step(S.sys, 0.0, S.q0, S.v0, p.kp_rows, p.cp_rows, p.offset, method="lanczos")
    assert modal.dt == pytest.approx(p.critical_dt, rel=1e-8)
    r = tb.simulate(s, method="fe", dt=1e-5)
    assert r.constraint_violation.max() < 1e-6 and np.ptp(r.energy.balance) < 1e-8


@pytest.mark.parametrize("name", ["bricard", "robot"])
@pytest.mark.parametrize("uneven", [False, True])
def test_deflection_maxima_are_the_joint_norms(name, uneven):
    """The run's deflection maxima (explicit_checks.Deflections: one C++ pass, _core.deflection_maxima) against
    np.linalg.norm of each joint's rotational rows and the translational ratio, joint by joint:
    bit for bit (the same squares summed in the same order), over two blocks of rows of random
    deflections spanning 12 decades; ``uneven``: every other joint with one rotational row fewer
    (joints with 1, 2 and 3 such rows side by side)."""
    S = explicit._Setup(name, dt=None, kp=1e6, damping_ratio=0.1, safety=0.9, smoothing=None,
                        equilibrium_start=False)
    cs, groups = S.cs, penalty.row_groups(S.sys)
    if uneven:
        groups = [(nt + 1, nr - 1) if j % 2 and nr else (nt, nr) for j, (nt, nr) in enumerate(groups)]
    L, nj = 0.7, len(cs.joint_names)
    d = explicit_checks.Deflections(cs, groups, L)
    rng = np.random.default_rng(11)
    blocks = [(rng.random((n, nj)) * 10.0 ** rng.integers(-6, 0, (n, nj)),
               rng.standard_normal((n, S.sys.nc)) * 10.0 ** rng.integers(-6, 6, (n, S.sys.nc))) for n in (37, 50)]
    for sep, e in blocks:
        d.update(sep, e)
    sep, e = (np.concatenate(x) for x in zip(*blocks))
    ratio, angles = sep / L, np.zeros(nj)
    for j in range(nj):
        (r0, n), (nt, nr) = cs.joint_rows[j], groups[j]
        if nr:
            ang = np.linalg.norm(e[:, r0 + nt:r0 + n], axis=1)
            angles[j] = ang.max()
            ratio[:, j] = np.maximum(ratio[:, j], ang)
    assert d.rot and (not uneven or len({groups[j][1] for j in d.rot}) > 1)
    assert np.array_equal(d.angles, angles)
    i = int(np.argmax(ratio))
    assert (d.d_max, d.row, d.joint) == (ratio.flat[i], i // nj, i % nj)
