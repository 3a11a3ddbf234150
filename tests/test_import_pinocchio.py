"""Robots from example-robot-data imported from URDF, checked against Pinocchio (tests/oracles/joint_space.py).

* Accelerations at random states and joint torques: every body's centre-of-mass and angular
  acceleration from twinbody's MBD equations ([M G^T; G 0][a; lambda] = [Q; gamma], solved at the
  state) against Pinocchio's ABA, to 1e-9 relative (both are exact up to rounding: measured
  2.5e-15 on talos_reduced, 32 bodies);
* the joint reaction wrenches (constraint reaction plus actuator, body1 on body2 at the joint
  point) against Pinocchio's RNEA at the same accelerations, 1e-9 relative;
* mass and centre of mass of the whole robot (the merged fixed links) against Pinocchio's;
* trajectories over 1.5 s of gravity and sinusoidal joint torques against Pinocchio's ABA
  integrated by DOP853 at 1e-12, both solution paths (the numbers in docs/models.md).
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import twinbody as tb
from helpers import imported
from oracles import joint_space as js_oracle
from twinbody import _core
from twinbody.importers.tree import quat_matrix
from twinbody.model import compile_scene

REL = 1e-9


def _load(name: str, **opts) -> tb.Scene:
    return imported(js_oracle.urdf_path(name), **opts)


def _random_state(m: pin.Model, rng, free: bool):
    """Pinocchio's (q, v) and twinbody's joint positions and rates for the same random state."""
    q = np.zeros(m.nq)
    v = rng.uniform(-1.0, 1.0, m.nv)
    positions, rates = {}, {}
    for name, iq, nq, iv in js_oracle.joints(m):
        if nq == 7:  # free flyer: Pinocchio [x y z qx qy qz qw], v local; twinbody [x y z w x y z], v in the parent
            e = rng.normal(size=4)
            e /= np.linalg.norm(e)
            x = rng.uniform(-1.0, 1.0, 3)
            q[iq:iq + 7] = [*x, *e[1:], e[0]]
            R = quat_matrix(e)
            positions["root_joint"] = [*x, *e]
            rates["root_joint"] = [*(R @ v[iv:iv + 3]), *v[iv + 3:iv + 6]]
            continue
        th = rng.uniform(-np.pi, np.pi)
        q[iq:iq + nq] = [np.cos(th), np.sin(th)] if nq == 2 else th
        positions[name], rates[name] = th, v[iv]
    return q, v, positions, rates


def _twinbody_at(scene: tb.Scene, m: pin.Model, positions, rates, tau):
    """(compiled scene, system, accelerations, multipliers) at the state with constant joint loads."""
    scene = scene.copy()
    scene.joint_space.set_state(scene, positions, rates)
    for name, iq, nq, iv in js_oracle.joints(m):
        if nq != 7:
            scene.add_actuator(f"tau_{name}", name, "force" if js_oracle.is_prismatic(m, name) else "torque",
                               float(tau[iv]))
    cs = compile_scene(scene)
    sys = _core.DaeSystem(cs.model)
    a, lam = sys.accelerations(0.0, cs.q0, cs.v0)
    return scene, cs, sys, a, lam


CASES = [("double_pendulum", False), ("ur5", False), ("panda", False), ("solo12", False), ("solo12", True),
         ("talos_reduced", False)]


@pytest.mark.parametrize("name,free", CASES, ids=[f"{n}-{'free' if f else 'fixed'}" for n, f in CASES])
def test_accelerations_and_reactions_match_pinocchio(name, free):
    m = js_oracle.model(name, free)
    d = m.createData()
    scene0 = _load(name, base="free" if free else "fixed")
    rng = np.random.default_rng(7)
    for _ in range(3):
        q, v, positions, rates = _random_state(m, rng, free)
        tau = rng.uniform(-2.0, 2.0, m.nv)
        if free:
            tau[:6] = 0.0   # the free flyer is unactuated
        scene, cs, sys, a, lam = _twinbody_at(scene0, m, positions, rates, tau)
        ddq = pin.aba(m, d, q, v, tau)
        pin.forwardKinematics(m, d, q, v, ddq)
        coms = {b: -(R.T @ t) for b, (body, R, t) in scene.joint_space.links.items() if body == b}
        ref = js_oracle.com_accelerations(m, d, coms)
        expect = np.zeros_like(a)
        for b, body in enumerate(cs.body_names):
            sq, sv = cs.body_slices(b)
            acc, alpha = ref[body]
            expect[sv] = np.concatenate([acc, quat_matrix(cs.q0[sq][3:]).T @ alpha])
        assert np.max(np.abs(a - expect)) <= REL * np.max(np.abs(expect)), name
        # twinbody's joint coordinates at the state are the URDF's (bodies parallel at the zero)
        out = sys.outputs(np.zeros(1), cs.q0[None], cs.v0[None], lam[None])
        for j, jn in enumerate(cs.joint_names):
            k = 0 if js_oracle.is_prismatic(m, jn) else 1
            assert abs(np.angle(np.exp(1j * (out["coordinates"][0, j, k] - positions[jn])))) < 1e-12, (name, jn)
            assert out["coordinates"][0, j, 2 + k] == pytest.approx(rates[jn], abs=1e-12), (name, jn)

        # whole-robot mass and centre of mass (the fixed links merged by the parallel-axis rule)
        masses = np.array([b.mass for b in scene.bodies])
        com = sum(mb * np.asarray(b.position) for mb, b in zip(masses, scene.bodies)) / masses.sum()
        pin_mass = sum(m.inertias[i].mass for i in range(1, m.njoints))
        if free:  # everything moves: all of Pinocchio's mass is in twinbody's bodies
            assert masses.sum() == pytest.approx(pin_mass, rel=1e-12)
            np.testing.assert_allclose(com, pin.centerOfMass(m, d, q), rtol=0, atol=1e-12 * (1 + np.abs(com).max()))

        # reactions: the total load of body1 on body2 at the joint point, against RNEA's joint forces
        pin.rnea(m, d, q, v, ddq)
        wrench = js_oracle.joint_wrenches(m, d)
        F = out["reaction_force"][0] + out["actuator_force"][0]
        M = out["reaction_torque"][0] + out["actuator_torque"][0]
        scale = max(np.abs(w).max() for pair in wrench.values() for w in pair)
        for j, jn in enumerate(cs.joint_names):
            f_ref, m_ref = wrench[jn]
            assert np.max(np.abs(F[j] - f_ref)) <= REL * scale, (name, jn)
            assert np.max(np.abs(M[j] - m_ref)) <= REL * scale, (name, jn)


def test_keeping_fixed_links_gives_the_same_dynamics():
    """merge_fixed=False keeps ur5's fixed links (base, tool0, ...) as bodies on fixed joints: the
    accelerations of the moving links are the same as merged (which match Pinocchio's, above)."""
    m = js_oracle.model("ur5")
    merged, kept = _load("ur5"), _load("ur5", merge_fixed=False)
    assert len(kept.bodies) > len(merged.bodies)
    assert any(j.type == "fixed" for j in kept.joints)
    rng = np.random.default_rng(3)
    q, v, positions, rates = _random_state(m, rng, False)
    tau = rng.uniform(-2, 2, m.nv)
    out = {}
    for label, s in (("merged", merged), ("kept", kept)):
        scene, cs, sys, a, lam = _twinbody_at(s, m, positions, rates, tau)
        out[label] = {b: a[cs.body_slices(i)[1]] for i, b in enumerate(cs.body_names)}
    compared = 0
    for b, acc in out["merged"].items():
        alone = [x for x, (body, _, _) in merged.joint_space.links.items() if body == b] == [b]
        if alone:  # the same body (frame, centre of mass) in both scenes
            np.testing.assert_allclose(out["kept"][b], acc, rtol=0, atol=REL * np.abs(acc).max())
            compared += 1
    assert compared >= 4


T_END = 1.5
T_OUT = np.linspace(0.0, T_END, 31)
TAU = {"joint1": (0.01, 3.0), "joint2": (0.005, 5.0)}  # amplitude N m, angular frequency rad/s
Q0 = {"joint1": 2.6, "joint2": 0.4}  # rad: 0.54 rad from hanging (q = 0 is upright)


@pytest.fixture(scope="module")
def pendulum_runs():
    """The double pendulum released at Q0 under gravity and tau_i = A_i sin(w_i t): Pinocchio +
    DOP853 (1e-12), twinbody MBD at rtol 1e-8 and 1e-10, FE at two steps."""
    m = js_oracle.model("double_pendulum")
    tau = lambda t: np.array([A * np.sin(w * t) for A, w in TAU.values()])  # noqa: E731
    ref = js_oracle.simulate(m, np.array(list(Q0.values())), np.zeros(2), tau, T_OUT)
    scene = _load("double_pendulum", positions=Q0)
    for jn, (A, w) in TAU.items():
        scene.add_actuator(f"motor_{jn}", jn, "torque", f"{A!r}*sin({w!r}*t)")
    runs = {rtol: tb.simulate(scene, "mbd", rtol=rtol, output_times=T_OUT, t_end=T_END) for rtol in (1e-8, 1e-10)}
    for dt in (4e-5, 2e-5):
        runs[dt] = tb.simulate(scene, "fe", dt=dt, output_times=T_OUT, t_end=T_END)
    return ref, runs


def _joint_errors(res, ref):
    q = np.column_stack([res.joint(j).coordinates[:, 0] for j in TAU])
    qd = np.column_stack([res.joint(j).coordinate_rates[:, 0] for j in TAU])
    rows = [int(np.argmin(np.abs(res.t - t))) for t in ref.t]
    assert np.allclose(res.t[rows], ref.t, rtol=0, atol=1e-12)
    return np.max(np.abs(q[rows] - ref.q)), np.max(np.abs(qd[rows] - ref.qd))


def test_double_pendulum_trajectory_against_the_joint_space_oracle(pendulum_runs):
    """Both paths in joint coordinates (res.joint(name).coordinates) against the oracle.

    The motion amplifies initial errors at most 5 times over 1.5 s (perturbed oracle runs: 4.7),
    so IDA's local error control at rtol over N steps of |q| <= 3 rad bounds the global error by
    N rtol 3 rad 5: 7.5e-6 rad at rtol 1e-10 (N ~ 5000; measured 3.1e-8 rad, 4.3e-7 rad/s), and
    tightening rtol 100 times must shrink it (measured 7.5 times). FE: second order in the step
    (its penalty stiffness follows the step, and so does its compliance error): 3.6-4.4 times
    less per halving (measured 4.0: 6.1e-5 and 1.5e-5 rad)."""
    ref, runs = pendulum_runs
    assert 1.0 < np.ptp(ref.q[:, 0]) < 1.5  # it swings about the hanging position
    eq, eqd = _joint_errors(runs[1e-10], ref)
    assert eq < 7.5e-6 and eqd < 7.5e-5, (eq, eqd)
    assert _joint_errors(runs[1e-8], ref)[0] > 5 * eq
    e1, _ = _joint_errors(runs[4e-5], ref)
    e2, _ = _joint_errors(runs[2e-5], ref)
    assert e2 < 1e-4
    assert 3.6 < e1 / e2 < 4.4, (e1, e2)
