"""Particle bodies and distance joints on the MBD path: the IDA Jacobian of a planar and a spatial
scene with particles and distance joints against finite differences of the residual (dense and
sparse), the generic joint checks with particles attached, scene validation, and simple motions
with analytic answers."""
from __future__ import annotations

import numpy as np
import pytest

import twinbody as tb
from twinbody import _core
from twinbody.model import FORMULATIONS, compile_scene
from twinbody.solvers import constraints

from helpers import check_ida_jacobian


def _mixed_planar() -> tb.Scene:
    """A rigid bar hanging from the ground by a revolute joint, a particle on a distance joint
    (rod) from the bar's tip, a second particle on a rod from the first and a spring from the
    second particle to the ground: every planar element touching a particle at least once."""
    s = tb.Scene("mixed-planar", gravity=[0.0, -9.81], t_end=1.0)
    s.add_ground_point("O", [0.0, 0.0])
    s.add_ground_point("A", [2.0, -1.0])
    s.add_body("bar", mass=2.0, inertia=0.2, position=[0.5, 0.0], points={"a": [-0.5, 0.0], "b": [0.5, 0.0]})
    s.add_particle("P1", mass=0.7, position=[1.0, -0.8], velocity=[0.3, 0.1])
    s.add_particle("P2", mass=0.4, position=[1.6, -1.2])
    s.add_revolute("pin", "ground", "O", "bar", "a")
    s.add_distance("rod1", "bar", "b", "P1", "centre")
    s.add_distance("rod2", "P1", [0.0, 0.0], "P2", "centre", length=0.8)
    s.add_spring("spring", "P2", "centre", "ground", "A", stiffness=50.0, damping=0.7, free_length=0.5)
    s.add_force("push", "P2", "centre", ["0.5*sin(3*t)", 0.0])
    return s


def _mixed_spatial() -> tb.Scene:
    s = tb.Scene("mixed-spatial", dimension=3, gravity=[0.0, -9.81, 0.0], t_end=1.0)
    s.add_ground_point("O", [0.0, 0.0, 0.0])
    s.add_body("bar", mass=2.0, inertia=[0.01, 0.2, 0.2], position=[0.5, 0.0, 0.0],
               orientation=[0.9, 0.1, -0.2, 0.3 / 0.9 * 0.1], points={"b": [0.5, 0.0, 0.0], "a": [-0.5, 0.0, 0.0]})
    s.bodies[-1].orientation = list(np.array(s.bodies[-1].orientation) / np.linalg.norm(s.bodies[-1].orientation))
    s.add_particle("P1", mass=0.7, position=[1.0, -0.8, 0.3], velocity=[0.3, 0.1, -0.2])
    s.add_particle("P2", mass=0.4, position=[1.6, -1.2, 0.1])
    s.add_joint("ball", "spherical", "ground", "bar", point1="O", point2="a")
    s.add_distance("rod1", "bar", "b", "P1", "centre")
    s.add_joint("ball2", "spherical", "P1", "P2", point1="centre", point2="centre")
    s.add_spring("spring", "P2", "centre", "ground", "O", stiffness=50.0, damping=0.7, free_length=0.5)
    s.add_force("push", "P2", "centre", ["0.5*sin(3*t)", 0.0, 0.2])
    return s


def _fd_check(cs, form, rng):
    sys = _core.DaeSystem(cs.model, FORMULATIONS[form], 2.0, 3.0)
    n = sys.n
    y, yp = rng.normal(size=n), rng.normal(size=n)
    q = constraints.displace(cs, cs.q0 + 0.05 * rng.normal(size=len(cs.q0)), np.zeros(sys.nv))
    y[:sys.nq] = q
    check_ida_jacobian(sys, 0.7, y, yp, 13.7)


@pytest.mark.parametrize("form", ["ggl", "index1", "index3"])
@pytest.mark.parametrize("dim", [2, 3])
def test_ida_jacobian_with_particles_and_distance_joints_matches_finite_differences(dim, form):
    """The IDA Jacobian (planar: hand-coded revolute terms plus the distance joint's terms by
    forward AD; spatial: hand-coded, dae_spatial.cpp) against central differences of the residual
    at a random state and cj; the sparse data equal the dense matrix on the recorded pattern, which
    holds every non-zero."""
    cs = compile_scene(_mixed_planar() if dim == 2 else _mixed_spatial())
    _fd_check(cs, form, np.random.default_rng(11 + dim))


@pytest.mark.parametrize("form", ["ggl", "index1"])
def test_ida_jacobian_with_removed_rows_matches_finite_differences(form):
    """With rows taken out (their equations lambda = 0, mu = 0) the Jacobian still matches."""
    cs = compile_scene(_mixed_planar())
    sys = _core.DaeSystem(cs.model, FORMULATIONS[form], 2.0, 3.0, [1, 3])
    assert sys.removed_rows == [1, 3]
    rng = np.random.default_rng(5)
    n = sys.n
    y, yp = rng.normal(size=n), rng.normal(size=n)
    L = sys.layout
    r = np.zeros(n)
    sys.residual(0.3, y, yp, r)
    assert r[L["il"] + 1] == y[L["il"] + 1] and r[L["il"] + 3] == y[L["il"] + 3]
    check_ida_jacobian(sys, 0.3, y, yp, 7.0)


POINT_TYPES = [("revolute", 2), ("distance", 2), ("spherical", 3), ("distance", 3)]


@pytest.mark.parametrize("jtype,dim", POINT_TYPES)
@pytest.mark.parametrize("kinds", [("particle", "rigid"), ("rigid", "particle"), ("particle", "particle")])
def test_point_joints_on_particles_match_finite_differences(jtype, dim, kinds):
    """The generic checks (G v = dC/dt, gamma = -(dG/dt) v by central differences along the motion)
    for every joint type that may attach to a particle, with particles on either side: the
    dispatcher keeps only the columns a particle has."""
    rng = np.random.default_rng(hash((jtype, dim, kinds)) % 2 ** 32)
    s = tb.Scene("two", dimension=dim)
    for name, kind in zip("AB", kinds):
        if kind == "particle":
            s.add_particle(name, mass=1.0 + rng.random(), position=list(rng.normal(size=dim)))
        elif dim == 3:
            e = rng.normal(size=4)
            s.add_body(name, mass=1.3, inertia=[1.0, 1.5, 2.0], position=list(rng.normal(size=3)),
                       orientation=list(e / np.linalg.norm(e)), points={"p": list(rng.normal(size=3))})
        else:
            s.add_body(name, mass=1.3, inertia=0.3, position=list(rng.normal(size=2)), angle=float(rng.normal()),
                       points={"p": list(rng.normal(size=2))})
    pts = ["centre" if k == "particle" else "p" for k in kinds]
    s.add_joint("j", jtype, "A", "B", point1=pts[0], point2=pts[1])
    cs = compile_scene(s)
    sys = _core.DaeSystem(cs.model, 0, 0.0, 0.0)
    assert sys.nv == sum(dim if k == "particle" else (3 if dim == 2 else 6) for k in kinds)
    q = constraints.displace(cs, cs.q0, np.zeros(sys.nv))
    v = rng.normal(size=sys.nv)
    qd = sys.qdot(q, v)
    G = sys.constraint_jacobian(q)
    h = 1e-6
    Cdot = (sys.constraints(q + h * qd) - sys.constraints(q - h * qd)) / (2 * h)
    np.testing.assert_allclose(G @ v, Cdot, rtol=1e-7, atol=1e-8)
    Gdv = (sys.constraint_jacobian(q + h * qd) @ v - sys.constraint_jacobian(q - h * qd) @ v) / (2 * h)
    np.testing.assert_allclose(sys.gamma(q, v), -Gdv, rtol=1e-6, atol=1e-7)


def test_particle_scene_validation():
    """Particles take no inertia, angle, orientation or points; their only point is the centre;
    they take no axis joints, torques or actuators. Every problem is reported at once."""
    d = {"scene": {"name": "bad", "dimension": 3},
         "body": [{"name": "P", "kind": "particle", "mass": 1.0, "position": [0, 0, 0], "inertia": [1, 1, 1]},
                  {"name": "R", "mass": 1.0, "inertia": [1, 1, 1], "position": [1, 0, 0]}],
         "joint": [{"name": "h", "type": "revolute", "body1": "R", "body2": "P", "point1": [0, 0, 0],
                    "point2": "centre", "axis": [0, 0, 1]},
                   {"name": "s", "type": "spherical", "body1": "R", "body2": "P", "point1": [0, 0, 0],
                    "point2": [0.1, 0, 0]},
                   {"name": "d", "type": "distance", "body1": "R", "body2": "P", "point1": [0, 0, 0],
                    "point2": "centre", "length": -1.0}],
         "torque": [{"name": "t", "body": "P", "value": 1.0}]}
    with pytest.raises(tb.SceneError) as e:
        tb.Scene.from_dict(d)
    msg = str(e.value)
    assert "body[0].inertia" in msg and "has no inertia" in msg
    assert "joint[0].body2" in msg and "particles take distance or spherical joints" in msg
    assert "joint[1].point2" in msg and "its only point is its centre" in msg
    assert "joint[2].length" in msg
    assert "torque[0].body" in msg and "can rotate" in msg
    s = tb.Scene("ok")
    s.add_particle("P", mass=1.0, position=[1.0, 0.0])
    with pytest.raises(tb.SceneError, match="only point is its centre"):
        s.point("P", [0.1, 0.0])
    s.add_distance("rod", "ground", [1.0, 0.0], "P", "centre")
    with pytest.raises(tb.SceneError, match="coincide"):
        compile_scene(s)


def test_particle_scene_round_trips_through_toml():
    s = _mixed_planar()
    d = s.to_dict()
    assert d["body"][1] == {"name": "P1", "kind": "particle", "mass": 0.7, "position": [1.0, -0.8],
                            "velocity": [0.3, 0.1]}
    import tomllib

    assert tb.Scene.from_dict(tomllib.loads(s.to_toml())).to_dict() == d


def test_particle_on_a_rod_is_a_simple_pendulum_with_the_rod_force_as_multiplier():
    """A particle on a distance joint of length l = 0.5 m hanging at rest, given a horizontal speed
    u = 1 m/s at the bottom: it swings with the energy of a point pendulum (energy conserved to 1e-7
    relative at rtol 1e-9) and the multiplier is the rod tension, m (g cos th + l thd^2) from the
    free-body diagram along the rod, to 1e-5 N."""
    s = tb.Scene("p", gravity=[0.0, -9.81], t_end=2.0)
    s.add_particle("P", mass=0.3, position=[0.0, -0.5], velocity=[1.0, 0.0])
    s.add_distance("rod", "ground", [0.0, 0.0], "P", "centre")
    res = tb.simulate(s, rtol=1e-9, output_times=np.linspace(0, 2, 41))
    p, v = res.body("P").position, res.body("P").velocity
    assert res.body("P").angle is None and res.body("P").kind == "particle"
    np.testing.assert_allclose(np.linalg.norm(p, axis=1), 0.5, atol=1e-9)
    E = res.energy.total
    assert np.ptp(E) < 1e-7 * abs(E[0])
    cos_th = -p[:, 1] / 0.5
    thd2 = np.sum(v ** 2, axis=1) / 0.25
    tension = 0.3 * (9.81 * cos_th + 0.5 * thd2)
    np.testing.assert_allclose(res.joint("rod").multipliers[:, 0], tension, atol=1e-5)
    # reaction force of the ground on the particle: the tension pulling towards the pivot
    np.testing.assert_allclose(res.joint("rod").force, -tension[:, None] * p / 0.5, atol=1e-5)


def test_result_file_keeps_the_body_layout(tmp_path):
    res = tb.simulate(_mixed_planar(), rtol=1e-6, t_end=0.05, assembly="accept")
    res.save(tmp_path / "r.h5")
    back = tb.Result.load(tmp_path / "r.h5")
    assert back.body_layout == res.body_layout == [(0, 3, 0, 3), (3, 2, 3, 2), (5, 2, 5, 2)]
    np.testing.assert_array_equal(back.body("P2").position, res.body("P2").position)
    cols = res.columns()
    assert "P1.vy [m/s]" in cols and "P1.angle [rad]" not in cols
