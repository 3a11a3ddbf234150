"""Bugs the fuzzing of tests/test_fuzz.py found, pinned one by one (each was an exception other
than the package's own, or a run without an end)."""
from __future__ import annotations

import tomllib
from importlib import resources

import pytest

import twinbody as tb

DATA = (resources.files("twinbody.scenes") / "squeezer-testset.toml").read_text()


def _data():
    return tomllib.loads(DATA)


@pytest.mark.parametrize("where,value,path", [
    (("ground", "points"), 1.0, "ground.points"),           # was AttributeError: 'float' has no 'items'
    (("body", 2, "points"), 1.0, "body[2].points"),         # was TypeError: 'float' object is not iterable
    (("joint", 5, "type"), [], "joint[5].type"),            # was TypeError: unhashable type: 'list'
    (("torque", 0, "reaction_body"), [], "torque[0].reaction_body"),  # was TypeError: unhashable type
    (("scene", "gravity"), 1.0, "scene.gravity"),           # was TypeError: 'float' object is not iterable
    (("joint", 5, "0type"), "revolute", "joint[5].0type"),  # (with an unknown type) was TypeError in Joint()
])
def test_wrong_type_is_a_scene_error(where, value, path):
    d = _data()
    x = d
    for k in where[:-1]:
        x = x[k]
    x[where[-1]] = value
    if where[-1] == "0type":
        x["type"] = "hinge"
    with pytest.raises(tb.SceneError) as ei:
        tb.Scene.from_dict(d)
    assert path in ei.value.paths, ei.value.problems


def test_violent_scene_is_bounded_by_max_num_steps(time_limit):
    """A 5e4 N m torque on the squeezer's crank: legitimate, but IDA needs millions of steps for
    2 ms (minutes). max_num_steps (IDA steps between two outputs) turns that into a SolverError."""
    s = tb.load_scene("squeezer-testset")
    s.torques[0].value = "---(54355)"
    with time_limit(30), pytest.raises(tb.SolverError, match=r"flag -1: .*max_num_steps"):
        tb.simulate(s, t_end=2e-3, output_times=[0, 1e-3, 2e-3], max_num_steps=20000)
    with pytest.raises(tb.SolverError, match="max_num_steps must be a positive integer"):
        tb.simulate("squeezer-testset", t_end=1e-3, max_num_steps=0)


def test_point_at_1e300_is_an_assembly_error():
    """A body point at 1e300 m overflowed G M^-1 G^T: numpy's LinAlgError leaked from the
    projection onto the joints. Now an AssemblyError naming the joint."""
    s = tb.load_scene("squeezer-testset")
    s.bodies[6].points["A"][1] = 1e300
    with pytest.raises(tb.AssemblyError, match="cannot be assembled"):
        tb.simulate(s, t_end=2e-3)
