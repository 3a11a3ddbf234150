"""Every scene validation rule, one case each: a valid built-in scene with one field broken gives
exactly one problem, at the right key path, naming the value and what is allowed. Then all of them
at once in one file: one SceneError listing every problem with its line."""
from __future__ import annotations

import math
import tomllib
from importlib import resources

import pytest

import twinbody as tb
from twinbody.scenes.toml import _dump_toml, key_lines

NAN, INF = math.nan, math.inf


def _data(name: str) -> dict:
    return tomllib.loads((resources.files("twinbody.scenes") / f"{name}.toml").read_text())


def _set(path, value):
    """A mutation: d[path] = value (path as a tuple of keys and indices)."""
    def f(d):
        x = d
        for k in path[:-1]:
            x = x[k]
        x[path[-1]] = value
    return f


def _drop(path):
    def f(d):
        x = d
        for k in path[:-1]:
            x = x[k]
        del x[path[-1]]
    return f


def _add(section, item):
    def f(d):
        d.setdefault(section, []).append(item)
    return f


P, S, R = "squeezer-testset", "robot", "pendulum"   # planar, spatial, particle scenes
# (rule, scene, mutation, key path of the one problem, a fragment of its message)
RULES = [
    # structure
    ("unknown section", P, _set(("motors",), [{}]), "motors", "unknown section"),
    ("unknown key", P, _set(("body", 1, "colour"), "red"), "body[1].colour", "unknown key; allowed"),
    ("missing required key", P, _drop(("body", 2, "mass")), "body[2].mass", "missing (required)"),
    ("section must be an array of tables", P, _set(("spring",), {"name": "s"}), "spring", "array of tables"),
    ("scene must be a table", P, _set(("scene",), 3), "scene", "must be a table"),
    ("ground must be a table", P, _set(("ground",), 3), "ground", "must be a table"),
    # scene header
    ("dimension 2 or 3", P, _set(("scene", "dimension"), 4), "scene.dimension", "must be 2 (planar) or 3"),
    ("t_end positive", P, _set(("scene", "t_end"), -1.0), "scene.t_end", "positive number of seconds"),
    ("t_end finite", P, _set(("scene", "t_end"), INF), "scene.t_end", "positive number of seconds"),
    ("gravity finite vector", P, _set(("scene", "gravity"), [0.0, NAN]), "scene.gravity", "2 finite numbers"),
    ("gravity length", P, _set(("scene", "gravity"), [0.0, -9.81, 0.0]), "scene.gravity", "2 finite numbers"),
    ("output_interval positive", P, _set(("scene", "output_interval"), 0.0), "scene.output_interval", "positive"),
    ("output_interval <= t_end", P, _set(("scene", "output_interval"), 1.0), "scene.output_interval",
     "at most t_end"),
    ("scene name a string", P, _set(("scene", "name"), 5), "scene.name", "non-empty string"),
    ("description a string", P, _set(("scene", "description"), 5), "scene.description", "must be a string"),
    ("ground point finite", P, _set(("ground", "points", "A"), [INF, 0.0]), "ground.points.A", "finite numbers"),
    # bodies
    ("mass positive", P, _set(("body", 0, "mass"), 0.0), "body[0].mass", "positive number of kg"),
    ("mass finite", P, _set(("body", 0, "mass"), NAN), "body[0].mass", "positive number of kg"),
    ("mass a number", P, _set(("body", 0, "mass"), "1 kg"), "body[0].mass", "positive number of kg"),
    ("planar inertia positive", P, _set(("body", 1, "inertia"), -1e-6), "body[1].inertia", "positive number of kg m^2"),
    ("angle finite", P, _set(("body", 1, "angle"), INF), "body[1].angle", "finite number of radians"),
    ("angular velocity finite", P, _set(("body", 1, "angular_velocity"), NAN), "body[1].angular_velocity",
     "finite number of rad/s"),
    ("position vector", P, _set(("body", 1, "position"), [0.0]), "body[1].position", "2 finite numbers"),
    ("velocity vector", P, _set(("body", 1, "velocity"), [0.0, NAN]), "body[1].velocity", "2 finite numbers"),
    ("body point vector", P, _set(("body", 1, "points", "E"), [0.0, "x"]), "body[1].points.E", "2 finite numbers"),
    ("body kind", P, _set(("body", 1, "kind"), "soft"), "body[1].kind", "must be one of ['rigid', 'particle']"),
    ("body name a non-empty string", P, _set(("body", 1, "name"), ""), "body[1].name", "non-empty string"),
    ("name without outer spaces", P, _set(("body", 1, "name"), "K2 "), "body[1].name", "spaces"),
    ("body names unique", P, _set(("body", 1, "name"), "K1"), "body[1].name", "duplicate body name 'K1'"),
    ("ground is reserved", P, _set(("body", 1, "name"), "ground"), "body[1].name", "reserved for the ground"),
    ("spatial inertia shape", S, _set(("body", 0, "inertia"), [1.0, 2.0]), "body[0].inertia", "[Ixx, Iyy, Izz]"),
    ("spatial inertia symmetric", S, _set(("body", 0, "inertia"), [[2, 0.1, 0], [0, 2, 0], [0, 0, 2]]),
     "body[0].inertia", "must be symmetric"),
    ("spatial inertia positive definite", S, _set(("body", 0, "inertia"), [1.0, 1.0, -1.0]), "body[0].inertia",
     "positive definite"),
    ("spatial inertia triangle inequality", S, _set(("body", 0, "inertia"), [1.0, 1.0, 3.0]), "body[0].inertia",
     "triangle inequality"),
    ("orientation a unit quaternion", S, _set(("body", 0, "orientation"), [1.0, 0.1, 0.0, 0.0]),
     "body[0].orientation", "unit quaternion"),
    ("spatial angular velocity vector", S, _set(("body", 0, "angular_velocity"), [0.0, 0.0]),
     "body[0].angular_velocity", "3 finite numbers"),
    ("particle has no inertia", R, _set(("body", 0, "inertia"), 1.0), "body[0].inertia", "particle"),
    ("particle has no points", R, _set(("body", 0, "points"), {"a": [1.0, 0.0]}), "body[0].points", "particle"),
    ("particle point is its centre", R, _set(("joint", 0, "point2"), [0.1, 0.0]), "joint[0].point2", "no extent"),
    # joints
    ("joint type known", P, _set(("joint", 3, "type"), "hinge"), "joint[3].type", "unknown joint type"),
    ("joint body resolvable", P, _set(("joint", 0, "body2"), "K9"), "joint[0].body2", "no such body"),
    ("joint point resolvable", P, _set(("joint", 1, "point1"), "Z"), "joint[1].point1", "no such point"),
    ("joint point vector", P, _set(("joint", 1, "point1"), [0.0, 0.0, 0.0]), "joint[1].point1", "2 finite numbers"),
    ("joint bodies differ", P, _set(("joint", 1, "body2"), "K1"), "joint[1].body2", "two different bodies"),
    ("joint names unique", P, _set(("joint", 1, "name"), "O"), "joint[1].name", "duplicate joint name 'O'"),
    ("joint reference a string", P, _set(("joint", 1, "body1"), 3), "joint[1].body1", "must be a string"),
    ("particle takes point joints only", R, _set(("joint", 0, "type"), "revolute"), None, None),  # allowed: planar
    ("axis joint needs one axis", S, _drop(("joint", 0, "axis")), "joint[0].axis", "exactly one of axis"),
    ("joint axis unit", S, _set(("joint", 0, "axis"), [0.0, 0.0, 2.0]), "joint[0].axis", "unit vector"),
    ("joint axis finite", S, _set(("joint", 1, "axis1"), [0.0, NAN, 1.0]), "joint[1].axis1", "3 finite numbers"),
    ("distance length positive", R, _set(("joint", 0, "length"), 0.0), "joint[0].length", "positive number of m"),
    # springs
    ("spring stiffness >= 0", P, _set(("spring", 0, "stiffness"), -1.0), "spring[0].stiffness", ">= 0 N/m"),
    ("spring damping >= 0", P, _set(("spring", 0, "damping"), NAN), "spring[0].damping", ">= 0 N s/m"),
    ("spring free length >= 0", P, _set(("spring", 0, "free_length"), -0.1), "spring[0].free_length", ">= 0 m"),
    ("spring ends distinct", P, lambda d: d["spring"][0].update(body2="K3", point2="D"), "spring[0].point2",
     "to itself"),
    ("spring body resolvable", P, _set(("spring", 0, "body1"), "K8"), "spring[0].body1", "no such body"),
    # drives
    ("torque body resolvable", P, _set(("torque", 0, "body"), "crank"), "torque[0].body", "no such body"),
    ("torque reaction body differs", P, _set(("torque", 0, "reaction_body"), "K1"), "torque[0].reaction_body",
     "must differ"),
    ("torque law parses", P, _set(("torque", 0, "value"), "0.033*("), "torque[0].value", "bad expression"),
    ("torque law names known", P, _set(("torque", 0, "value"), "foo(t)"), "torque[0].value", "unknown name 'foo'"),
    ("torque law finite", P, _set(("torque", 0, "value"), NAN), "torque[0].value", "finite"),
    ("piecewise times increasing", P, _set(("torque", 0, "value"), {"table": {"t": [0.0, 0.5, 0.2], "value": [1.0, 0.0, 1.0]}}),
     "torque[0].value", "increasing"),
    ("drive names unique", P, _add("force", {"name": "drive", "body": "K1", "point": "O", "value": [0.0, 0.0]}),
     "force[0].name", "duplicate drive name 'drive'"),
    ("force components", P, _add("force", {"name": "f", "body": "K1", "point": "O", "value": [0.0]}),
     "force[0].value", "list of 2 time laws"),
    ("particle takes no torque", R, _add("torque", {"name": "t", "body": "P1", "value": 1.0}), "torque[0].body",
     "particle"),
    ("actuator joint resolvable", S, _set(("actuator", 0, "joint"), "elbow"), "actuator[0].joint", "no such joint"),
    ("actuator kind", S, _set(("actuator", 0, "kind"), "push"), "actuator[0].kind", "'force' (along the joint axis)"),
    ("actuator kind fits the joint", S, _set(("actuator", 3, "kind"), "force"), "actuator[3].kind",
     "takes torque actuators"),
    ("torque axis unit", S, _add("torque", {"name": "tq", "body": "body1", "value": 1.0, "axis": [0.0, 0.0, 3.0]}),
     "torque[0].axis", "unit vector"),
]
RULES = [r for r in RULES if r[3] is not None]


@pytest.mark.parametrize("rule,scene,mutate,path,fragment", RULES, ids=[r[0] for r in RULES])
def test_rule(rule, scene, mutate, path, fragment):
    d = _data(scene)
    mutate(d)
    with pytest.raises(tb.SceneError) as ei:
        tb.Scene.from_dict(d, file="bad.toml")
    e = ei.value
    # the rule's problem comes first; a broken name or table may leave references to it dangling,
    # and those are reported too (and only those)
    assert e.paths[0] == path, e.problems
    assert fragment in e.problems[0], e.problems[0]
    assert all("no such" in q or "missing (required)" in q for q in e.problems[1:]), e.problems
    assert str(e).startswith(f"{len(e.problems)} problem(s) in scene bad.toml:")


ONE_FILE = ["mass positive", "planar inertia positive", "angle finite", "velocity vector", "joint type known",
            "joint point resolvable", "spring stiffness >= 0", "spring free length >= 0", "torque law parses",
            "t_end positive", "gravity finite vector", "unknown key"]


def test_many_rules_in_one_file(tmp_path):
    """Twelve rules broken at once in a file: one error lists every one, each with the line of its
    key in the file (or of its table, for a key that is missing)."""
    d = _data(P)
    rules = {r[0]: r for r in RULES}
    expected = []
    for name in ONE_FILE:
        _, _, mutate, path, _ = rules[name]
        mutate(d)
        expected.append(path)
    text = _dump_toml(d)
    f = tmp_path / "many.toml"
    f.write_text(text)
    with pytest.raises(tb.SceneError) as ei:
        tb.load_scene(f)
    e = ei.value
    assert sorted(e.paths) == sorted(expected), (e.paths, expected)
    msg = str(e)
    assert msg.startswith(f"{len(expected)} problem(s) in scene {f}:")
    rows = text.splitlines()
    for path, ln in zip(e.paths, e.lines):
        assert f"{path} (line {ln}): " in msg
        key = path.rsplit(".", 1)[-1]
        assert rows[ln - 1].lstrip().startswith(key), (path, ln, rows[ln - 1])


def test_key_lines_of_a_builtin_file():
    text = (resources.files("twinbody.scenes") / "squeezer-testset.toml").read_text()
    lines = key_lines(text).items()
    rows = text.splitlines()
    for path, ln in lines:
        key = path.rsplit(".", 1)[-1].split("[")[0]
        assert key in rows[ln - 1], (path, ln, rows[ln - 1])
