"""Checks of the independent Andrews' squeezer oracle (tests/oracles/andrews.py) against the
published benchmark data (/work/shared/benchmarks/andrews-squeezer.md) and against itself.

No twinbody import: the oracle must stay independent of the package it is used to test.
"""
import numpy as np
import pytest

from oracles import andrews as ao

TESTSET_T = [k / 1000 for k in range(31)]          # 0, 0.001, ..., 0.03 (exact decimals)
PAPER_T = [k / 100 for k in range(51)]             # 0, 0.01, ..., 0.5 (0.1 included)

# IVP test set, problem "andrews": reference solution at t = 0.03 (PSIDE, rtol = atol = 1e-14):
# q (7), q' (7), q'' (7), lambda (6).
TESTSET_REF = np.array([
    0.1581077119629904e+02, -0.1575637105984298e+02, 0.4082224013073101e-01,
    -0.5347301163226948e+00, 0.5244099658805304e+00, 0.5347301163226948e+00,
    0.1048080741042263e+01,
    0.1139920302151208e+04, -0.1424379294994111e+04, 0.1103291221937134e+02,
    0.1929337464421385e+02, 0.5735699284790808e+00, -0.1929337464421385e+02,
    0.3231791658026955e+00,
    -0.2463176316945196e+05, 0.5185037701610329e+05, 0.3241025686413781e+06,
    0.5667493645176213e+06, 0.1674362929479361e+05, -0.5667493645176222e+06,
    0.9826520791458422e+04,
    0.1991753333731910e+03, -0.2975531228015052e+02, 0.2306654119098399e+02,
    0.3145271365475927e+02, 0.2264249232082739e+02, 0.1161740700019673e+02,
])


@pytest.fixture(scope="module")
def testset():
    return ao.solve(TESTSET_T)


@pytest.fixture(scope="module")
def paper():
    return ao.solve(PAPER_T, switch_off=0.1)


def _at(sol, t):
    k = int(np.flatnonzero(sol.t == t)[0])
    return k


# ----------------------------------------------------------------------------- t = 0
def test_initial_state_is_consistent():
    q0, qd0 = ao.initial_state()
    assert np.max(np.abs(ao.CONSTRAINTS.value(q0))) < 1e-16
    assert np.all(qd0 == 0)
    # Newton from the published angles with beta fixed returns them
    assert np.max(np.abs(ao.consistent_angles(q0[0]) - q0)) < 1e-14
    phi = ao.PHI_OF_Q @ q0
    published = [-0.0617138900, -0.0617138900, 0.4552798192, 0.7100333697, 0.4873649795,
                 1.0078790544, 1.2305474445]
    assert np.max(np.abs(phi - published)) < 1e-10


def test_initial_accelerations():
    qdd, _ = ao.accelerations(*ao.initial_state(), ao.MOM)
    assert qdd[0] == pytest.approx(14222.4439199541138705911625887, rel=1e-9)
    assert qdd[1] == pytest.approx(-10666.8329399655854029433719415, rel=1e-9)
    assert qdd[0] + qdd[1] == pytest.approx(3555.611, abs=1e-3)     # K2 absolute
    assert np.max(np.abs(qdd[2:])) < 1e-8                           # dead centre: all others 0


def test_initial_multipliers():
    _, lam = ao.accelerations(*ao.initial_state(), ao.MOM)
    ref = np.array([98.5668703962410896057654982170, -6.12268834425566265503114393122,
                    0, 0, 0, 0])
    assert np.max(np.abs(lam - ref)) <= 1e-9 * np.max(np.abs(ref))


def test_initial_spring():
    L, fD, _ = ao.spring(ao.Q0)
    assert L == pytest.approx(0.052672516, abs=5e-10)
    assert ao.l0 - L == pytest.approx(0.025177, abs=5e-7)
    assert fD == pytest.approx([-52.991, -100.996], abs=5e-4)
    s0 = ao.solve([0.0])
    assert s0.spring_length[0] == L
    assert s0.spring_force[0] == pytest.approx(ao.c0 * (ao.l0 - L), rel=1e-15)
    assert s0.spring_force[0] == pytest.approx(np.hypot(-52.991, -100.996), abs=1e-3)
    assert s0.potential_energy[0] == pytest.approx(0.5 * ao.c0 * (L - ao.l0) ** 2, rel=1e-15)
    assert s0.kinetic_energy[0] == 0.0


def test_initial_reactions():
    r = {k: v[0] for k, v in ao.solve([0.0]).reactions.items()}
    assert r["E23"] == pytest.approx([98.5669, -6.1227], abs=5e-5)    # K2 on K3 at E
    assert r["B"] == pytest.approx([-45.576, 107.119], abs=5e-4)      # ground on K3
    assert r["O"] == pytest.approx([98.615, -5.344], abs=5e-4)        # ground on K1


# ----------------------------------------------------------------------------- the motion
def test_beta_published(testset):
    beta = {t: testset.q[_at(testset, t), 0] for t in (0.005, 0.01, 0.015)}
    # benchmark: "from the consistent start, a tight-tolerance solution gives about ..."
    assert beta[0.005] == pytest.approx(0.211076, abs=5e-6)
    assert beta[0.01] == pytest.approx(2.16011, abs=5e-6)
    assert beta[0.015] == pytest.approx(5.65543, abs=5e-6)
    # Handbook (Kane's method, paper Table 2), started from beta0 = -0.061994: a few tenths of
    # a percent at 0.005 s, better later (observed: 0.093 %, 0.013 %, 0.0023 %)
    handbook = {0.005: 2.10881e-01, 0.01: 2.16040e+00, 0.015: 5.65556e+00}
    for t, tol in ((0.005, 3e-3), (0.01, 5e-4), (0.015, 1e-4)):
        assert abs(beta[t] / handbook[t] - 1) < tol, (t, beta[t])


def test_ivp_testset_reference(testset):
    """The IVP test set's reference at 0.03 s. It is itself accurate to ~1e-10 relative in q,
    ~5e-8 in q' and ~1e-6 in q'', lambda (DOP853, RK45 and Radau from scipy at tight tolerance
    agree with each other to ~1e-12 in q and all differ from it by the same amounts)."""
    k = _at(testset, 0.03)
    q, qd, qdd, lam = testset.q[k], testset.qd[k], testset.qdd[k], testset.lam[k]
    ref = TESTSET_REF
    assert np.max(np.abs(q - ref[:7])) < 5e-9
    assert np.max(np.abs(qd - ref[7:14]) / np.abs(ref[7:14])) < 2e-7
    assert np.max(np.abs(qdd - ref[14:21]) / np.abs(ref[14:21])) < 5e-6
    assert np.max(np.abs(lam - ref[21:]) / np.abs(ref[21:])) < 5e-6


def test_energy_balance_testset(testset):
    eb = testset.energy_balance
    assert np.ptp(eb) <= 1e-9 * abs(eb[0])
    # constant torque: the drive work is mom * (beta - beta0)
    w = ao.MOM * (testset.q[:, 0] - ao.Q0[0])
    assert np.max(np.abs(testset.drive_work - w)) <= 1e-10 * np.max(np.abs(w))


def test_paper_scenario_energy(paper):
    after = paper.t >= 0.1
    assert after.sum() == 41
    assert np.all(paper.torque[paper.t <= 0.1] == ao.MOM)
    assert np.all(paper.torque[paper.t > 0.1] == 0.0)
    E = paper.total_energy[after]
    assert np.ptp(E) <= 1e-9 * np.mean(E)
    eb = paper.energy_balance
    assert np.ptp(eb) <= 1e-9 * abs(eb[0])
    k = _at(paper, 0.1)
    assert np.all(paper.drive_work[after] == paper.drive_work[k])
    assert paper.drive_work[k] == pytest.approx(ao.MOM * (paper.q[k, 0] - ao.Q0[0]), rel=1e-10)


def test_constraint_drift(testset, paper):
    for sol in (testset, paper):
        assert sol.g_max < 1e-10
        assert sol.gd_max < 1e-10


def test_without_baumgarte_same_solution(testset):
    """The default Baumgarte term (a = 1000/s) only damps drift: the plain index-1 system gives
    the same solution, and drifts little over 0.03 s."""
    plain = ao.solve(TESTSET_T, baumgarte=0.0)
    assert plain.g_max < 1e-10 and plain.gd_max < 1e-10
    assert np.max(np.abs(plain.q - testset.q)) < 1e-9
    assert np.max(np.abs(plain.qd - testset.qd)) < 1e-9 * np.max(np.abs(testset.qd))


def test_convergence(testset):
    coarse = ao.solve(TESTSET_T, rtol=1e-10, atol=1e-12)
    assert np.max(np.abs(coarse.q - testset.q)) < 1e-8
    scale = np.max(np.abs(testset.qd), axis=0)
    assert np.max(np.abs(coarse.qd - testset.qd) / scale) < 1e-8
    assert np.max(np.abs(coarse.lam - testset.lam)) < 1e-8 * np.max(np.abs(testset.lam))


# ----------------------------------------------------------------------------- the model
def test_mass_matrix_and_forces_from_kinematics():
    """The published M and f agree with Newton-Euler on the centre-of-mass kinematics:
    M = sum m_i J_i^T J_i + I_i P_i^T P_i, f = mom e_1 + J_D^T F_D - sum m_i J_i^T (J_i' q')."""
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, 7)
        qd = rng.uniform(-1000, 1000, 7)
        _, J, conv = ao.COM.eval(q, qd)
        mm = np.repeat(ao.MASSES, 2)
        M = J.T @ (mm[:, None] * J) + ao.PHI_OF_Q.T @ (ao.INERTIAS[:, None] * ao.PHI_OF_Q)
        Mp = ao.mass_matrix(q)
        assert np.max(np.abs(M - Mp)) <= 1e-13 * np.max(np.abs(Mp))
        _, JD, _ = ao.SPRING_D.eval(q, qd)
        _, fD, _ = ao.spring(q)
        mom = rng.uniform(-1, 1)
        f = JD.T @ fD - J.T @ (mm * conv)
        f[0] += mom
        fp = ao.forces(q, qd, mom)
        assert np.max(np.abs(f - fp)) <= 1e-12 * np.max(np.abs(fp))


def _cross(r, F):
    return r[..., 0] * F[..., 1] - r[..., 1] * F[..., 0]


def test_reactions_moment_balance(testset):
    """Reactions come from the multipliers and the bodies' force balances; each body's moment
    balance about its centre of mass is an independent check of them."""
    s, R = testset, testset.reactions
    n = len(s.t)
    pts = [ao.joint_point_positions(q) for q in s.q]
    P = {k: np.array([p[k] for p in pts]) for k in ("F", "E", "G", "H")}
    P["O"] = np.zeros((n, 2))
    P["A"] = np.tile([ao.xa, ao.ya], (n, 1))
    P["B"] = np.tile([ao.xb, ao.yb], (n, 1))
    P["D"] = np.array([ao.spring(q)[2] for q in s.q])
    c = [s.com[:, i] for i in range(7)]
    E3 = R["E23"] - R["E34"] - R["E36"]
    moments = [
        _cross(P["O"] - c[0], R["O"]) + _cross(P["F"] - c[0], -R["F"]) + s.torque,
        _cross(P["F"] - c[1], R["F"]) + _cross(P["E"] - c[1], -R["E23"]),
        _cross(P["E"] - c[2], E3) + _cross(P["B"] - c[2], R["B"])
        + _cross(P["D"] - c[2], s.spring_force_on_D),
        _cross(P["E"] - c[3], R["E34"]) + _cross(P["G"] - c[3], -R["G"]),
        _cross(P["G"] - c[4], R["G"]) + _cross(P["A"] - c[4], R["A5"]),
        _cross(P["E"] - c[5], R["E36"]) + _cross(P["H"] - c[5], -R["H"]),
        _cross(P["H"] - c[6], R["H"]) + _cross(P["A"] - c[6], R["A7"]),
    ]
    for i in range(7):
        lhs = ao.INERTIAS[i] * s.alpha[:, i]
        scale = max(np.max(np.abs(lhs)), 0.05 * np.max(np.abs(np.array(list(R.values())))))
        assert np.max(np.abs(lhs - moments[i])) <= 1e-9 * scale, ao.BODY_NAMES[i]


def test_torque_callable_and_switch():
    t = [0.0, 0.002, 0.004]
    a = ao.solve(t)
    b = ao.solve(t, torque=lambda tt: 0.033)
    assert np.array_equal(a.q, b.q)
    c = ao.solve([0.001, 0.002, 0.003, 0.004], switch_off=0.002)
    assert list(c.torque) == [0.033, 0.033, 0.0, 0.0]
    k = 1
    assert c.q[k] == pytest.approx(a.q[1], abs=1e-13)       # identical up to the switch
    assert np.all(np.diff(c.drive_work[1:]) == 0.0)
    assert c.q[3, 0] < a.q[2, 0]                           # no more drive: less rotation


def test_the_oracle_cache_returns_what_the_oracle_computes(tmp_path, monkeypatch):
    """tests/oracles.cached: a solution read back (from memory, from the file) is the oracle's own
    result bit for bit, a mutated copy does not leak into the next call, and other arguments miss."""
    import oracles

    monkeypatch.setattr(oracles, "CACHE_DIR", tmp_path)
    monkeypatch.setattr(oracles, "_memory", {})
    t = [0.0, 0.001, 0.002]
    direct = ao.solve.__wrapped__(t)
    first = ao.solve(t)
    assert len(list(tmp_path.glob("*.pickle"))) == 1 and first.q.tobytes() == direct.q.tobytes()
    first.q[:] = 0.0
    oracles._memory.clear()  # from the file now
    again = ao.solve(t)
    assert again.q.tobytes() == direct.q.tobytes() and again.lam.tobytes() == direct.lam.tobytes()
    other = ao.solve(t, switch_off=0.001)
    assert len(list(tmp_path.glob("*.pickle"))) == 2 and other.q[-1, 0] != again.q[-1, 0]
