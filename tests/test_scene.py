"""Scenes: file errors (each names the file and the key path, several reported together), and the
Python builder against the scene file (same model, same simulation), and the TOML round trip."""
from __future__ import annotations

import re
import tomllib
from importlib import resources

import numpy as np
import pytest

import twinbody as tb
from twinbody.model import compile_scene
from twinbody.scenes.elements import JOINT_FIELDS


def _text(name: str) -> str:
    return (resources.files("twinbody.scenes") / f"{name}.toml").read_text()


def _data(name: str) -> dict:
    return tomllib.loads(_text(name))


def _problems(d: dict, file: str = "bad.toml") -> tb.SceneError:
    with pytest.raises(tb.SceneError) as ei:
        tb.Scene.from_dict(d, file=file)
    return ei.value


# ----------------------------------------------------------------------------- 8. errors
def test_malformed_toml_names_file_and_line(tmp_path):
    lines = _text("squeezer-testset").splitlines()
    k = next(i for i, s in enumerate(lines) if s.startswith("mass = 0.04325"))
    lines[k] = "mass = 0.04325 0.1"          # two values: not TOML
    path = tmp_path / "broken.toml"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(tb.SceneError) as ei:
        tb.load_scene(path)
    msg = str(ei.value)
    assert msg.startswith(f"{path}: not valid TOML")
    assert f"line {k + 1}," in msg
    assert ei.value.file == str(path)


def test_unknown_scene_name_and_missing_file(tmp_path):
    with pytest.raises(tb.SceneError, match=r"unknown scene 'squeezr'.*built-in: \[.*'squeezer', 'squeezer-testset'"):
        tb.load_scene("squeezr")
    with pytest.raises(tb.SceneError, match="scene file not found"):
        tb.load_scene(tmp_path / "none.toml")


def test_unknown_section_and_keys():
    d = _data("squeezer-testset")
    d["motors"] = [{"name": "m"}]
    d["scene"]["duration"] = 1.0
    d["body"][1]["colour"] = "red"
    d["joint"][2]["axis"] = [0, 0, 1]              # an axis is for spatial joints
    e = _problems(d)
    assert len(e.problems) == 4
    msg = str(e)
    assert "motors: unknown section; allowed: ['actuator', 'body'" in msg
    assert "scene.duration: unknown key" in msg
    assert "body[1].colour: unknown key; allowed: ['angle', 'angular_velocity', 'exact', 'inertia', 'kind', 'mass'" in msg
    assert "joint[2].axis: unknown key" in msg


def test_unknown_names():
    d = _data("squeezer-testset")
    d["joint"][0]["body2"] = "K9"
    d["joint"][1]["point1"] = "Z"
    d["joint"][3]["type"] = "hinge"
    d["spring"][0]["point2"] = "Q"
    d["torque"][0]["body"] = "crank"
    e = _problems(d)
    msg = str(e)
    assert "joint[0].body2: 'K9': no such body; bodies: ['K1', 'K2', 'K3', 'K4', 'K5', 'K6', 'K7'] or 'ground'" in msg
    assert "joint[1].point1: 'Z': body 'K1' has no such point; points: ['F', 'O']" in msg
    planar = sorted(JOINT_FIELDS[2])  # the 2-D joint types of the core's one joint list
    assert {"distance", "prismatic", "revolute"} <= set(planar)
    assert "joint[3].type: 'hinge': unknown joint type" in msg and f"allowed: {planar}" in msg
    assert "spring[0].point2: 'Q': body 'ground' has no such point; points: ['A', 'B', 'C', 'O']" in msg
    assert "torque[0].body: 'crank': no such body" in msg
    assert len(e.problems) == 5


@pytest.mark.parametrize("key,value", [("mass", 0.0), ("mass", -0.04), ("inertia", 0), ("inertia", -1e-6),
                                       ("mass", float("nan")), ("mass", True), ("inertia", "big")])
def test_non_positive_mass_or_inertia(key, value):
    d = _data("squeezer-testset")
    d["body"][2][key] = value
    e = _problems(d)
    assert len(e.problems) == 1
    assert e.problems[0].startswith(f"body[2].{key}: {value!r} (body 'K3'): must be a positive number of kg")


def test_bad_expression_points_at_the_column():
    d = _data("squeezer-testset")
    d["torque"][0]["value"] = "0.033*sin(2*pi*t) +* 1"
    e = _problems(d)
    msg = e.problems[0]
    assert msg.startswith("torque[0].value: bad expression '0.033*sin(2*pi*t) +* 1': unexpected '*' at column 20")
    lines = msg.splitlines()
    assert lines[1].strip() == "0.033*sin(2*pi*t) +* 1"
    assert lines[2].index("^") - lines[1].index("0") == 19        # the caret under the 20th character
    d["torque"][0]["value"] = "0.033*foo(t)"
    assert "unknown name 'foo' at column 7" in _problems(d).problems[0]


def test_several_problems_in_one_error(tmp_path):
    """One SceneError lists every problem, each with its key path; the head names the file."""
    d = _data("squeezer-testset")
    d["body"][0]["mass"] = -1.0
    d["body"][4]["inertia"] = 0.0
    d["body"][5]["position"] = [0.0]
    d["joint"][9]["body1"] = "earth"
    d["spring"][0]["stiffness"] = -4530.0
    d["torque"][0]["value"] = "0.033*("
    d["scene"]["t_end"] = 0.0
    e = _problems(d, file="squeezer-bad.toml")
    assert len(e.problems) == 7
    head, *items = str(e).split("\n  - ")
    assert head == "7 problem(s) in scene squeezer-bad.toml:"
    paths = [p.split(":")[0] for p in e.problems]
    assert sorted(paths) == sorted(["body[0].mass", "body[4].inertia", "body[5].position", "joint[9].body1",
                                    "spring[0].stiffness", "torque[0].value", "scene.t_end"])
    # the same through a file on disk
    path = tmp_path / "x.toml"
    path.write_text(_text("squeezer-testset").replace("mass = 0.04325", "mass = -1.0")
                    .replace("mass = 0.0705", "mass = 0.0"))
    with pytest.raises(tb.SceneError, match=re.escape(f"2 problem(s) in scene {path}:")):
        tb.load_scene(path)


def test_builder_scene_is_validated_too():
    s = tb.Scene("bad")
    s.add_body("a", mass=-1.0, inertia=0.0, position=[0.0, 0.0])
    s.add_revolute("j", "ground", [0.0, 0.0], "a", "p")
    s.add_torque("t", "b", "sin(")
    with pytest.raises(tb.SceneError) as ei:
        tb.simulate(s)
    assert [p.split(":")[0] for p in ei.value.problems] == [
        "body[0].mass", "body[0].inertia", "joint[0].point2", "torque[0].body", "torque[0].value"]


# ----------------------------------------------------------------------------- 10. builder vs file
def _build_from_data(d: dict) -> tb.Scene:
    """The squeezer typed in with the Python builder, from the scene file's data."""
    h = d["scene"]
    s = tb.Scene(h["name"], dimension=h["dimension"], gravity=h["gravity"], t_end=h["t_end"],
                 description=h["description"])
    for name, p in d["ground"]["points"].items():
        s.add_ground_point(name, p)
    for b in d["body"]:
        s.add_body(b["name"], mass=b["mass"], inertia=b["inertia"], position=b["position"], angle=b["angle"],
                   velocity=b["velocity"], angular_velocity=b["angular_velocity"], points=b["points"])
    for j in d["joint"]:
        assert j["type"] == "revolute"
        s.add_revolute(j["name"], j["body1"], j["point1"], j["body2"], j["point2"])
    for sp in d["spring"]:
        s.add_spring(sp["name"], sp["body1"], sp["point1"], sp["body2"], sp["point2"], stiffness=sp["stiffness"],
                     damping=sp["damping"], free_length=sp["free_length"])
    for t in d["torque"]:
        s.add_torque(t["name"], t["body"], t["value"], reaction_body=t["reaction_body"])
    return s


@pytest.mark.parametrize("name", ["squeezer-testset", "squeezer"])
def test_builder_gives_the_same_model_as_the_file(name):
    built = _build_from_data(_data(name))
    loaded = tb.load_scene(name)
    assert built.to_dict() == loaded.to_dict()
    assert built.content_hash() == loaded.content_hash()
    a, b = compile_scene(built), compile_scene(loaded)
    assert a.model == b.model
    assert np.array_equal(a.q0, b.q0) and np.array_equal(a.v0, b.v0)
    assert a.breakpoints == b.breakpoints


def test_builder_gives_the_same_simulation_as_the_file(mbd_run):
    built = _build_from_data(_data("squeezer"))
    times = (0.0, 0.05, 0.11)               # through the torque's switch-off at 0.1 (an output too)
    a = tb.simulate(built, rtol=1e-6, t_end=0.11, output_times=list(times))
    b = mbd_run("squeezer", output_times=times, t_end=0.11, rtol=1e-6)
    assert list(a.t) == [0.0, 0.05, 0.1, 0.11]
    for k in ("t", "q", "v", "a", "multipliers", "reaction_force"):
        assert np.array_equal(getattr(a, k), getattr(b, k)), k
    assert a.stats["steps"] == b.stats["steps"]
    assert a.meta["scene_hash"] == b.meta["scene_hash"]


def _forces_scene() -> tb.Scene:
    s = tb.Scene("pendulum pair", gravity=[0.0, -9.81], t_end=2.0, output_interval=0.01, description="two links")
    s.add_ground_point("P", [0.0, 0.0])
    s.add_body("a", mass=1.2, inertia=0.05, position=[0.5, 0.0], angle=0.0, angular_velocity=0.5,
               points={"o": [-0.5, 0.0], "e": [0.5, 0.0]})
    s.add_body("b", mass=0.7, inertia=0.02, position=[1.3, 0.0], velocity=[0.0, 0.4], points={"o": [-0.3, 0.0]})
    s.add_revolute("J0", "ground", "P", "a", "o")
    s.add_revolute("J1", "a", "e", "b", "o")
    s.add_spring("s", "b", [0.3, 0.0], "ground", [2.0, 1.0], stiffness=50.0, damping=3.0)
    s.add_torque("tq", "a", {"piecewise": [[0.0, "2*sin(10*t)"], [1.0, 0.0]]}, reaction_body="b")
    s.add_force("f", "b", [0.1, 0.05], ["1 + t", -2.0])
    return s


@pytest.mark.parametrize("make", [lambda: tb.load_scene("squeezer"), _forces_scene], ids=["squeezer", "builder"])
def test_toml_round_trip(make, tmp_path):
    """Scene.to_toml() -> TOML parser -> Scene.from_dict: the same scene, the same file text, the
    same compiled model; and through a file on disk with load_scene."""
    s = make()
    text = s.to_toml()
    back = tb.Scene.from_dict(tomllib.loads(text))
    assert back.to_dict() == s.to_dict()
    assert back.to_toml() == text
    assert back.content_hash() == s.content_hash()
    assert compile_scene(back).model == compile_scene(s).model
    path = tmp_path / "scene.toml"
    path.write_text(text)
    assert tb.load_scene(path).to_dict() == s.to_dict()


def test_toml_of_numpy_values():
    """A scene built from numpy values (a parameter study's np.linspace, an array position) writes
    valid TOML, the same text as the scene of the equal Python floats: numpy 2's repr of a float64 is
    'np.float64(0.7)', which no TOML parser reads."""
    import numpy as np

    def make(num):
        s = tb.Scene(name="np", dimension=2)
        s.add_body("a", mass=num(0.7), inertia=num(0.02), position=np.array([1.3, 0.0]) if num is np.float64
                   else [1.3, 0.0], points={"o": [num(-0.3), 0.0]})
        s.add_revolute("J0", "ground", [0.0, 0.0], "a", "o")
        s.add_spring("s", "a", [0.3, 0.0], "ground", [2.0, 1.0], stiffness=num(50.0), damping=np.int64(3))
        return s
    text = make(np.float64).to_toml()
    back = tb.Scene.from_dict(tomllib.loads(text))
    assert text == make(float).to_toml().replace("damping = 3.0", "damping = 3")
    assert back.bodies[0].mass == 0.7 and back.springs[0].damping == 3


def test_messages_say_each_problem_once_and_briefly():
    """Issue 18: a law of 10,000 nested parentheses echoed its 20,001 characters twice (40 KB);
    joint type = 3 was reported twice (not a string; unknown type); a repeated body name added
    follow-on errors for what referred to it. Now: the expression by its length and a window of
    expression.SHOWN characters around the column, each problem once, and the repeated name with the
    name no body has. (9,000 levels here: 20,001 characters are now refused by their length,
    timelaw.MAX_EXPRESSION_LENGTH, in as short a message: tests/test_guard_rails.py.)"""
    s = tb.load_scene("squeezer-testset")
    s.torques[0].value = "(" * 9000 + "t" + ")" * 9000
    with pytest.raises(tb.SceneError) as e:
        s.validate()
    msg = str(e.value)
    assert len(msg) < 600 and "bad expression of 18001 characters: expression nested more than 100 levels" in msg
    d = tb.load_scene("squeezer-testset").to_dict()
    d["joint"][0]["type"] = 3
    with pytest.raises(tb.SceneError) as e:
        tb.Scene.from_dict(d)
    assert e.value.problems == ["joint[0].type: 3: must be a string (a name)"]
    d = tb.load_scene("squeezer-testset").to_dict()
    d["body"][1]["name"] = d["body"][0]["name"]   # K2 written as K1
    with pytest.raises(tb.SceneError) as e:
        tb.Scene.from_dict(d)
    assert len(e.value.problems) == 1, e.value.problems
    assert e.value.problems[0].startswith("body[1].name: duplicate body name 'K1' (also body[0]); the scene refers "
                                          "to 'K2' (") and "was body[1] meant to be 'K2'?" in e.value.problems[0]


def test_a_model_table_is_read_by_load_scene_not_by_from_dict():
    """Scene.from_dict reads the scene layout; a [model] table (a URDF/MJCF file with additions,
    docs/models.md) is the loader's: the error says where it is read."""
    with pytest.raises(tb.SceneError, match=r"\[model\] table .* tb\.load_scene\(file\)"):
        tb.Scene.from_dict({"scene": {"name": "arm"}, "model": {"file": "arm.urdf"}})
