"""Checks of the independent spatial-robot oracle (tests/oracles/robot.py) against the benchmark
data (/work/shared/benchmarks/spatial-robot.md), hand computations, and itself.

The kinematic and Lagrangian checks below use their own pose function (`_pose`, straight from
the benchmark's formulae for r_i and R_i) and complex-step velocities, not the oracle's
Jacobians. No twinbody import: the oracle must stay independent of the package it is used to
test.
"""
import numpy as np
import pytest

from oracles import robot as ro

T_OUT = [k / 100 for k in range(201)]             # 0, 0.01, ..., 2 (exact decimals)
HS = 1e-30                                        # complex step


@pytest.fixture(scope="module")
def sol():
    return ro.solve(T_OUT)


def _at(s, t):
    return int(np.flatnonzero(s.t == t)[0])


# ----------------------------------------------------------------------------- independent model
def _rot(axis, a):
    c, s = np.cos(a), np.sin(a)
    one, zero = np.ones_like(c), np.zeros_like(c)
    if axis == "x":
        rows = [[one, zero, zero], [zero, c, -s], [zero, s, c]]
    elif axis == "y":
        rows = [[c, zero, s], [zero, one, zero], [-s, zero, c]]
    else:
        rows = [[c, -s, zero], [s, c, zero], [zero, zero, one]]
    return np.array(rows, dtype=complex)


def _pose(q):
    """(r (3,3), R (3,3,3), P (3,)) from the benchmark's formulae; complex-capable."""
    Z1, GA1, Y2, BE2, AL3 = q
    R1 = _rot("z", GA1)
    R2 = R1 @ _rot("y", BE2)
    R3 = R2 @ _rot("x", AL3)
    r1 = np.array([0, 0, Z1], dtype=complex)
    r2 = r1 + R1 @ np.array([0, Y2, 0], dtype=complex)
    P = r1 + R1 @ np.array([0, Y2 + ro.L, 0], dtype=complex)
    r3 = P + R3 @ np.array([0, ro.C, 0], dtype=complex)
    return np.array([r1, r2, r3]), np.array([R1, R2, R3]), P


def _vee(W):
    return np.array([W[2, 1], W[0, 2], W[1, 0]])


def _state(q, qd):
    """Positions, rotations, CoM velocities, angular velocities (vee(R' R^T)), P, P' by complex
    step (exact to rounding)."""
    q = np.asarray(q, float)
    qd = np.asarray(qd, float)
    r, R, P = _pose(q + 1j * HS * qd)
    Rr = R.real
    w = []
    for i in range(3):
        W = (R[i].imag / HS) @ Rr[i].T
        assert np.max(np.abs(W + W.T)) < 1e-12 * (1 + np.max(np.abs(W)))
        w.append(_vee(W))
    return r.real, Rr, r.imag / HS, np.array(w), P.real, P.imag / HS


def _energy(q, qd):
    r, R, v, w, _, _ = _state(q, qd)
    T = 0.0
    for i in range(3):
        Iw = R[i] @ np.diag(ro.INERTIAS[i]) @ R[i].T
        T += 0.5 * ro.MASSES[i] * v[i] @ v[i] + 0.5 * w[i] @ Iw @ w[i]
    V = ro.G * float(ro.MASSES @ r[:, 2])
    return T, V


def _random_state(rng):
    q = np.array([rng.uniform(0, 5), rng.uniform(-np.pi, np.pi), rng.uniform(-1, 4),
                  rng.uniform(-np.pi, np.pi), rng.uniform(-np.pi, np.pi)])
    return q, rng.uniform(-3, 3, 5), rng.uniform(-10, 10, 5)


def _along(q, qd, qdd, s):
    return q + s * qd + 0.5 * s * s * qdd, qd + s * qdd


# ----------------------------------------------------------------------------- t = 0
def test_initial_geometry():
    q0, qd0 = ro.initial_state()
    assert list(q0) == [2.25, -0.5236, 0.75, 0.0, 0.0] and not qd0.any()
    k = ro.kinematics(q0, qd0)
    assert k["P"] == pytest.approx([0.625, 1.0825, 2.25], abs=5e-5)   # benchmark, printed digits
    r, R, _, _, P, _ = _state(q0, qd0)
    assert np.max(np.abs(k["r"] - r)) < 1e-15 and np.max(np.abs(k["R"] - R)) < 1e-15
    assert np.max(np.abs(k["P"] - P)) < 1e-15
    s0 = ro.solve([0.0])
    assert np.array_equal(s0.P[0], k["P"]) and np.array_equal(s0.q[0], q0)


def test_initial_mass_matrix_and_accelerations_by_hand():
    """At q0 (BE2 = AL3 = 0) all body frames are R1-aligned and the hand's CoM is on the arm axis
    at distance Y2 + L + C: M is diagonal except M[Z1, AL3] = m3 C."""
    Y2, m1, m2, m3 = 0.75, 250.0, 150.0, 100.0
    Mh = np.diag([500.0,
                  90 + 13 + 4.3 + m2 * Y2**2 + m3 * (Y2 + 0.5 + 0.05) ** 2,    # 360.675
                  m2 + m3, 0.75 + 1.0, 4.0 + m3 * 0.05**2])
    Mh[0, 4] = Mh[4, 0] = m3 * 0.05
    assert Mh[1, 1] == pytest.approx(360.675, abs=1e-12)
    M = ro.mass_matrix(ro.Q0)
    assert np.max(np.abs(M - Mh)) < 1e-12
    # M q'' = Q_act + Q_g at rest: [500 5; 5 4.25] (Z1'', AL3'') = (6348 - 4905, 63.5 - 49.05)
    qdd = ro.solve([0.0]).qdd[0]
    ref = [(1443 * 4.25 - 5 * 14.45) / 2100, -508 / 360.675, 986 / 250, 0.0,
           (500 * 14.45 - 5 * 1443) / 2100]
    assert np.max(np.abs(qdd - ref)) < 1e-12
    assert qdd[0] == pytest.approx(2.885952, abs=1e-6)       # x 0.5 s ~ 1.443 m/s
    assert qdd[4] == pytest.approx(1 / 210, rel=1e-12)       # L3X(0) nearly balances the hand


def test_initial_ground_load_by_hand():
    """At rest, sum m_i (a_i + g e_z) with the hand accelerations above:
    z: 500 Z1'' + m3 C AL3'' + 500 g = (F1Z - 500 g) + 500 g = F1Z(0) = 6348 N (the cylindrical
    base joint carries no force along z); along the arm axis u = R1 e_y: (m2 + m3) Y2'' = F2Y(0)
    = 986 N; along n = R1 e_x: -(m2 Y2 + m3 (Y2 + L + C)) GA1'' = 242.5 x 508 / 360.675 N.
    The moment about the z axis is L1Z(0) = -508 N m."""
    s = ro.solve([0.0])
    g = ro.Q0[1]
    n = np.array([np.cos(g), np.sin(g), 0.0])
    u = np.array([-np.sin(g), np.cos(g), 0.0])
    F = 986.0 * u + 242.5 * 508 / 360.675 * n + np.array([0, 0, 6348.0])
    assert np.max(np.abs(s.ground_force[0] - F)) < 1e-9
    assert s.ground_force[0] == pytest.approx([788.795, 683.123, 6348.0], abs=5e-4)
    assert s.ground_moment[0, 2] == pytest.approx(-508.0, abs=1e-10)
    assert s.base_reaction_force[0] == pytest.approx([F[0], F[1], 0.0], abs=1e-9)


# ----------------------------------------------------------------------------- the motion
def test_trapezoid_and_end_position(sol):
    """Benchmark sanity checks. Measured: Z1'(0.5) = 1.442971 m/s, Z1' on [0.5, 1.5] varies by
    2.4e-7 m/s, Z1'(2) = 7.4e-5 m/s, Z1(2) = 4.414478 m (trapezoid by hand, hand inertia
    neglected: Z1'' = +-1443/500 m/s^2 -> 1.443 m/s, 2.25 + 1.5 x 1.443 = 4.4145 m)."""
    z, zd = sol.q[:, 0], sol.qd[:, 0]
    assert zd[_at(sol, 0.5)] == pytest.approx(1.44, abs=0.01)
    assert zd[_at(sol, 0.5)] == pytest.approx(1.443, abs=2e-4)
    plateau = (sol.t >= 0.5) & (sol.t <= 1.5)
    assert plateau.sum() == 101
    assert np.ptp(zd[plateau]) < 1e-6
    ramp = sol.t <= 0.5
    assert np.all(np.diff(zd[ramp]) > 0)
    assert abs(zd[-1]) < 1e-3
    assert z[-1] == pytest.approx(4.41, abs=0.01)
    assert z[-1] == pytest.approx(2.25 + 1.5 * 1443 / 500 * 0.5, abs=1e-3)
    # every joint is nearly at rest at 2 s; the hand stays nearly level (|BE2|, |AL3| < 4 mrad)
    assert np.max(np.abs(sol.qd[-1])) < 1e-2
    assert np.max(np.abs(sol.q[:, 3:])) < 4e-3


def test_straight_line(sol):
    """P moves along a nearly straight line: measured largest distance from the chord
    P(0)-P(2) is 0.0288 m (at t = 0.65 s) for a chord of 3.769 m, i.e. 0.76 %."""
    P0, P2 = sol.P[0], sol.P[-1]
    chord = P2 - P0
    Lc = np.linalg.norm(chord)
    dev = np.linalg.norm(np.cross(sol.P - P0, chord / Lc), axis=1)
    assert Lc == pytest.approx(3.7692, abs=1e-4)
    assert dev.max() < 0.01 * Lc
    assert dev.max() == pytest.approx(0.0288, abs=5e-4)
    # monotone progress along the chord (no reversal)
    prog = (sol.P - P0) @ chord / Lc
    assert np.all(np.diff(prog) > 0)


def test_energy_balance(sol):
    """KE + PE - actuator work = PE(0): measured ptp 2.5e-11 J on PE ~ 1.1e4 J (2e-15 rel.)."""
    eb = sol.energy_balance
    scale = np.max(np.abs(sol.potential_energy))
    assert np.ptp(eb) <= 1e-9 * scale
    assert eb[0] == sol.potential_energy[0]
    assert sol.kinetic_energy[0] == 0.0 and sol.actuator_work[0] == 0.0
    assert np.max(sol.kinetic_energy) > 1000.0       # the balance is not trivially satisfied


def test_convergence(sol):
    """rtol 1e-10 vs 1e-12: measured 2e-13 in q, 3e-13 in q', 2e-10 N in the ground force;
    Radau agrees with DOP853 to the same level."""
    t = T_OUT[::10]
    fine = ro.solve(t)
    assert np.max(np.abs(fine.q - sol.q[::10])) < 1e-11      # other output grid, other steps
    coarse = ro.solve(t, rtol=1e-10, atol=1e-12)
    assert np.max(np.abs(coarse.q - fine.q)) < 1e-8
    assert np.max(np.abs(coarse.qd - fine.qd)) < 1e-8
    assert np.max(np.abs(coarse.ground_force - fine.ground_force)) < 1e-8 * 6348
    radau = ro.solve([0.5, 1.0, 2.0], method="Radau", rtol=1e-10, atol=1e-12)
    k = [5, 10, 20]
    assert np.max(np.abs(radau.q - fine.q[k])) < 1e-8
    assert np.max(np.abs(radau.qd - fine.qd[k])) < 1e-8


def test_breakpoints(sol):
    """The state is continuous at the jumps, q'' and the actuators jump; right limits reported."""
    for tb in ro.BREAKPOINTS:
        k = _at(sol, tb)
        assert np.array_equal(sol.actuators[k], ro.drive_laws(tb))
        left = ro.drive_laws(tb, left=True)
        assert not np.array_equal(left, sol.actuators[k])
        qdd_left = ro.accelerations(sol.q[k], sol.qd[k], left)
        # one-sided differences of q' approach the one-sided accelerations
        dl = (sol.qd[k] - sol.qd[k - 1]) / 0.01
        dr = (sol.qd[k + 1] - sol.qd[k]) / 0.01
        assert np.max(np.abs(dl - qdd_left)) < 0.05 * np.max(np.abs(qdd_left))
        assert np.max(np.abs(dr - sol.qdd[k])) < 0.05 * np.max(np.abs(sol.qdd[k]))


def test_drive_laws():
    d = ro.drive_laws
    assert list(d(0.0)) == [6348.0, -508.0, 986.0, 0.0, 63.5]
    assert d(0.25) == pytest.approx([6348.0, 673 * 0.25 - 508, 36 * 0.25 + 986, 0.0, 63.5])
    assert d(0.5, left=True) == pytest.approx([6348.0, 673 * 0.5 - 508, 36 * 0.5 + 986, 0, 63.5])
    assert list(d(0.5)) == [4905.0, 156.0, -2.0, 0.0, 49.05]
    assert d(1.0) == pytest.approx([4905.0, 148 * np.exp(-2.75) + 8, -2.0, 0.0, 49.05])
    assert d(1.5, left=True) == pytest.approx([4905.0, 148 * np.exp(-5.5) + 8, -2, 0, 49.05])
    assert list(d(1.5)) == [3462.0, 240.0, -1019.0, 0.0, 34.6]
    assert list(d(2.0)) == [3462.0, 240.0, -1019.0, 0.0, 34.6]
    assert d([0.0, 1.0, 2.0]).shape == (3, 5)
    with pytest.raises(ValueError):
        d(-0.1)
    # benchmark remarks: F1Z symmetric about the weight, L3X about the hand's static moment
    assert d(0.0)[0] - 4905 == pytest.approx(4905 - d(2.0)[0]) and 4905 == pytest.approx(500 * 9.81)
    assert d(1.0)[4] == pytest.approx(100 * 9.81 * 0.05)


def test_ground_load_identities(sol):
    """Z1 and GA1 move the whole robot along / about the z axis, so the z components of the
    ground's force and moment about O equal F1Z and L1Z at all times (no base reaction
    along / about the joint axis)."""
    assert np.max(np.abs(sol.ground_force[:, 2] - sol.actuators[:, 0])) < 1e-9 * 6348
    assert np.max(np.abs(sol.ground_moment[:, 2] - sol.actuators[:, 1])) < 1e-9 * 6348
    assert np.max(np.abs(sol.base_reaction_force[:, 2])) < 1e-9 * 6348
    assert np.max(np.abs(sol.base_reaction_moment[:, 2])) < 1e-9 * 6348
    # the reaction is not trivially zero elsewhere
    assert np.max(np.abs(sol.base_reaction_force[:, :2])) > 100.0
    mom = sol.base_reaction_moment_about(sol.r[:, 0])
    assert np.max(np.abs(mom - (sol.base_reaction_moment
                                - np.cross(sol.r[:, 0], sol.base_reaction_force)))) == 0.0


# ----------------------------------------------------------------------------- the model
def test_mass_matrix_spd():
    rng = np.random.default_rng(3)
    for _ in range(50):
        q, _, _ = _random_state(rng)
        M = ro.mass_matrix(q)
        assert np.array_equal(M, M.T)
        assert np.min(np.linalg.eigvalsh(M)) > 0.1
        # M[Z1, Z1] is the total mass; Z1 couples only to the hand's swing
        assert M[0, 0] == pytest.approx(500.0, rel=1e-14)


def test_kinematics_against_pose():
    """Oracle velocities / Jacobians vs complex-step velocities of the independent pose;
    accelerations vs central differences of those velocities along a path (measured 6e-10)."""
    rng = np.random.default_rng(4)
    h = 1e-5
    for _ in range(20):
        q, qd, qdd = _random_state(rng)
        k = ro.kinematics(q, qd, qdd)
        r, R, v, w, P, vP = _state(q, qd)
        assert np.max(np.abs(k["r"] - r)) < 1e-14 * 10
        assert np.max(np.abs(k["R"] - R)) < 1e-14
        assert np.max(np.abs(k["P"] - P)) < 1e-13
        assert np.max(np.abs(k["v"] - v)) < 1e-13 * 10
        assert np.max(np.abs(k["w"] - w)) < 1e-13 * 10
        assert np.max(np.abs(k["vP"] - vP)) < 1e-13 * 10
        for j in range(5):
            e = np.eye(5)[j]
            _, _, vj, wj, _, vPj = _state(q, e)
            assert np.max(np.abs(k["Jv"][:, :, j] - vj)) < 1e-13
            assert np.max(np.abs(k["Jw"][:, :, j] - wj)) < 1e-13
            assert np.max(np.abs(k["JP"][:, j] - vPj)) < 1e-13
        sp = _state(*_along(q, qd, qdd, h))
        sm = _state(*_along(q, qd, qdd, -h))
        a_fd = (sp[2] - sm[2]) / (2 * h)
        al_fd = (sp[3] - sm[3]) / (2 * h)
        aP_fd = (sp[5] - sm[5]) / (2 * h)
        scale = 1 + np.max(np.abs(k["a"]))
        assert np.max(np.abs(k["a"] - a_fd)) < 1e-7 * scale
        assert np.max(np.abs(k["alpha"] - al_fd)) < 1e-7 * (1 + np.max(np.abs(k["alpha"])))
        assert np.max(np.abs(k["aP"] - aP_fd)) < 1e-7 * scale


def test_lagrange_equations():
    """d/dt(dT/dq') - dT/dq + dV/dq from the independent T, V (finite differences) equals
    M q'' + c - Q_g of the oracle (measured 4e-10 relative, finite-difference error)."""
    rng = np.random.default_rng(5)
    h, hv = 1e-5, 1.0          # T is quadratic in q': central differences in q' are exact

    def dT_dqd(q, qd):
        out = np.empty(5)
        for j in range(5):
            e = hv * np.eye(5)[j]
            out[j] = (_energy(q, qd + e)[0] - _energy(q, qd - e)[0]) / (2 * hv)
        return out

    for _ in range(10):
        q, qd, qdd = _random_state(rng)
        p = dT_dqd(*_along(q, qd, qdd, h))
        m = dT_dqd(*_along(q, qd, qdd, -h))
        ddt = (p - m) / (2 * h)
        dTq, dVq = np.empty(5), np.empty(5)
        for j in range(5):
            e = 1e-6 * np.eye(5)[j]
            Tp, Vp = _energy(q + e, qd)
            Tm, Vm = _energy(q - e, qd)
            dTq[j] = (Tp - Tm) / 2e-6
            dVq[j] = (Vp - Vm) / 2e-6
        lhs = ddt - dTq + dVq
        M = ro.mass_matrix(q)
        rhs = M @ qdd + ro.bias_forces(q, qd) - ro.gravity_forces(q)
        assert np.max(np.abs(lhs - rhs)) < 1e-7 * np.max(np.abs(rhs))
        assert np.max(np.abs(dVq + ro.gravity_forces(q))) < 1e-6 * 5000
        T, V = _energy(q, qd)
        assert ro.kinetic_energy(q, qd) == pytest.approx(T, rel=1e-12)
        assert ro.potential_energy(q) == pytest.approx(V, rel=1e-12, abs=1e-9)


def test_actuator_generalized_forces():
    """Virtual power of the five actuator action-reaction pairs, from the independent pose and
    complex-step velocities, equals Q_act . q' with Q_act = (F1Z, L1Z, F2Y, L2Y, L3X):
    F1Z e_z on body 1 (ground fixed), L1Z e_z on body 1, F2Y u on body 2 / -F2Y u on body 1 at
    r2 (on body 1's y axis u), L2Y u on body 2 / -L2Y u on body 1, L3X a on body 3 / -L3X a on
    body 2 (a = body 2's x axis)."""
    rng = np.random.default_rng(6)
    ez = np.array([0.0, 0.0, 1.0])
    for _ in range(20):
        q, qd, _ = _random_state(rng)
        Qa = rng.uniform(-1000, 1000, 5)
        r, R, v, w, _, _ = _state(q, qd)
        u = R[0][:, 1]
        a = R[1][:, 0]
        v1_at_r2 = v[0] + np.cross(w[0], r[1] - r[0])
        power = (Qa[0] * ez @ v[0] + Qa[1] * ez @ w[0] + Qa[2] * u @ (v[1] - v1_at_r2)
                 + Qa[3] * u @ (w[1] - w[0]) + Qa[4] * a @ (w[2] - w[1]))
        assert power == pytest.approx(Qa @ qd, rel=1e-12, abs=1e-9)
        assert np.allclose(R[1][:, 1], u, atol=1e-15)         # BE2 axis: body 1 y = body 2 y
        assert np.allclose(R[2][:, 0], a, atol=1e-15)         # AL3 axis: body 2 x = body 3 x


def test_ground_load_is_rate_of_momentum():
    """ground_force = dp/dt + m g e_z, ground_moment = dH_O/dt + sum r_i x m_i g e_z, with the
    momenta p = sum m_i v_i, H_O = sum r_i x m_i v_i + I_i^W w_i from the independent pose,
    differentiated along a path (central differences)."""
    rng = np.random.default_rng(7)
    h = 1e-5
    ez = np.array([0.0, 0.0, 1.0])

    def momenta(q, qd):
        r, R, v, w, _, _ = _state(q, qd)
        p, H = np.zeros(3), np.zeros(3)
        for i in range(3):
            Iw = R[i] @ np.diag(ro.INERTIAS[i]) @ R[i].T
            p += ro.MASSES[i] * v[i]
            H += ro.MASSES[i] * np.cross(r[i], v[i]) + Iw @ w[i]
        return p, H, r

    for _ in range(20):
        q, qd, qdd = _random_state(rng)
        F, Mo = ro.ground_load(ro.kinematics(q, qd, qdd))
        pp, Hp, _ = momenta(*_along(q, qd, qdd, h))
        pm, Hm, _ = momenta(*_along(q, qd, qdd, -h))
        _, _, r = momenta(q, qd)
        F_ref = (pp - pm) / (2 * h) + ro.M_TOTAL * ro.G * ez
        M_ref = (Hp - Hm) / (2 * h) + sum(np.cross(r[i], ro.MASSES[i] * ro.G * ez)
                                          for i in range(3))
        assert np.max(np.abs(F - F_ref)) < 1e-7 * np.max(np.abs(F_ref))
        assert np.max(np.abs(Mo - M_ref)) < 1e-7 * np.max(np.abs(M_ref))


def test_solution_fields_consistent(sol):
    """Solution arrays agree with kinematics() at the output states (spot check) and shapes."""
    n = len(T_OUT)
    assert sol.r.shape == (n, 3, 3) and sol.R.shape == (n, 3, 3, 3) and sol.P.shape == (n, 3)
    assert sol.actuators.shape == (n, 5) and sol.ground_moment.shape == (n, 3)
    for k in (0, 37, 100, 150, 200):
        kin = ro.kinematics(sol.q[k], sol.qd[k], sol.qdd[k])
        for key in ("r", "v", "a", "R", "w", "alpha", "P", "vP", "aP"):
            assert np.array_equal(kin[key], sol[key][k]), key
        assert np.array_equal(sol.actuators[k], ro.drive_laws(sol.t[k]))
    # actuator work state vs trapezoidal quadrature of Q_act . q' on each smooth piece
    pw = np.einsum("ij,ij->i", sol.actuators, sol.qd)
    k05, k15 = _at(sol, 0.5), _at(sol, 1.5)
    W = 0.0
    for a, b in ((0, k05), (k05, k15), (k15, n - 1)):
        seg = pw[a:b + 1].copy()
        if b in (k05, k15):                      # left limit at the segment's end
            seg[-1] = ro.drive_laws(sol.t[b], left=True) @ sol.qd[b]
        W += np.trapezoid(seg, sol.t[a:b + 1])
    assert W == pytest.approx(sol.actuator_work[-1], rel=1e-3)
