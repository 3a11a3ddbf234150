"""The core's Model builder (cpp/include/twinbody/model.hpp), which model.compile_scene calls one
element at a time: what it refuses, by the element's name, and the layout it computes."""
from __future__ import annotations

import pytest

import twinbody as tb
from twinbody import _core, model
from twinbody.model import compile_scene

REVOLUTE = _core.joint_types["revolute/2"][0]


def _pendulum() -> "_core.Model":
    m = _core.Model(2, [0.0, -9.81, 0.0])
    m.add_body("bob", False, 1.0, 0.1, [0.0] * 9)
    m.add_joint("hinge", REVOLUTE, -1, 0, [0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [])
    return m


def test_a_system_needs_a_finalized_model():
    m = _pendulum()
    for system in (_core.DaeSystem, _core.ExplicitSystem):
        with pytest.raises(ValueError, match=rf"{system.__name__}: call Model.finalize\(\) first"):
            system(m)
    m.finalize()
    assert _core.DaeSystem(m).nc == 2 and _core.ExplicitSystem(m).nq == 3
    m.add_body("second", False, 1.0, 0.1, [0.0] * 9)  # an element after finalize(): again
    with pytest.raises(ValueError, match="finalize"):
        _core.DaeSystem(m)


def test_the_builder_names_what_it_refuses():
    m = _pendulum()
    with pytest.raises(ValueError, match="joint 'rod': body index out of range"):
        m.add_joint("rod", REVOLUTE, 0, 1, [0.0] * 3, [0.0] * 3, [])
    with pytest.raises(ValueError, match="joint 'rod': unknown joint type id 999"):
        m.add_joint("rod", 999, -1, 0, [0.0] * 3, [0.0] * 3, [])
    with pytest.raises(ValueError, match="joint 'rod': at most 8 parameters"):
        m.add_joint("rod", REVOLUTE, -1, 0, [0.0] * 3, [0.0] * 3, [0.0] * 9)
    with pytest.raises(ValueError, match="actuator: joint index out of range"):
        m.add_actuator("act", 3, 0, -1)
    m.add_torque("tq", 0, -1, 5, [0.0, 0.0, 1.0])  # law 5 of none
    with pytest.raises(ValueError, match="time law index out of range"):
        m.finalize()
    with pytest.raises(ValueError, match="dimension must be 2 or 3"):
        _core.Model(4, [0.0, 0.0, 0.0])


def test_motions_come_after_the_joints():
    m = _pendulum()
    m.add_joint("drive", _core.joint_types["motion-rotation/2"][0], -1, 0, [0.0] * 3, [0.0, 1.0, 0.0], [-1, -1, -1])
    m.add_joint("late", REVOLUTE, -1, 0, [0.0] * 3, [0.0] * 3, [])
    with pytest.raises(ValueError, match="joint 'late' after a motion row: motions come after the joints"):
        m.finalize()


def test_the_layout_is_the_cores():
    """A compiled scene's body layout, joint and motion rows and initial state are where the core's
    Model::finalize puts them (the one place the layout is computed), with the sizes model.hpp
    body_size gives: planar rigid (x, y, angle) 3/3, spatial rigid (r, e) 7/6, a particle dim/dim."""
    assert _core.body_sizes == {"rigid/2": (3, 3), "rigid/3": (7, 6), "particle/2": (2, 2), "particle/3": (3, 3)}
    s = tb.Scene("mixed", gravity=[0.0, -9.81], t_end=1.0)
    s.add_ground_point("O", [0.0, 0.0])
    s.add_particle("P", mass=0.7, position=[1.0, -0.8], velocity=[0.3, 0.1])
    s.add_body("bar", mass=2.0, inertia=0.2, position=[0.5, 0.0], angle=0.25, velocity=[0.0, 0.5],
               angular_velocity=-1.5, points={"a": [-0.5, 0.0], "b": [0.5, 0.0]})
    s.add_revolute("pin", "ground", "O", "bar", "a")
    s.add_distance("rod", "bar", "b", "P", "centre")
    cs = compile_scene(s)
    assert cs.body_layout == [(0, 2, 0, 2), (2, 3, 2, 3)]
    assert cs.q0.tolist() == [1.0, -0.8, 0.5, 0.0, 0.25] and cs.v0.tolist() == [0.3, 0.1, 0.0, 0.5, -1.5]
    assert cs.joint_rows == [(0, 2), (2, 1)] and cs.model.nc == 3
    robot = compile_scene(tb.load_scene("robot"))  # spatial bodies
    assert [(b.iq, b.nq, b.iv, b.nv) for b in robot.model.bodies] == robot.body_layout
    assert [(7 * i, 7, 6 * i, 6) for i in range(len(robot.body_names))] == robot.body_layout
    crank = compile_scene(tb.load_scene("slider-crank"))  # a [[motion]]: its row after the joints'
    r0, n = crank.joint_rows[-1]
    assert crank.motion_rows == [("crank-speed", r0 + n)] and crank.model.nc == r0 + n + 1


def test_models_compare_by_every_number():
    """Model == Model: the same elements and numbers exactly (test_scene compares two compilations
    of one scene with it); any one number apart makes them differ."""
    a, b = _pendulum(), _pendulum()
    a.finalize(), b.finalize()
    assert a == b
    c = _core.Model(2, [0.0, -9.81, 0.0])
    c.add_body("bob", False, 1.0, 0.1, [0.0] * 9)
    c.add_joint("hinge", REVOLUTE, -1, 0, [0.0, 0.0, 0.0], [0.0, 1.0 + 2.0 ** -52, 0.0], [])
    c.finalize()
    assert a != c
    again = model._compile(tb.load_scene("robot"), startup_ramp=None, spring_ramp=None, ramp_shape="linear")
    assert again.model == compile_scene(tb.load_scene("robot")).model  # (compile_scene: cached, another object)
