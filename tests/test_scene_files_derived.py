"""The built-in squeezer scene files are what tools/derive_squeezer.py writes, and their initial
state is assembled: every revolute joint closes. Independent little computation, no twinbody."""
import math
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
SCENES = REPO / "python" / "twinbody" / "scenes"
FILES = ("squeezer.toml", "squeezer-testset.toml")
JOINTS = ["O", "F", "E23", "E34", "E36", "G", "H", "A5", "A7", "B"]


def test_derive_script_check():
    r = subprocess.run([sys.executable, str(REPO / "tools" / "derive_squeezer.py"), "--check"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr


def _load(name):
    with open(SCENES / name, "rb") as fh:
        return tomllib.load(fh)


def _world(scene, body, point):
    if body == "ground":
        x, y = scene["ground"]["points"][point]
        return x, y
    b = next(b for b in scene["body"] if b["name"] == body)
    (px, py), a = b["position"], b["angle"]
    lx, ly = b["points"][point]
    return px + math.cos(a) * lx - math.sin(a) * ly, py + math.sin(a) * lx + math.cos(a) * ly


@pytest.mark.parametrize("name", FILES)
def test_joints_close(name):
    scene = _load(name)
    assert [j["name"] for j in scene["joint"]] == JOINTS
    assert [b["name"] for b in scene["body"]] == [f"K{i}" for i in range(1, 8)]
    for j in scene["joint"]:
        assert j["type"] == "revolute"
        w1 = _world(scene, j["body1"], j["point1"])
        w2 = _world(scene, j["body2"], j["point2"])
        gap = math.hypot(w1[0] - w2[0], w1[1] - w2[1])
        assert gap < 1e-12, (j["name"], gap)


@pytest.mark.parametrize("name", FILES)
def test_scene_contents(name):
    scene = _load(name)
    s = scene["scene"]
    assert s["dimension"] == 2 and s["gravity"] == [0.0, 0.0]
    for b in scene["body"]:
        assert b["velocity"] == [0.0, 0.0] and b["angular_velocity"] == 0.0
    # published absolute angles at t = 0
    phi = [-0.0617138900, -0.0617138900, 0.4552798192, 0.7100333697, 0.4873649795,
           1.0078790544, 1.2305474445]
    for b, p in zip(scene["body"], phi):
        assert abs(b["angle"] - p) < 1e-10, b["name"]
    sp, = scene["spring"]
    assert (sp["body1"], sp["point1"], sp["body2"], sp["point2"]) == ("K3", "D", "ground", "C")
    d = _world(scene, "K3", "D")
    c = _world(scene, "ground", "C")
    assert math.hypot(d[0] - c[0], d[1] - c[1]) == pytest.approx(0.052672516, abs=5e-10)
    tq, = scene["torque"]
    assert (tq["body"], tq["reaction_body"]) == ("K1", "ground")
    if name == "squeezer.toml":
        assert s["name"] == "squeezer" and s["t_end"] == 0.5
        assert tq["value"] == {"piecewise": [[0.0, 0.033], [0.1, 0.0]]}
    else:
        assert s["name"] == "squeezer-testset" and s["t_end"] == 0.03
        assert tq["value"] == 0.033
