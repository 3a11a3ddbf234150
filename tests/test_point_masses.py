"""Scene conveniences: point masses fixed to a body point (merged by the parallel-axis rule, both
paths) and spatial angular velocities given in the world frame."""
from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

import twinbody as tb
from twinbody.model import compile_scene, quat_to_matrix

G = 9.81
M_BAR, L, M_TIP = 2.0, 1.0, 0.5


def _pendulum(theta0: float, *, merged_by_hand: bool = False) -> tb.Scene:
    """A bar pinned at its end 'a' to the ground, a point mass at its other end 'b', hanging at
    theta0 from the vertical. merged_by_hand: one body with the composite mass, centre and inertia."""
    s = tb.Scene("tip-pendulum", gravity=[0.0, -G], t_end=2.0, output_interval=1e-3)
    s.add_ground_point("O", [0.0, 0.0])
    ang = theta0 - math.pi / 2  # body x axis from the pivot towards the tip
    u = np.array([math.cos(ang), math.sin(ang)])
    if merged_by_hand:
        M = M_BAR + M_TIP
        c = M_TIP * 0.5 * L / M  # from the bar's centre towards the tip
        inertia = M_BAR * L * L / 12 + M_BAR * c * c + M_TIP * (0.5 * L - c) ** 2
        s.add_body("bar", mass=M, inertia=inertia, position=list((0.5 * L + c) * u), angle=ang,
                   points={"a": [-0.5 * L - c, 0.0], "b": [0.5 * L - c, 0.0]})
    else:
        s.add_body("bar", mass=M_BAR, inertia=M_BAR * L * L / 12, position=list(0.5 * L * u), angle=ang,
                   points={"a": [-0.5 * L, 0.0], "b": [0.5 * L, 0.0]}, point_masses=[{"point": "b", "mass": M_TIP}])
    s.add_revolute("pin", "ground", "O", "bar", "a")
    return s


def test_point_mass_is_merged_by_the_parallel_axis_rule():
    """The compiled body: mass 2.5 kg, centre 0.1 m towards the tip, inertia about it
    2/12 + 2 (0.1)^2 + 0.5 (0.4)^2 = 0.27667 kg m^2 (hand computation), the same numbers as the
    body merged by hand; the reported position at t = 0 is that centre; the points stay put."""
    a, b = compile_scene(_pendulum(0.3)), compile_scene(_pendulum(0.3, merged_by_hand=True))
    ba, bb = a.model.bodies[0], b.model.bodies[0]
    assert ba.mass == pytest.approx(2.5, rel=1e-15)
    assert ba.inertia == pytest.approx(2 / 12 + 2 * 0.01 + 0.5 * 0.16, rel=1e-14)
    assert ba.inertia == pytest.approx(bb.inertia, rel=1e-14)
    assert np.allclose(a.q0, b.q0, rtol=0, atol=1e-15)
    assert np.allclose(a.model.joints[0].s, b.model.joints[0].s, rtol=0, atol=1e-15)
    assert a.scene.bodies[0].point_masses  # the Result keeps the scene as written


@pytest.mark.parametrize("method", ["mbd", "fe"])
def test_pendulum_with_a_tip_mass_swings_at_the_compound_frequency(method):
    """Small oscillations (0.01 rad) of the bar with its tip mass: omega^2 = g (m L/2 + m_tip L) /
    (m L^2/3 + m_tip L^2) (compound pendulum about the pin): 4.2 s^-1 ... the period from the zero
    crossings of the angle to 1e-4 (small-angle correction theta0^2/16 = 6e-6; FE: the penalty
    compliance moves it by (omega / omega_penalty)^2, below 1e-8 at dt = 1e-4)."""
    omega = math.sqrt(G * (M_BAR * L / 2 + M_TIP * L) / (M_BAR * L * L / 3 + M_TIP * L * L))
    kw = dict(dt=1e-4) if method == "fe" else dict(rtol=1e-8)
    r = tb.simulate(_pendulum(0.01), method=method, **kw)
    th = r.body("bar").angle + math.pi / 2
    i = np.flatnonzero(np.sign(th[1:]) != np.sign(th[:-1]))
    tz = r.t[i] - th[i] * (r.t[i + 1] - r.t[i]) / (th[i + 1] - th[i])
    period = 2 * np.mean(np.diff(tz))
    assert period == pytest.approx(2 * math.pi / omega, rel=1e-4)
    same = tb.simulate(_pendulum(0.01, merged_by_hand=True), method=method, **kw)
    # the same model up to the rounding of its numbers: FE (fixed steps) to rounding; MBD's adaptive
    # steps may differ, so to its integration accuracy (100 rtol x the 1 m length)
    assert np.max(np.abs(same.q - r.q)) < (1e-9 if method == "fe" else 100 * kw["rtol"])


def _spinner(frame: str, w) -> tb.Scene:
    """A free spatial box (no gravity) turned by a quaternion, with two point masses off its axes."""
    s = tb.Scene("spinner", dimension=3, gravity=[0.0, 0.0, 0.0], t_end=0.5, output_interval=0.01)
    s.add_body("box", mass=1.0, inertia=[0.1, 0.2, 0.25], position=[0.0, 0.0, 0.0],
               orientation=(np.array([0.9, 0.1, -0.3, 0.2]) / np.linalg.norm([0.9, 0.1, -0.3, 0.2])).tolist(),
               angular_velocity=[float(x) for x in w], angular_velocity_frame=frame,
               points={"p": [0.3, 0.1, 0.0]},
               point_masses=[{"point": "p", "mass": 0.4}, {"point": [0.0, -0.2, 0.25], "mass": 0.3}])
    return s


@pytest.mark.parametrize("method", ["mbd", "fe"])
def test_world_frame_angular_velocity_and_angular_momentum(method):
    """Given in the world frame, the angular velocity is R^T w_W in the body frame at t = 0; the
    free body's world angular momentum R J' w_B (J' the composite inertia about the composite
    centre) equals J'_W w_W at t = 0 and is conserved (to 1e-7 relative: MBD at rtol 1e-10; the FE
    path's NO_SQUISH rotation keeps it to rounding); the composite centre, which the given velocity
    (zero) does not hold still, moves at the constant w_W x R c (no forces)."""
    w_world = np.array([1.0, -2.0, 0.5])
    s = _spinner("world", w_world)
    cs = compile_scene(s)
    R = quat_to_matrix(s.bodies[0].orientation)
    J = np.asarray(cs.model.bodies[0].inertia3)
    assert np.allclose(cs.v0[3:], R.T @ w_world, atol=1e-15)
    H0 = R @ J @ R.T @ w_world
    kw = dict(dt=1e-4) if method == "fe" else dict(rtol=1e-10)
    r = tb.simulate(s, method=method, **kw)
    b = r.body("box")
    assert np.allclose(b.angular_velocity[0], R.T @ w_world, atol=1e-12)
    for k in range(len(r.t)):
        Rk = quat_to_matrix(b.orientation[k])
        assert np.allclose(Rk @ J @ b.angular_velocity[k], H0, rtol=0, atol=1e-7 * np.linalg.norm(H0))
    Rc = cs.q0[:3] - np.asarray(s.bodies[0].position)
    assert np.linalg.norm(Rc) > 0.05
    assert np.allclose(b.position, b.position[0] + np.outer(r.t, np.cross(w_world, Rc)), rtol=0, atol=1e-9)
    body = _spinner("body", R.T @ w_world)  # the same motion given in the body frame
    assert np.allclose(tb.simulate(body, method=method, **kw).q, r.q, rtol=0, atol=1e-12)


def test_round_trip_and_validation():
    s = _spinner("world", [1.0, 0.0, 0.0])
    back = tb.Scene.from_dict(tomllib.loads(s.to_toml()))
    assert back.to_toml() == s.to_toml() and back.bodies[0].point_masses == s.bodies[0].point_masses
    d = tomllib.loads(s.to_toml())
    d["body"][0]["point_masses"] = [{"point": "nowhere", "mass": -1.0}, {"mass": 1.0}]
    d["body"][0]["angular_velocity_frame"] = "lab"
    with pytest.raises(tb.SceneError) as ei:
        tb.Scene.from_dict(d)
    msg = str(ei.value)
    for part in ("body[0].point_masses[0].point", "no such point", "body[0].point_masses[0].mass",
                 "positive number of kg", "body[0].point_masses[1]", "point", "angular_velocity_frame", "'lab'"):
        assert part in msg, part
    p = tb.Scene("p", t_end=1.0)
    p.add_particle("P", mass=1.0, position=[0.0, 0.0])
    p.bodies[0].point_masses = [{"point": "centre", "mass": 1.0}]
    with pytest.raises(tb.SceneError, match="particle 'P' has no extent"):
        p.validate()
    planar = _pendulum(0.1)
    planar.bodies[0].angular_velocity_frame = "world"
    with pytest.raises(tb.SceneError, match="angular_velocity_frame"):
        planar.validate()
