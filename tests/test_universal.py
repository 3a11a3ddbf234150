"""The spatial universal (Cardan) joint (joints/universal.hpp) against closed forms: a Cardan shaft
pair driven at constant speed (the output angle tan(phi2) = tan(phi1) / cos(beta), the two Cardan
angles from the shafts' angles), a motion drive on its first Cardan angle (the prescribed angle
held, the drive's work in the energy balance) and its reaction on a body hanging at rest. The
generic checks (rows, Jacobian, gamma, FE fast kernel against the generic rows) run over the
joint list in test_spatial_mbd.py and test_fe_spatial.py."""
from __future__ import annotations

import numpy as np
import pytest

import twinbody as tb

BETA = np.radians(30.0)  # the bend between the shafts
OMEGA = 2 * np.pi        # input speed, rad/s
S2 = np.array([np.cos(BETA), np.sin(BETA), 0.0])  # the output shaft's axis


def _shafts() -> tb.Scene:
    """Input shaft along x on a revolute at its centre (-0.5, 0, 0), output shaft along S2 on a
    revolute at its centre 0.5 S2, joined at the origin by a universal joint whose arm a (on the
    input shaft) is y and arm b (on the output shaft) z at t = 0; the input turned at OMEGA by a
    motion. No gravity. (Both shafts' revolutes hold their ends at the origin: three of the
    universal joint's rows are redundant, removed on the MBD path.)"""
    s = tb.Scene("cardan", dimension=3, gravity=[0.0, 0.0, 0.0], t_end=1.0)
    s.add_ground_point("O1", [-0.5, 0.0, 0.0])
    s.add_ground_point("O2", list(0.5 * S2))
    inertia = [0.02, 0.1, 0.1]
    s.add_body("in", mass=1.0, inertia=inertia, position=[-0.5, 0.0, 0.0], points={"c": [0, 0, 0], "end": [0.5, 0, 0]})
    half = [np.cos(BETA / 2), 0.0, 0.0, np.sin(BETA / 2)]  # body x along S2
    s.add_body("out", mass=1.0, inertia=inertia, position=list(0.5 * S2), orientation=half,
               points={"c": [0, 0, 0], "end": [-0.5, 0, 0]})
    s.add_joint("input", "revolute", "ground", "in", point1="O1", point2="c", axis=[1.0, 0.0, 0.0])
    s.add_joint("output", "revolute", "ground", "out", point1="O2", point2="c", axis=list(S2))
    s.add_joint("cardan", "universal", "in", "out", point1="end", point2="end", axis=[0.0, 1.0, 0.0],
                axis2=[0.0, 0.0, 1.0])
    s.add_motion("drive", "input", f"{OMEGA!r}*t")
    return s


def _rot(axis, phi):
    """Rodrigues: the rotation by phi about the unit vector axis."""
    k = np.asarray(axis, float)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(phi) * K + (1 - np.cos(phi)) * K @ K


def _closed_form(t):
    """The input angle phi1 = OMEGA t, the output angle from a(phi1) . b(phi2) = 0 with a = Rx(phi1) y,
    b = R_S2(phi2) z: tan(phi2) = tan(phi1) / cos(BETA) (on phi1's branch), and the Cardan angles:
    the cross about a from the input's z to b, the output about b from a to R_S2(phi2) y."""
    phi1 = OMEGA * t
    phi2 = np.unwrap(np.arctan2(np.sin(phi1), np.cos(phi1) * np.cos(BETA)))
    alpha, beta = [], []
    for p1, p2 in zip(phi1, phi2):
        R1, R2 = _rot([1, 0, 0], p1), _rot(S2, p2)
        a, z1, b, e = R1 @ [0, 1, 0], R1 @ [0, 0, 1], R2 @ [0, 0, 1], R2 @ [0, 1, 0]
        alpha.append(np.arctan2(a @ np.cross(z1, b), z1 @ b))
        beta.append(np.arctan2(b @ np.cross(a, e), a @ e))
    return phi1, phi2, np.array(alpha), np.array(beta)


T = np.linspace(0.0, 1.0, 41)


@pytest.fixture(scope="module")
def shafts_mbd():
    return tb.simulate(_shafts(), rtol=1e-10, output_times=T)


def test_cardan_shafts_output_angle_and_cardan_angles_mbd(shafts_mbd):
    """MBD (rtol 1e-10): the output shaft's angle is the closed form's over one input revolution
    (the mechanism has no free coordinate: its angles are the constraints' solution, held to the
    Newton tolerance, ~rtol x the scale of the angles), and the joint's two Cardan angles are the
    cross's (universal.hpp) from the same closed form."""
    r = shafts_mbd
    phi1, phi2, alpha, beta = _closed_form(T)
    out = r.joint("output").coordinates[:, 0]
    assert np.max(np.abs(r.joint("input").coordinates[:, 0] - phi1)) < 1e-8
    assert np.max(np.abs((out - out[0]) - phi2)) < 1e-8
    c = r.joint("cardan").coordinates
    assert c.shape == (len(T), 2)
    assert np.max(np.abs(c[:, 0] - alpha)) < 1e-8
    assert np.max(np.abs(c[:, 1] - beta)) < 1e-8
    # the output speed, d/dt of the closed form: phi2' = OMEGA cos(BETA) / (1 - sin^2(BETA) cos^2(phi1))
    rate = OMEGA * np.cos(BETA) / (1 - np.sin(BETA) ** 2 * np.cos(phi1) ** 2)
    assert np.max(np.abs(r.joint("output").coordinate_rates[:, 0] - rate)) < 1e-7


def test_cardan_shafts_fe_against_the_closed_form():
    """FE, 0.25 s (a quarter revolution) at dt = 2e-5 and 1e-5: the output angle and both Cardan
    angles converge to the closed form at second order (the penalties are planned from dt, so their
    deflections, the input motion's among them, are O(dt^2) like the scheme's error): the error
    falls 4x per halving (measured 1.23e-8 -> 3.08e-9 rad on the output), held to 3 .. 5x, and
    stays below 1e-7 rad."""
    s = _shafts()
    Tq = np.linspace(0.0, 0.25, 11)
    _, phi2, alpha, beta = _closed_form(Tq)
    errs = []
    for dt in (2e-5, 1e-5):
        r = tb.simulate(s, method="fe", dt=dt, t_end=0.25, output_times=Tq)
        out, c = r.joint("output").coordinates[:, 0], r.joint("cardan").coordinates
        errs.append([np.max(np.abs((out - out[0]) - phi2)), np.max(np.abs(c[:, 0] - alpha)),
                     np.max(np.abs(c[:, 1] - beta))])
    errs = np.array(errs)
    assert np.all(errs < 1e-7), errs
    ratio = errs[0] / errs[1]
    assert np.all((ratio > 3) & (ratio < 5)), ratio


def _hanging(motion: str | None, coordinate: str = "rotation") -> tb.Scene:
    """A rod (1 kg, centre 0.5 m below the joint) hung from the ground by a universal joint, arm a
    along x (the ground's), arm b along y (the rod's); gravity -z; a motion on the first Cardan
    angle (the rod about x) where given, the rod then started on it and swinging about y; or on
    the second (``coordinate="rotation2"``: the rod about its y), the rod then swinging about x."""
    s = tb.Scene("hung", dimension=3, gravity=[0.0, 0.0, -9.81], t_end=1.0)
    s.add_ground_point("O", [0.0, 0.0, 0.0])
    # the law's rate 0.6 rad/s at t = 0 about x (first angle) or y (second)
    w = [0.0, 0.0, 0.0] if motion is None else [0.6, 1.5, 0.0] if coordinate == "rotation" else [1.5, 0.6, 0.0]
    s.add_body("rod", mass=1.0, inertia=[0.09, 0.09, 0.01], position=[0.0, 0.0, -0.5], angular_velocity=w,
               velocity=list(np.cross(w, [0.0, 0.0, -0.5])), points={"top": [0.0, 0.0, 0.5]})
    s.add_joint("u", "universal", "ground", "rod", point1="O", point2="top", axis=[1.0, 0.0, 0.0],
                axis2=[0.0, 1.0, 0.0])
    if motion is not None:
        s.add_motion("m", "u", motion, coordinate=coordinate)
    return s


@pytest.mark.parametrize("coordinate", ["rotation", "rotation2"])
@pytest.mark.parametrize("method", ["mbd", "fe"])
def test_motion_on_a_cardan_angle(method, coordinate):
    """A [[motion]] on either of the universal joint's Cardan angles ("rotation": the cross about
    arm a, motion.hpp's spatial rotation row; "rotation2": body 1 about arm b, its own row type):
    the angle follows the law (MBD: to the Newton tolerance, ~rtol; FE:
    to the penalty deflections, the motion row's like the joint's rows' set by the one kp planned
    from dt: held to 10 x the joint's largest), and the energy balance, with the motion's work,
    stays constant (MBD: to 1e-7 of the energies' scale at rtol 1e-10; FE: to the scheme's bounded
    O(dt^2) error, (omega dt)^2 = 2e-9 for the pendulum's 4.4 rad/s, and the penalty modes' share
    of their tiny energy: held to 1e-6 of the scale)."""
    law = "0.3*sin(2*t)"
    s = _hanging(law, coordinate)
    T = np.linspace(0.0, 1.0, 21)
    opts = {"rtol": 1e-10} if method == "mbd" else {"dt": 1e-5}
    r = tb.simulate(s, method, output_times=T, **opts)
    c = r.joint("u").coordinates
    target = 0.3 * np.sin(2 * T)
    bound = 1e-8 if method == "mbd" else 10 * max(float(np.max(r.joint("u").violation)), 1e-12)
    assert np.max(np.abs(c[:, 0 if coordinate == "rotation" else 1] - target)) < bound
    scale = np.max(np.abs(r.energy.kinetic)) + np.max(np.abs(r.energy.potential))
    assert np.ptp(r.energy.balance) < (1e-7 if method == "mbd" else 1e-6) * scale
    assert np.max(np.abs(r.energy.work)) > 1e-3 * scale  # the motion does work: the balance counts it


@pytest.mark.parametrize("method", ["mbd", "fe"])
def test_reaction_of_a_body_hanging_at_rest(method):
    """At rest the joint carries the rod's weight: the ground's force on the rod is +m g up, with no
    moment about the joint point (the rod's centre is below it), both paths (FE started in
    equilibrium: the penalty offsets carry the MBD reactions, so the rod stays at rest)."""
    s = _hanging(None)
    T = np.linspace(0.0, 0.1, 3)
    opts = {"rtol": 1e-10} if method == "mbd" else {"dt": 1e-4, "equilibrium_start": True}
    r = tb.simulate(s, method, t_end=0.1, output_times=T, **opts)
    F, M = r.joint("u").force, r.joint("u").torque
    np.testing.assert_allclose(F, np.tile([0.0, 0.0, 9.81], (len(T), 1)), atol=1e-6 * 9.81)
    np.testing.assert_allclose(M, 0.0, atol=1e-6 * 9.81 * 0.5)


@pytest.mark.parametrize("axis2,message", [(None, "needs axis2"), ([0.0, 0.5, 1.0], "must be a unit vector"),
                                           ([0.6, 0.8, 0.0], "is not perpendicular to its axis")])
def test_bad_second_axis_is_named(axis2, message):
    """A universal joint without axis2, with one that is not a unit vector or not perpendicular to
    the axis: a SceneError naming joint 'u'.axis2 and what to give."""
    s = _hanging(None)
    s.joints[0].axis2 = axis2
    with pytest.raises(tb.SceneError, match=message) as e:
        tb.simulate(s, t_end=0.01)
    assert "axis2" in str(e.value) and "'u'" in str(e.value)
