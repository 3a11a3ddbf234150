"""The MBD path on Andrews' squeezer (the IVP test-set variant, constant torque, 0..0.03 s) against
independent numbers: the benchmark's published values (/work/shared/benchmarks/andrews-squeezer.md),
the paper's Table 2 (Handbook, Kane's method) and the minimal-coordinate oracle
(tests/oracles/andrews.py, scipy DOP853 at rtol 1e-12, itself checked in test_oracle_andrews.py).

Measured on this machine (rtol 1e-8 unless stated; "normwise" error at a time t is
max_i |phi_i - phi_i_ref| / max_i |phi_i_ref| over the 7 absolute angles, "per angle" is
max_i |phi_i - phi_i_ref| / |phi_i_ref|):

    formulation           normwise    per angle   max |C| (m)  max |G v| (m/s)   steps
    ggl                   7.9e-7      1.3e-5      2.1e-11      3.1e-8            2163
    ggl, rtol 1e-10       8.9e-9      1.2e-7
    index1                3.1e-7      3.0e-5      5.8e-9       5.4e-7            1476
    index1 + Baumgarte    1.5e-7      1.1e-5      1.5e-10      1.9e-7            1305   (alpha = beta = 1000/s)
    index3                2.0e-4      1.4e-2      7.6e-10      2.7e-4             807

(Index 3 depends on the output grid: with velocities out of the error test IDA's first step is
0.001 x the first output time, and the 0.03 s angles move by up to 1e-3 relative with it; the
numbers above are for outputs every 0.1 ms. GGL and index 1 give bit-identical runs on any grid.)

The per-angle errors are largest for phi2 and phi4, which pass near zero (0.0095 rad at 0.005 s,
-0.0103 rad at 0.03 s); their absolute errors are like the others'. GGL's error at rtol 1e-8 is
mostly made while starting from rest (IDA's first step is 3e-12 s; the displacement is off by
~30 % in the first steps, within atol): with a first step of 1e-9 s the errors at 0.005 and
0.01 s are ~30x smaller, with 1e-12 s ~2.5x larger. The 7.9e-7 against the 1e-6 bound below is
therefore a thin margin that depends on IDA's start-up.
"""
from __future__ import annotations

import numpy as np
import pytest

import twinbody as tb

from oracles import andrews as ao

BODIES = ["K1", "K2", "K3", "K4", "K5", "K6", "K7"]
CHECK_T = (0.005, 0.01, 0.015, 0.03)
# every 0.1 ms (exact decimals: k / 10000 is the double nearest to the decimal, as the literals above)
GRID = tuple(k / 10000 for k in range(301))

# benchmark file, "Checks at t = 0" (30 digits as published)
BETA_DD = 14222.4439199541138705911625887
THETA_DD = -10666.8329399655854029433719415
LAMBDA_E = (98.5668703962410896057654982170, -6.12268834425566265503114393122)  # K2 on K3 at E

# the formulations compared in test 5: name -> simulate options (rtol 1e-8 throughout)
FORMULATIONS = {
    "ggl": dict(formulation="ggl"),
    "index1": dict(formulation="index1"),
    "index1-baumgarte": dict(formulation="index1", baumgarte=(1000.0, 1000.0)),
    "index3": dict(formulation="index3"),
}


@pytest.fixture(scope="module")
def oracle():
    """The oracle at t = 0 and the check times (restarted at each: no interpolation error)."""
    return ao.solve((0.0,) + CHECK_T)


def _idx(res, times):
    k = [int(np.flatnonzero(res.t == t)[0]) for t in times]  # outputs exactly at the times
    return np.array(k)


def _angles(res):
    return np.column_stack([res.body(b).angle for b in BODIES])


def _errors(res, oracle, times=CHECK_T):
    """(normwise, per-angle) relative errors of the absolute angles at the times, each (len(times),)."""
    phi = _angles(res)[_idx(res, times)]
    ref = oracle.phi[_idx(oracle, times)]
    err = np.abs(phi - ref)
    return err.max(axis=1) / np.abs(ref).max(axis=1), (err / np.abs(ref)).max(axis=1)


def _run(mbd_run, key, rtol=1e-8):
    return mbd_run("squeezer-testset", output_times=GRID, rtol=rtol, **FORMULATIONS[key])


# ----------------------------------------------------------------------------- 1. t = 0
@pytest.mark.parametrize("formulation", ["ggl", "index1", "index3"])
def test_initial_accelerations_and_reactions(mbd_run, formulation):
    """At t = 0 (consistent rest state): angular accelerations and joint reactions against the
    benchmark's published digits and the oracle's (1e-6 relative, as the issue asks)."""
    res = mbd_run("squeezer-testset", output_times=(0.0,), t_end=1e-4, rtol=1e-8, formulation=formulation)
    o = ao.solve([0.0])
    assert res.t[0] == 0.0
    alpha = np.array([res.body(b).angular_acceleration[0] for b in BODIES])
    # benchmark, 30 digits: beta'' (K1) and beta'' + Theta'' (K2 absolute); the printed 3555.611
    assert alpha[0] == pytest.approx(BETA_DD, rel=1e-6)
    assert alpha[1] == pytest.approx(BETA_DD + THETA_DD, rel=1e-6)
    assert alpha[0] == pytest.approx(14222.444, abs=5e-4) and alpha[1] == pytest.approx(3555.611, abs=5e-4)
    # "all other angular accelerations are zero at t = 0" (dead centre): roundoff only
    assert np.max(np.abs(alpha[2:])) < 1e-9 * alpha[0]
    # oracle (same 7 absolute accelerations)
    assert np.max(np.abs(alpha - o.alpha[0])) <= 1e-6 * np.max(np.abs(o.alpha[0]))

    def reaction(name):
        return res.joint(name).force[0]

    # published digits, at their precision (half a unit of the last printed digit)
    assert reaction("B") == pytest.approx([-45.576, 107.119], abs=5e-4)      # ground on K3
    assert reaction("O") == pytest.approx([98.615, -5.344], abs=5e-4)        # ground on K1
    assert reaction("E23") == pytest.approx([98.5669, -6.1227], abs=5e-5)    # K2 on K3
    # the 30-digit multipliers of the benchmark are the force K2 exerts on K3 at E
    assert np.linalg.norm(reaction("E23") - LAMBDA_E) <= 1e-6 * np.linalg.norm(LAMBDA_E)
    # the oracle's digits, every joint (the six unloaded ones are zero at t = 0)
    scale = max(np.linalg.norm(v[0]) for v in o.reactions.values())
    for name in ao.JOINT_NAMES:
        ref = o.reactions[name][0]
        assert np.linalg.norm(reaction(name) - ref) <= 1e-6 * max(np.linalg.norm(ref), 1e-9 * scale), name
    # spring: |DC| = 0.052672516 m, compressed: tension negative, magnitude c0 (l0 - L)
    sp = res.spring("spring")
    assert sp.length[0] == pytest.approx(0.052672516, abs=5e-10)
    assert sp.force[0] == pytest.approx(-o.spring_force[0], rel=1e-12)
    assert sp.force[0] < 0


# ----------------------------------------------------------------------------- 2. accuracy
def test_angles_against_oracle_rtol_1e8(mbd_run, oracle):
    """rtol 1e-8, GGL: the 7 absolute angles at 0.005, 0.01, 0.015, 0.03 s within 1e-6 relative
    of the oracle, normwise (see the module docstring; measured 3.1e-7, 7.9e-7, 1.8e-7, 1.8e-7).
    Per angle this run is only at 1.3e-5 (phi2 near zero): see the rtol 1e-10 test below."""
    norm, _ = _errors(_run(mbd_run, "ggl"), oracle)
    assert np.all(norm < 1e-6), norm


def test_angles_each_within_1e6_relative_rtol_1e10(mbd_run, oracle):
    """Every angle to 1e-6 of its own value needs a tighter tolerance than 1e-8 (GGL per-angle
    error: 1.3e-5 at rtol 1e-8, 1.8e-6 at 1e-9, 1.2e-7 at 1e-10); so the per-angle reading of the
    requirement is checked at rtol 1e-10."""
    norm, per_angle = _errors(_run(mbd_run, "ggl", rtol=1e-10), oracle)
    assert np.all(per_angle < 1e-6), per_angle
    assert np.all(norm < 1e-7), norm   # measured <= 9e-9


def test_crank_angle_against_published(mbd_run, oracle):
    """beta (= phi1) at 0.005, 0.01, 0.015 s.

    * The benchmark's tight-tolerance values from the consistent start ("about 0.211076, 2.16011,
      5.65543"), to their printed digits (rtol 1e-10 run).
    * Paper Table 2 (Handbook), which started from beta0 = -0.061994 instead of -0.0617139: the
      difference their start makes is measured with the oracle started from there (0.0014, 0.0066,
      0.0041 rad); twinbody must be no farther from the Handbook than that plus half a unit of the
      last printed digit. Observed: 1.9e-4, 2.9e-4, 1.3e-4 rad (0.093 %, 0.013 %, 0.0023 %).
      (The oracle from -0.061994 does not reproduce the Handbook's digits either: it is off by
      0.58 %, 0.32 %, 0.074 %; the published values lie between the two starts.)
    """
    times = (0.005, 0.01, 0.015)
    tight = _angles(_run(mbd_run, "ggl", rtol=1e-10))[_idx(_run(mbd_run, "ggl", rtol=1e-10), times), 0]
    assert tight == pytest.approx([0.211076, 2.16011, 5.65543], abs=5e-6)
    assert tight[0] == pytest.approx(0.211076, abs=5e-7)

    beta = _angles(_run(mbd_run, "ggl"))[_idx(_run(mbd_run, "ggl"), times), 0]
    handbook = np.array([2.10881e-01, 2.16040e+00, 5.65556e+00])
    half_digit = np.array([5e-7, 5e-6, 5e-6])
    other_start = ao.solve(times, q0=ao.consistent_angles(-0.061994))
    spread = np.abs(oracle.phi[_idx(oracle, times), 0] - other_start.q[:, 0])
    assert np.all(np.abs(beta - handbook) <= spread + half_digit), (beta - handbook, spread)
    # and the agreement the benchmark file announces: a few tenths of a percent, better later
    assert np.all(np.abs(beta / handbook - 1) < [3e-3, 5e-4, 1e-4])


# ----------------------------------------------------------------------------- 5. formulations
@pytest.fixture(scope="module")
def formulation_runs(mbd_run):
    return {k: _run(mbd_run, k) for k in FORMULATIONS}


def _quarters(res, values):
    edges = np.linspace(0.0, 0.03, 5)
    return np.array([values[(res.t > a) & (res.t <= b)].max() for a, b in zip(edges[:-1], edges[1:])])


def test_formulation_accuracy(formulation_runs, oracle):
    """Normwise angle error against the oracle at the check times, rtol 1e-8 (upper bounds a
    little above the measured values in the module docstring)."""
    bound = {"ggl": 1e-6, "index1": 1e-6, "index1-baumgarte": 1e-6, "index3": 1e-3}
    measured = {k: _errors(r, oracle)[0].max() for k, r in formulation_runs.items()}
    for k, b in bound.items():
        assert measured[k] < b, (k, measured[k])


def test_index1_without_stabilization_drifts(formulation_runs):
    """The index-1 (acceleration-level) formulation controls only G a = gamma: C and G v drift.
    Measured over 0.03 s: max |C| 5.8e-9 m, growing quarter by quarter (2.6e-10, 1.8e-9, 3.8e-9,
    5.8e-9 m); GGL stays at 2e-11 m. Lower bounds that prove the drift: max |C| > 1e-9 m,
    more than 100x GGL's, and the last quarter's > 5x the first's."""
    plain, ggl = formulation_runs["index1"], formulation_runs["ggl"]
    C = plain.constraint_violation
    q = _quarters(plain, C)
    assert C.max() > 1e-9
    assert C.max() > 100 * ggl.constraint_violation.max()
    assert np.all(np.diff(q) > 0) and q[-1] > 5 * q[0], q
    assert plain.velocity_violation.max() > 1e-7        # measured 5.4e-7 m/s


def test_baumgarte_drifts_less(formulation_runs):
    """Baumgarte terms (alpha = beta = 1000/s) pull C and G v back: max |C| 19x to 93x less than
    without and max |G v| (1.9-3.0e-7 m/s) 1.4x to 6.9x less: the spread of runs whose crank angle
    moved by rounding (0, +-1e-17, 2e-17, 5e-17 rad; both drifts follow IDA's step sequence, which
    follows the start's rounding); the drift stops growing."""
    plain, stab = formulation_runs["index1"], formulation_runs["index1-baumgarte"]
    assert stab.constraint_violation.max() < plain.constraint_violation.max() / 10
    assert stab.velocity_violation.max() < plain.velocity_violation.max()
    q_plain, q_stab = _quarters(plain, plain.constraint_violation), _quarters(stab, stab.constraint_violation)
    assert q_stab[-1] < q_plain[-1] / 10


def test_ggl_does_not_drift(formulation_runs):
    """GGL enforces C = 0 and G v = 0: position violation < 1e-8 m (the issue's bound; measured
    2.1e-11 m at interpolated outputs, 3e-12 m at step ends), no growth."""
    ggl = formulation_runs["ggl"]
    assert ggl.constraint_violation.max() < 1e-8
    assert ggl.constraint_violation.max() < 1e-10          # measured 2.1e-11
    assert ggl.velocity_violation.max() < 1e-6              # measured 3.1e-8 m/s (|v| ~ 10 m/s)
    assert ggl.constraint_violation.max() < formulation_runs["index1"].constraint_violation.max() / 100


def test_index3_positions_only(formulation_runs):
    """Index 3 keeps C(q) = 0 (measured 7.6e-10 m) but its velocities are out of the error test
    (see solvers/ida.py): G v is not controlled (measured 2.7e-4 m/s, 9000x GGL's)."""
    r = formulation_runs["index3"]
    assert r.constraint_violation.max() < 1e-8
    assert r.velocity_violation.max() > 100 * formulation_runs["ggl"].velocity_violation.max()


# ----------------------------------------------------------------------------- 6. free body
def _cross(r, f):
    return r[..., 0] * f[..., 1] - r[..., 1] * f[..., 0]


def test_reactions_free_body_of_K3(mbd_run):
    """Newton-Euler for K3 from Result outputs and scene geometry only: the forces on K3 are
    B (ground on K3), E23 (K2 on K3), minus E34 and E36 (K3 on K4, K3 on K6) and the spring at D
    (tension along D -> C); their sum is m3 a3, their moment about the centre of mass I3 alpha3.
    rtol 1e-10; residual measured 9e-10 of the force scale (~200 N) for the force and 6e-10 for
    the moment (the multipliers and accelerations come from IDA's Newton solve; 7e-8 at rtol 1e-8)."""
    res = _run(mbd_run, "ggl", rtol=1e-10)
    scene = tb.load_scene("squeezer-testset")
    k3 = scene.body("K3")
    k = _idx(res, (0.0,) + CHECK_T)
    b = res.body("K3")
    c3, th = b.position[k], b.angle[k]
    R = np.stack([np.stack([np.cos(th), -np.sin(th)], -1), np.stack([np.sin(th), np.cos(th)], -1)], -2)

    def point(name):  # world position of a K3 point
        return c3 + R @ np.array(k3.points[name])

    pE, pB, pD = point("E"), point("B"), point("D")
    C = np.array(scene.ground_points["C"])
    u = (C - pD) / np.linalg.norm(C - pD, axis=1)[:, None]
    sp = res.spring("spring")
    assert sp.length[k] == pytest.approx(np.linalg.norm(C - pD, axis=1), rel=1e-12)
    F_D = sp.force[k][:, None] * u                  # tension pulls D towards C
    F_B = res.joint("B").force[k]
    F_E = res.joint("E23").force[k] - res.joint("E34").force[k] - res.joint("E36").force[k]
    total = F_B + F_E + F_D
    moment = _cross(pB - c3, F_B) + _cross(pE - c3, F_E) + _cross(pD - c3, F_D)
    scale = np.max(np.abs(np.concatenate([F_B, F_E, F_D])))
    ma = k3.mass * b.acceleration[k]
    Ia = k3.inertia * b.angular_acceleration[k]
    assert np.max(np.abs(total - ma)) <= 1e-7 * scale
    lever = np.max(np.linalg.norm(np.concatenate([pB - c3, pE - c3, pD - c3]), axis=1))
    assert np.max(np.abs(moment - Ia)) <= 1e-7 * scale * lever
    # not trivially satisfied: the body accelerates and the reactions are large
    assert np.max(np.abs(ma)) > 10 and scale > 50
    # a revolute joint transmits no torque about its point
    for name in ("B", "E23", "E34", "E36"):
        assert np.max(np.abs(res.joint(name).torque[k])) <= 1e-12 * scale * lever


def test_reactions_against_oracle(mbd_run, oracle):
    """Every joint's reaction (body1 on body2) against the oracle's Newton-law reactions at the
    check times: same sign convention and point. rtol 1e-10; measured <= 7e-9 of the largest
    reaction (333 N; 6.7e-7 at rtol 1e-8)."""
    res = _run(mbd_run, "ggl", rtol=1e-10)
    k, ko = _idx(res, CHECK_T), _idx(oracle, CHECK_T)
    scale = max(np.max(np.linalg.norm(v[ko], axis=1)) for v in oracle.reactions.values())
    for name in ao.JOINT_NAMES:
        err = np.linalg.norm(res.joint(name).force[k] - oracle.reactions[name][ko], axis=1)
        assert np.max(err) <= 1e-7 * scale, (name, err)
