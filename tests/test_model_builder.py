"""The core's Model builder (cpp/include/twinbody/model.hpp), which model.compile_scene calls one
element at a time: what it refuses, by the element's name, and the layout it computes."""
from __future__ import annotations

import numpy as np
import pytest

import twinbody as tb
from twinbody import _core
from twinbody.model import compile_scene

REVOLUTE = _core.joint_types["revolute/2"][0]


def _pendulum() -> "_core.Model":
    m = _core.Model(2, [0.0, -9.81, 0.0])
    m.add_body("bob", False, 1.0, 0.1, np.zeros((3, 3)))
    m.add_joint("hinge", REVOLUTE, -1, 0, [0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [])
    return m


def test_a_system_needs_a_finalized_model():
    m = _pendulum()
    for system in (_core.DaeSystem, _core.ExplicitSystem):
        with pytest.raises(ValueError, match=rf"{system.__name__}: call Model.finalize\(\) first"):
            system(m)
    m.finalize()
    assert _core.DaeSystem(m).nc == 2 and _core.ExplicitSystem(m).nq == 3
    m.add_body("second", False, 1.0, 0.1, np.zeros((3, 3)))  # an element after finalize(): again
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
