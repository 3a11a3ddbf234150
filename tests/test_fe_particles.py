"""Particle bodies and distance joints on the FE path.

- pendulum (1 kg on a 1 m rod, released horizontal): position against the exact solution
  (tests/oracles/pendulum.py, Jacobi elliptic functions) and the energy over the whole 2000 s
  (about 845 periods). Central differences are symplectic: without penalty damping the energy
  error is bounded (the same largest deviation in the first and the last 10 s), O(dt^2), no drift.
- mixed planar and spatial scenes (rigid bar, two particles, distance, revolute / spherical joints,
  a spring, a force) against the MBD path at tight tolerance: second order in dt; the specialised
  joint loops and the generic joint evaluation give the same numbers.
"""
from __future__ import annotations

import numpy as np
import pytest

import twinbody as tb
from oracles import pendulum
from twinbody.solvers.assembly import assembled_scene
from test_particles import _mixed_planar, _mixed_spatial

T_END = 2000.0


def _pendulum_fe(dt, **kw):
    ts = np.arange(0.0, T_END + 1e-9, 0.01)
    r = tb.simulate("pendulum", method="fe", dt=dt, output_times=ts, **kw)
    _, _, p, _ = pendulum.solve(r.t)
    err = np.linalg.norm(r.body("P1").position - p, axis=1)
    return r, err


def _window_max(r, x, lo, hi):
    return np.abs(x[(r.t >= lo) & (r.t <= hi)]).max()


@pytest.fixture(scope="module")
def undamped():
    return {dt: _pendulum_fe(dt, damping_ratio=0.0) for dt in (1e-3, 5e-4)}


def test_pendulum_fe_energy_error_is_bounded_over_2000_s(undamped):
    """Measured (dt 1e-3, kp 2.65e6 N/m from dt, no penalty damping): max |E - E0| = 3.6088e-5 J
    in 0-10 s, 90-100 s, 990-1000 s and 1990-2000 s alike (equal to 1e-6 relative): bounded, no
    drift. Nothing is dissipated. (With the default penalty damping 0.1 the penalty mode's discrete
    energy makes the balance move slowly: 3.6e-5 -> 9.3e-5 J over 2000 s, benchmarks/hard_cases.py.)"""
    r, _ = undamped[1e-3]
    E = r.energy
    dE = E.total - E.total[0]
    first = _window_max(r, dE, 0.0, 10.0)
    last = _window_max(r, dE, T_END - 10.0, T_END)
    assert 3.0e-5 < first < 4.2e-5
    assert last == pytest.approx(first, rel=1e-3)
    assert np.abs(dE).max() <= first * (1 + 1e-3)
    assert np.all(E.dissipated == 0.0)
    np.testing.assert_allclose(E.balance, E.total, rtol=0, atol=1e-12)  # no work, no dissipation


def test_pendulum_fe_energy_error_and_position_error_are_second_order(undamped):
    """Halving dt: energy error 3.61e-5 -> 9.02e-6 J (4.00x); position error vs the exact solution
    at 10 s 1.64e-4 -> 4.09e-5 m, at 2000 s 2.53e-2 -> 6.37e-3 m (3.97x: a phase error growing
    linearly in time, as for any consistent integrator; the energy does not grow)."""
    (r1, e1), (r2, e2) = undamped[1e-3], undamped[5e-4]
    dE1 = np.abs(r1.energy.total - r1.energy.total[0]).max()
    dE2 = np.abs(r2.energy.total - r2.energy.total[0]).max()
    assert 3.8 < dE1 / dE2 < 4.2
    i1, i2 = r1.at(10.0), r2.at(10.0)
    assert e1[i1] < 2.0e-4 and e2[i2] < 5.0e-5
    assert 3.6 < e1[i1] / e2[i2] < 4.4
    assert 3.6 < e1[-1] / e2[-1] < 4.4
    assert e2[-1] < 8e-3
    # the rod's stretch is the penalty compliance m (g + l w^2) / kp: about 9e-6 m at dt 1e-3
    assert r1.constraint_violation.max() < 1.2e-5
    assert 3.6 < r1.constraint_violation.max() / r2.constraint_violation.max() < 4.4


def test_pendulum_fe_default_damping_dissipates_little():
    """Default penalty damping (0.1 of critical): over 100 s the penalty dampers take 1.9e-5 J
    (dt 1e-3) out of a motion with |V| up to 9.81 J; the position error at 10 s is that of the
    undamped run (1.8e-4 vs 1.6e-4 m). The dissipated energy is not monotone from output to output
    (+-1.5e-5 J): the dampers see the half-step velocity before, and near the stability limit
    (omega dt = 1.6 for the rod's penalty mode) that lags v_n by a large phase; only its trend is
    dissipative."""
    r = tb.simulate("pendulum", method="fe", dt=1e-3, t_end=100.0)
    _, _, p, _ = pendulum.solve(r.t)
    err = np.linalg.norm(r.body("P1").position - p, axis=1)
    assert err[r.at(10.0)] < 2.0e-4
    assert 0.0 < r.energy.dissipated[-1] < 3e-5


@pytest.fixture(scope="module", params=[2, 3], ids=["planar", "spatial"])
def mixed(request):
    # its spring has a 0.7 N s/m damper; the scene as written leaves joints open (rod2, ball2), and
    # both paths start from its assembled state
    s = assembled_scene(_mixed_planar() if request.param == 2 else _mixed_spatial())
    ts = np.linspace(0.0, 1.0, 101)
    ref = tb.simulate(s, rtol=1e-11, output_times=ts)
    return s, ts, ref


def _max_error(r, ref):
    return max(np.abs(r.body(b).position - ref.body(b).position).max() for b in ("bar", "P1", "P2"))


def test_particles_fe_match_mbd_to_second_order(mixed):
    """Measured against MBD GGL rtol 1e-11: max position error, planar 4.84e-6 m (dt 1e-4),
    1.21e-6 m (5e-5), 3.02e-7 m (2.5e-5); spatial 5.49e-6, 1.37e-6, 3.43e-7 m: 4.0x per halving,
    with the spring's damper (the physical dampers see the predicted full-step velocity; with the
    half-step one it was first order: planar 1.79e-5, 9.2e-6, 4.6e-6 m)."""
    s, ts, ref = mixed
    e = [_max_error(tb.simulate(s, method="fe", dt=dt, output_times=ts), ref) for dt in (1e-4, 5e-5)]
    assert e[0] < 6e-6
    assert 3.6 < e[0] / e[1] < 4.4


def test_particles_fe_fast_and_generic_joint_paths_agree(mixed):
    """Same arithmetic up to rounding (planar: bit-identical; spatial: q within 3e-14 m measured):
    the penalty forces kp e then agree to kp x that rounding (kp ~ 1e8 N/m: 2.2e-7 N measured)."""
    s, ts, _ = mixed
    a = tb.simulate(s, method="fe", dt=1e-4, output_times=ts)
    b = tb.simulate(s, method="fe", dt=1e-4, output_times=ts, generic=True)
    np.testing.assert_allclose(a.q, b.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.multipliers, b.multipliers, rtol=0, atol=2e-6)


def test_particle_fe_result_has_positions_and_no_angle(mixed):
    """The scene's start does not close rod2: both paths start from the same projected state."""
    s, ts, ref = mixed
    r = tb.simulate(s, method="fe", dt=1e-4, output_times=ts)
    p = r.body("P1")
    assert p.kind == "particle" and p.angle is None and p.angular_velocity is None
    d = s.dimension
    assert p.position.shape == (len(ts), d) and p.velocity.shape == (len(ts), d)
    np.testing.assert_allclose(p.position[0], ref.body("P1").position[0], atol=1e-12)
    np.testing.assert_allclose(p.velocity[0], ref.body("P1").velocity[0], atol=1e-12)
