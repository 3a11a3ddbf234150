"""Spatial bodies and joints on the MBD path: the generic joint checks over the joint list, the IDA
Jacobian, the robot manipulator against its independent oracle (tests/oracles/robot.py), and
spatial problems with analytic answers."""
from __future__ import annotations

import zlib

import numpy as np
import pytest

import twinbody as tb
from twinbody import _core
from twinbody.model import FORMULATIONS, compile_scene, quat_to_matrix
from twinbody.scenes.elements import ACTUATOR_KINDS, MOTION_COORDINATES
from twinbody.solvers import ida
from twinbody.solvers import constraints

from helpers import check_ida_jacobian, joint_fields
from oracles import robot as robot_oracle

ROBOT_TIMES = [0.5, 1.0, 1.5, 2.0]


def _rand_quat(rng):
    e = rng.normal(size=4)
    return list(e / np.linalg.norm(e))


# a motion row type's joint: one that has its coordinate, the one with the most coordinates
# (motion-rotation/3 on a cylindrical joint, motion-rotation2/3 on a universal one;
# scene.MOTION_COORDINATES, from the joint list)
MOTION_BASE = {(f"motion-{c}", dim): max((kw for kw, cs in MOTION_COORDINATES[dim].items() if c in cs),
                                         key=lambda kw: (len(MOTION_COORDINATES[dim][kw]), kw))
               for dim in (2, 3) for c in {c for cs in MOTION_COORDINATES[dim].values() for c in cs}}


def _two_body_scene(jtype: str, rng, dim: int) -> tb.Scene:
    """Two bodies at random poses joined by one joint of the given type (not assembled: the
    generic checks below do not need the constraint satisfied); a motion row type: a joint that
    has its coordinate, prescribed by a law of zero acceleration (gamma has no L'' then)."""
    motion = MOTION_BASE.get((jtype, dim))
    if motion:
        s = _two_body_scene(motion, rng, dim)
        s.add_motion("m", "j", "0.3 + 0.7*t", coordinate=jtype.split("-")[1])
        return s
    s = tb.Scene(f"two-{jtype}", dimension=dim, gravity=[0.0] * dim)
    for name in ("A", "B"):
        if dim == 3:
            s.add_body(name, mass=1.0 + rng.random(), inertia=[1.0, 1.5, 2.0], position=list(rng.normal(size=3)),
                       orientation=_rand_quat(rng), points={"p": list(rng.normal(size=3))})
        else:
            s.add_body(name, mass=1.0 + rng.random(), inertia=0.3, position=list(rng.normal(size=2)),
                       angle=float(rng.normal()), points={"p": list(rng.normal(size=2))})
    s.add_joint("j", jtype, "A", "B", point1="p", point2="p", **joint_fields(dim, jtype, [0.3, -0.5, 0.8][:dim]))
    return s


JOINT_TYPES = sorted(_core.joint_types)  # "keyword/dim" for every type of the one joint list


@pytest.mark.parametrize("key", JOINT_TYPES)
def test_joint_rows_jacobian_and_gamma_match_finite_differences(key):
    """For every joint type of the list: G v = dC/dt and gamma = -(dG/dt) v, by central differences
    along q(t) = q + t N(q) v (N maps velocities to coordinate rates)."""
    jtype, dim = key.split("/")
    rng = np.random.default_rng(sum(map(ord, key)))
    cs = compile_scene(_two_body_scene(jtype, rng, int(dim)))
    sys = _core.DaeSystem(cs.model, 0, 0.0, 0.0)
    q = constraints.displace(cs, cs.q0, np.zeros(sys.nv))
    v = rng.normal(size=sys.nv)
    qd = sys.qdot(q, v)
    G = sys.constraint_jacobian(q)
    h = 1e-6
    Cdot_fd = (sys.constraints(q + h * qd) - sys.constraints(q - h * qd)) / (2 * h)
    np.testing.assert_allclose(G @ v, Cdot_fd, rtol=1e-7, atol=1e-8)
    Gdot_v = (sys.constraint_jacobian(q + h * qd) @ v - sys.constraint_jacobian(q - h * qd) @ v) / (2 * h)
    if int(dim) == 3:
        # spatial: G is taken with respect to the body-frame angular velocity; moving along q(t)
        # also changes the frame in which v's angular part is expressed only through R(e(t)),
        # which the finite difference captures; the quaternion stays unit to O(h^2).
        pass
    np.testing.assert_allclose(sys.gamma(q, v), -Gdot_v, rtol=1e-6, atol=1e-7)
    base = MOTION_BASE.get((jtype, int(dim)))
    assert G.shape[0] == _core.joint_types[key][1] + (_core.joint_types[f"{base}/{dim}"][1] if base else 0)


def _robot_state(cs, rng):
    sys = _core.DaeSystem(cs.model, 0, 0.0, 0.0)
    q, v, a, lam = ida.consistent_state(sys, cs, 0.0, cs.q0, cs.v0)
    return q + 0.01 * rng.normal(size=len(q)), rng.normal(size=len(v))


@pytest.mark.parametrize("form", ["ggl", "index1", "index3"])
def test_spatial_ida_jacobian_matches_finite_differences(form):
    """The robot's IDA Jacobian (hand-coded, cpp/src/dae_spatial.cpp) against central differences
    of the residual, at a random state and cj; the sparse data equal the dense matrix on the
    pattern and the pattern holds every non-zero."""
    cs = compile_scene(tb.load_scene("robot"))
    rng = np.random.default_rng(7)
    sys = _core.DaeSystem(cs.model, FORMULATIONS[form], 2.0, 3.0)
    n = sys.n
    y, yp = rng.normal(size=n), rng.normal(size=n)
    q, v = _robot_state(cs, rng)
    y[:sys.nq], y[sys.nq:sys.nq + sys.nv] = q, v
    check_ida_jacobian(sys, 0.7, y, yp, 13.7)


SPATIAL_TYPES = sorted(k.split("/")[0] for k in JOINT_TYPES if k.endswith("/3"))


def _all_elements_scene(jtype: str, rng) -> tb.Scene:
    """Bodies A, B, C at random poses: the joint type between ground and A and between A and B
    (the one-body and the two-body paths), a fixed joint B-C, damped springs A-B and C-ground, a
    torque on A reacting on C about a skew axis, a point force on B, gravity, and where the joint
    has an axis the actuators it takes (force, torque) on the A-B joint; a motion row type: both
    joints of its MOTION_BASE type with a motion each (laws with L' and L'' nonzero). Not assembled:
    the Jacobian's check does not need the constraints satisfied."""
    motion = MOTION_BASE.get((jtype, 3))
    if motion:
        s = _all_elements_scene(motion, rng)
        coordinate = jtype.split("-")[1]
        s.add_motion("mg", "g", "0.5*sin(2*t) + t^2", coordinate=coordinate)
        s.add_motion("mj", "j", "-0.3 + 1.7*t - 0.4*t^3", coordinate=coordinate)
        return s
    s = tb.Scene(f"all-{jtype}", dimension=3, gravity=[0.4, -9.81, 1.3])
    s.add_ground_point("O", list(rng.normal(size=3)))
    for name in ("A", "B", "C"):
        s.add_body(name, mass=1.0 + rng.random(), inertia=list(1.0 + rng.random(3)), position=list(rng.normal(size=3)),
                   orientation=_rand_quat(rng), points={"p": list(rng.normal(size=3)), "q": list(rng.normal(size=3))})
    axis = joint_fields(3, jtype, [0.3, -0.5, 0.8])
    s.add_joint("g", jtype, "ground", "A", point1="O", point2="p", **axis)
    s.add_joint("j", jtype, "A", "B", point1="q", point2="p", **axis)
    s.add_joint("k", "fixed", "B", "C", point1="q", point2="p")
    s.add_spring("sAB", "A", "p", "B", "q", stiffness=40.0, damping=2.5, free_length=0.7)
    s.add_spring("sC", "C", "q", "ground", "O", stiffness=25.0, damping=1.5)
    s.add_torque("tq", "A", "2*sin(10*t) + 1", reaction_body="C").axis = [0.6, 0.0, -0.8]
    s.add_force("f", "B", [0.1, 0.05, -0.2], ["1 + t", "-2*cos(t)", "0.5"])
    if "force" in ACTUATOR_KINDS[3][jtype]:
        s.add_actuator("af", "j", "force", "3 + t")
    if "torque" in ACTUATOR_KINDS[3][jtype]:
        s.add_actuator("at", "j", "torque", "-1.5 + t")
    return s


@pytest.mark.parametrize("form", ["ggl", "index1", "index3"])
@pytest.mark.parametrize("jtype", SPATIAL_TYPES)
def test_spatial_ida_jacobian_of_every_joint_type_and_force_element(jtype, form):
    """Every spatial joint type (one-body and two-body; motion rows with their work rate
    lambda (G v)), spring-dampers, a torque with reaction,
    a point force, actuators, gravity, with Baumgarte terms (index-1) and the GGL multipliers:
    the hand-coded IDA Jacobian against central differences of the residual at a random state
    (velocities, multipliers, y' random) and cj, dense and sparse, tolerance of check_ida_jacobian."""
    rng = np.random.default_rng(zlib.crc32(f"{jtype}/{form}".encode()))
    cs = compile_scene(_all_elements_scene(jtype, rng))
    sys = _core.DaeSystem(cs.model, FORMULATIONS[form], 2.0, 3.0)
    y, yp = 3.0 * rng.normal(size=sys.n), rng.normal(size=sys.n)
    y[:sys.nq] = constraints.displace(cs, cs.q0 + 0.05 * rng.normal(size=sys.nq), np.zeros(sys.nv))
    check_ida_jacobian(sys, 0.7, y, yp, 10.0 ** rng.uniform(0.0, 4.0))


@pytest.mark.parametrize("jtype", SPATIAL_TYPES)
def test_passage_monitor_minor_of_every_joint_type_is_the_constraint_jacobians(jtype):
    """The passage monitor evaluates its minor through the G-only row builder (joints/rows.hpp
    RowG, eval_joint_G), not the residual's eval_joints: at random states near the start of the
    all-elements scene, the minor's sign and log|det| equal numpy's slogdet of the same block of
    constraint_jacobian (the full rows) to rows x eps x cond (the LU's backward error). A wrong
    entry would move log|det| by O(1)."""
    import scipy.linalg as sl

    rng = np.random.default_rng(zlib.crc32(f"minor/{jtype}".encode()))
    cs = compile_scene(_all_elements_scene(jtype, rng))
    sys = _core.DaeSystem(cs.model)
    rows = list(range(sys.nc))
    for _ in range(3):
        q = constraints.displace(cs, cs.q0 + 0.05 * rng.normal(size=sys.nq), np.zeros(sys.nv))
        G = sys.constraint_jacobian(q)
        _, _, P = sl.qr(G, pivoting=True, mode="economic")
        cols = sorted(int(c) for c in P[:len(rows)])
        sys.set_minor(rows, cols)
        sign, logdet = sys.minor(q)
        block = G[np.ix_(rows, cols)]
        want_sign, want = np.linalg.slogdet(block)
        assert sign == want_sign != 0
        assert abs(logdet - want) <= len(rows) * np.finfo(float).eps * np.linalg.cond(block)


@pytest.mark.parametrize("form", ["ggl", "index1"])
def test_spatial_ida_jacobian_with_removed_rows_matches_finite_differences(form):
    """With a joint's rows taken out (their equations lambda = 0, mu = 0) the spatial Jacobian
    still matches central differences."""
    rng = np.random.default_rng(3)
    cs = compile_scene(_all_elements_scene("revolute", rng))
    sys = _core.DaeSystem(cs.model, FORMULATIONS[form], 2.0, 3.0, [1, 7])
    assert sys.removed_rows == [1, 7]
    y, yp = rng.normal(size=sys.n), rng.normal(size=sys.n)
    y[:sys.nq] = constraints.displace(cs, cs.q0, np.zeros(sys.nv))
    check_ida_jacobian(sys, 0.3, y, yp, 7.0)


@pytest.fixture(scope="module")
def oracle():
    return robot_oracle.solve([0.0] + ROBOT_TIMES)


@pytest.fixture(scope="module")
def robot_mbd():
    return tb.simulate("robot", method="mbd", rtol=1e-8, output_times=ROBOT_TIMES)


def _joint_coordinates(res):
    base, arm, wrist = (res.joint(n) for n in ("base", "arm", "wrist"))
    q = np.column_stack([base.coordinates[:, 0], base.coordinates[:, 1], arm.coordinates[:, 0],
                         arm.coordinates[:, 1], wrist.coordinates[:, 0]])
    qd = np.column_stack([base.coordinate_rates[:, 0], base.coordinate_rates[:, 1], arm.coordinate_rates[:, 0],
                          arm.coordinate_rates[:, 1], wrist.coordinate_rates[:, 0]])
    return q, qd


def test_robot_joint_coordinates_match_the_oracle(robot_mbd, oracle):
    """Z1, GA1, Y2, BE2, AL3 and their rates at 0.5, 1, 1.5, 2 s within 1e-6 (absolute, SI) of the
    minimal-coordinate oracle (scipy DOP853 at rtol 1e-12, restarted at the breakpoints)."""
    q, qd = _joint_coordinates(robot_mbd)
    assert np.allclose(robot_mbd.t, [0.0] + ROBOT_TIMES)
    np.testing.assert_allclose(q, oracle.q, rtol=0, atol=1e-6)
    np.testing.assert_allclose(qd, oracle.qd, rtol=0, atol=1e-6)
    assert robot_mbd.stats["breakpoints_reached"] == [0.5, 1.5]


def test_robot_motion_is_the_published_one():
    """Z1' is a trapezoid (about 1.44 m/s from 0.5 to 1.5 s, about 0 at 2 s), Z1 ends near 4.41 m
    (benchmark file), and the wrist point P moves along a nearly straight line: measured 2.9 cm at
    most from the chord of 3.77 m (the oracle gives 0.0288 m)."""
    res = tb.simulate("robot", rtol=1e-8)
    base = res.joint("base")
    z1d = base.coordinate_rates[:, 0]
    plateau = (res.t >= 0.5) & (res.t <= 1.5)
    assert np.all(np.abs(z1d[plateau] - 1.443) < 2e-3)
    assert abs(z1d[-1]) < 1e-3
    assert base.coordinates[-1, 0] == pytest.approx(4.4145, abs=1e-3)
    # P: body3's centre minus C along body3's y axis
    b3 = res.body("body3")
    R = np.array([quat_to_matrix(e) for e in b3.orientation])
    P = b3.position - 0.05 * R[:, :, 1]
    chord = P[-1] - P[0]
    u = chord / np.linalg.norm(chord)
    rel = P - P[0]
    dist = np.linalg.norm(rel - np.outer(rel @ u, u), axis=1)
    assert np.linalg.norm(chord) == pytest.approx(3.769, abs=2e-3)
    assert 0.02 < dist.max() < 0.035


def test_robot_total_base_load_is_a_free_body_balance(oracle):
    """The whole load of the ground on the robot through the base joint (constraint reaction plus
    actuators) equals sum_i m_i (a_i + g e_z) computed from the oracle's motion; the constraint
    reaction alone carries no force along z (cylindrical joint) and the actuator force is F1Z."""
    res = tb.simulate("robot", rtol=1e-9, output_times=ROBOT_TIMES)
    base = res.joint("base")
    np.testing.assert_allclose(base.total_force, oracle.ground_force, rtol=0, atol=1e-3)
    np.testing.assert_allclose(base.force[:, 2], 0.0, atol=1e-6)
    np.testing.assert_allclose(base.actuator_force[:, 2], oracle.actuators[:, 0], rtol=1e-12)


def test_robot_energy_balance():
    """Kinetic + potential - actuator work constant: the balance moves by less than 1e-7 of the
    potential-energy scale (about 1.1e4 J) at rtol 1e-8."""
    res = tb.simulate("robot", rtol=1e-8)
    b = res.energy.balance
    assert np.ptp(b) < 1e-7 * np.abs(res.energy.potential).max()


def _free_body(omega):
    s = tb.Scene("dzhanibekov", dimension=3, t_end=20.0)
    s.add_body("T", mass=1.0, inertia=[1.0, 2.0, 3.0], position=[0.0, 0.0, 0.0], angular_velocity=omega)
    return s


def test_free_body_spinning_about_the_intermediate_axis():
    """Dzhanibekov effect: a free body spinning nearly about its intermediate axis flips. Kinetic
    energy and the world angular momentum R J w are conserved (analytic); measured at rtol 1e-9:
    |H - H0| 3.2e-7 (8e-8 of |H| = 4), energy 6.9e-8 relative; asserted to 1e-6 and 1e-7. The spin
    about the intermediate axis reverses."""
    res = tb.simulate(_free_body([1e-3, 2.0, 1e-3]), rtol=1e-9, output_times=np.linspace(0, 20, 2001))
    b = res.body("T")
    R = np.array([quat_to_matrix(e) for e in b.orientation])
    H = np.einsum("nij,jk,nk->ni", R, np.diag([1.0, 2.0, 3.0]), b.angular_velocity)
    np.testing.assert_allclose(H, np.broadcast_to(H[0], H.shape), rtol=0, atol=1e-6 * np.linalg.norm(H[0]))
    E = res.energy.kinetic
    assert np.ptp(E) < 1e-7 * E[0]
    assert b.angular_velocity[:, 1].min() < -1.9  # the flip
    np.testing.assert_allclose(np.linalg.norm(b.orientation, axis=1), 1.0, atol=1e-10)


def _double_pendulum(dim: int) -> tb.Scene:
    """Two 1 m rods (1 kg, I = 1/12 kg m^2 about the axis) hanging from revolute joints, gravity
    along -y; the spatial twin has revolute axes along z."""
    s = tb.Scene(f"double-pendulum-{dim}d", dimension=dim, gravity=[0.0, -9.81] + [0.0] * (dim - 2), t_end=3.0)
    z = [0.0] * (dim - 2)
    s.add_ground_point("O", [0.0, 0.0] + z)
    th = 0.7
    c, sn = np.cos(th), np.sin(th)
    for k, (name, centre) in enumerate((("L1", [0.5 * c, 0.5 * sn]), ("L2", [1.5 * c, 1.5 * sn]))):
        kw = dict(mass=1.0, position=centre + z, points={"a": [-0.5, 0.0] + z, "b": [0.5, 0.0] + z})
        if dim == 3:
            s.add_body(name, inertia=[1e-3, 1.0 / 12, 1.0 / 12], orientation=[np.cos(th / 2), 0, 0, np.sin(th / 2)], **kw)
        else:
            s.add_body(name, inertia=1.0 / 12, angle=th, **kw)
    axis = {"axis": [0.0, 0.0, 1.0]} if dim == 3 else {}
    s.add_joint("pivot", "revolute", "ground", "L1", point1="O", point2="a", **axis)
    s.add_joint("knee", "revolute", "L1", "L2", point1="b", point2="a", **axis)
    return s


def test_spatial_double_pendulum_equals_its_planar_twin():
    """The same double pendulum as a planar scene and as a spatial one with z-axis revolutes solves
    the same equations, so the two converge to one motion as the tolerance tightens. Over 3 s of a
    chaotic system two integrations at rtol 1e-9 differ by about their own global errors (each
    estimated by a run at 1e-11: seen 2e-6 to 4e-6 in the knee angle, and a difference of 1.8e-6),
    which depend on the build's bits; a formulation error would not shrink with the tolerance.
    Asserted for positions, rates, the knee angle and its reaction: the difference at rtol 1e-11
    is below a tenth of the two runs' error estimates at 1e-9 (BDF's error scales with the
    tolerance: a factor 100 expected, seen 230 in the knee angle), and the motion stays in the plane."""
    times = np.linspace(0, 3, 31)
    runs = {(d, rtol): tb.simulate(_double_pendulum(d), rtol=rtol, output_times=times)
            for d in (2, 3) for rtol in (1e-9, 1e-11)}
    quantities = {f"{b} position": (lambda r, b=b: r.body(b).position[:, :2]) for b in ("L1", "L2")}
    quantities.update({f"{b} rate": (lambda r, b=b: r.body(b).angular_velocity.reshape(len(times), -1)[:, -1])
                       for b in ("L1", "L2")})
    quantities["knee angle"] = lambda r: r.joint("knee").coordinates[:, 0]
    quantities["knee force"] = lambda r: r.joint("knee").force[:, :2]
    for name, f in quantities.items():
        err9 = np.max(np.abs(f(runs[2, 1e-9]) - f(runs[2, 1e-11]))) + np.max(np.abs(f(runs[3, 1e-9]) - f(runs[3, 1e-11])))
        diff11 = np.max(np.abs(f(runs[3, 1e-11]) - f(runs[2, 1e-11])))
        assert diff11 < 0.1 * err9, (name, diff11, err9)
    for b in ("L1", "L2"):
        np.testing.assert_allclose(runs[3, 1e-9].body(b).position[:, 2], 0.0, atol=1e-9)