"""The mechanism view (twinbody.view): what is drawn, the page's data and limits, the PNG and GIF
pictures, and `twinbody view` (the page in a real browser: test_view_browser.py).

Sources of the expected numbers: the scenes' own geometry (joint points coincide in a consistent
initial state; the four-bar chain's links are 1 m), the solvers' joint violations (our transform
of the attachment points against the C++ constraint rows), scipy's rotations (an independent
quaternion formula), the closed-form inertia of a uniform box, and the picture sizes asked for.
"""
from __future__ import annotations

import io
import json
import re

import numpy as np
import pytest
from PIL import Image
from scipy.spatial.transform import Rotation

import twinbody as tb
from twinbody import cli
from twinbody.view import drawing, page, still, tracks, view_data
from twinbody.view.geometry import inertia_box, rotations, subsample

BUILTIN = [n for n in tb.builtin_scenes() if n != "chain-N"] + ["chain-5"]


@pytest.mark.parametrize("name", BUILTIN)
def test_every_builtin_scene_is_drawn_with_its_joints_closed(name):
    """Every built-in scene gives a drawing; at its initial pose each point joint's two attachment
    points are one point (revolute, spherical, fixed: the scenes start consistent, derived to
    round-off: 1e-9 m), and every body, joint and spring is in it by name."""
    s = tb.load_scene(name)
    d = drawing(s)
    assert [b.name for b in d.bodies] == [b.name for b in s.bodies]
    assert [j["name"] for j in d.joints] == [j.name for j in s.joints]
    assert [x["name"] for x in d.springs] == [x.name for x in s.springs]
    W = [w[0] for w in d.world(d.initial_pose())]

    def where(a):
        return np.array(a["world"]) if a["body"] < 0 else W[a["body"]][a["vertex"]]

    for j in d.joints:
        if j["type"] in ("revolute", "spherical", "fixed"):
            assert np.linalg.norm(where(j["a"]) - where(j["b"])) < 1e-9, (name, j["name"])
    lo, hi = d.bounds(d.initial_pose())
    assert np.all(hi >= lo) and np.linalg.norm(hi - lo) > 0


def test_outlines_follow_the_points_or_the_inertia():
    """Four-bar links: rods between their two points, 1 m long (the scene's links); squeezer K3: the
    triangle of its three points; robot body1 (one point, at its centre): its inertia box; the
    pendulum's particle: a dot."""
    fb = drawing(tb.load_scene("four-bar-chain"))
    for b in fb.bodies:
        assert b.outline.kind == "rod"
        assert np.linalg.norm(b.verts[0] - b.verts[1]) == pytest.approx(1.0, abs=1e-15)
    sq = drawing(tb.load_scene("squeezer"))
    k3 = next(b for b in sq.bodies if b.name == "K3")
    assert k3.outline.kind == "poly" and k3.outline.nverts == 3
    robot = drawing(tb.load_scene("robot"))
    assert robot.bodies[0].outline.kind == "box" and len(robot.bodies[0].outline.faces) == 6
    assert drawing(tb.load_scene("pendulum")).bodies[0].outline.kind == "dot"


def test_inertia_box_has_the_bodys_moments():
    """The uniform box a x b x c of mass m has I_x = m (b^2 + c^2) / 12 (and cyclic); a square plate
    of side a has I = m a^2 / 6: the sides come back from the moments."""
    m, (a, b, c) = 2.0, (0.3, 0.2, 0.1)
    J = [m * (b * b + c * c) / 12, m * (a * a + c * c) / 12, m * (a * a + b * b) / 12]
    body = tb.Scene("s", dimension=3).add_body("B", mass=m, inertia=J, position=[0, 0, 0])
    sides, axes = inertia_box(body, 3)
    np.testing.assert_allclose(sorted(sides), sorted([a, b, c]), rtol=1e-12)
    plate = tb.Scene("p").add_body("P", mass=m, inertia=m * a * a / 6, position=[0, 0])
    np.testing.assert_allclose(inertia_box(plate, 2)[0], [a, a], rtol=1e-12)


def test_rotations_match_scipy():
    """rotations(e) against scipy's Rotation (scalar-last quaternions): 1e-14."""
    rng = np.random.default_rng(3)
    e = rng.normal(size=(20, 4))
    e /= np.linalg.norm(e, axis=1, keepdims=True)
    ref = Rotation.from_quat(e[:, [1, 2, 3, 0]]).as_matrix()
    np.testing.assert_allclose(rotations(e), ref, atol=1e-14)


@pytest.mark.parametrize("name", ["squeezer", "robot", "bricard"])
def test_drawn_joint_points_agree_with_the_solvers_violation(name, mbd_run):
    """Over an MBD run, the gap between each joint's two drawn points (the drawing's own transform
    of the body-frame points) is what the joint's C++ rows report as its violation: planar
    revolute, max |dx| is the violation (its rows are the point coincidence), to 1e-12 m of
    round-off; spatial revolute, the gap is at most the violation (its other rows are angular);
    cylindrical (the robot's base and arm), the gap is along the drawn axis, its part across the
    axis at most sqrt(2) x the violation (two rows across the axis)."""
    res = mbd_run(name, t_end=0.01 if name.startswith("squeezer") else 0.2)
    d = drawing(tb.load_scene(name))
    W = d.world(d.result_poses(res))
    frames = [None if b.kind == "particle" else d.result_poses(res)[:, o + 3:o + 7] for b, (o, _) in zip(d.bodies, d.layout)]
    checked = set()
    for j in d.joints:
        a, b = j["a"], j["b"]
        pa = np.array(a["world"])[None] if a["body"] < 0 else W[a["body"]][:, a["vertex"]]
        pb = np.array(b["world"])[None] if b["body"] < 0 else W[b["body"]][:, b["vertex"]]
        viol = res.joint(j["name"]).violation
        if j["type"] == "revolute" and d.dim == 2:
            np.testing.assert_allclose(np.abs(pa - pb).max(axis=1), viol, atol=1e-12)
        elif j["type"] == "revolute":  # + the drawing's normalising of each body's quaternion, off the unit
            # sphere by |e| - 1 = delta: R(e) is quadratic in e, so a point r from the centre moves 2 |delta| r
            allow = sum(2 * np.abs(np.linalg.norm(frames[x["body"]], axis=1) - 1) * np.linalg.norm(d.bodies[x["body"]].verts[x["vertex"]])
                        for x in (a, b) if x["body"] >= 0)
            assert np.all(np.linalg.norm(pa - pb, axis=1) <= np.sqrt(3) * viol + allow + 1e-12), j["name"]
        elif j["type"] == "cylindrical":
            ax = (np.array(j["axis"])[None] if a["body"] < 0 else
                  np.einsum("nij,j->ni", rotations(frames[a["body"]]), j["axis"]))
            gap = pb - pa
            across = gap - np.sum(gap * ax, axis=1, keepdims=True) * ax
            allow = sum(2 * np.abs(np.linalg.norm(frames[x["body"]], axis=1) - 1) * np.linalg.norm(d.bodies[x["body"]].verts[x["vertex"]])
                        for x in (a, b) if x["body"] >= 0)
            assert np.all(np.linalg.norm(across, axis=1) <= np.sqrt(2) * viol + allow + 1e-12), j["name"]
            assert np.abs(np.sum(gap * ax, axis=1)).max() > 0.1  # the robot's joints slide
        else:
            continue
        checked.add(j["type"])
    assert checked == {"squeezer": {"revolute"}, "robot": {"revolute", "cylindrical"}, "bricard": {"revolute"}}[name]


def test_subsample_keeps_the_ends_and_spreads_evenly():
    t = np.linspace(0.0, 2000.0, 4001)  # the pendulum: every 0.5 s
    idx = subsample(t, 2001)
    np.testing.assert_array_equal(idx, np.arange(0, 4001, 2))
    rng = np.random.default_rng(0)
    tu = np.sort(np.concatenate([[0.0, 10.0], rng.uniform(0, 10, 5000)]))
    k = subsample(tu, 100)
    assert k[0] == 0 and k[-1] == len(tu) - 1 and len(k) <= 102
    gap = np.diff(tu).max()
    want = np.linspace(0, 10, 100)
    assert np.abs(tu[k][np.abs(tu[k][:, None] - want[None]).argmin(axis=0)] - want).max() <= gap / 2 + 1e-12
    np.testing.assert_array_equal(subsample(t[:10], 50), np.arange(10))


def test_frame_budget_splits_the_page_between_results():
    """The four-bar chain has 81 x 3 pose numbers: two results of it get 1,000,000 // 486 = 2057
    frames each (its 20 s run writes 2001 outputs: all kept); the pendulum (2 numbers) keeps 20000."""
    fb = drawing(tb.load_scene("four-bar-chain"))
    assert page.frame_budget(fb, 2) == 1_000_000 // (2 * 243) == 2057
    assert page.frame_budget(drawing(tb.load_scene("pendulum")), 1) == page.MAX_FRAMES


def test_page_is_self_contained_and_holds_the_poses(tmp_path, mbd_run):
    """The page loads nothing: no src or href to another file or the network, no <link>; its data
    holds the kept frames' poses (float32: 6e-8 relative) and says how many outputs they are of."""
    res = mbd_run("squeezer", t_end=0.01)
    d = drawing(tb.load_scene("squeezer"))
    data = view_data(d, tracks([res]), max_frames=50)
    html = page.html_page(data)
    assert not re.search(r"""(src|href)\s*=""", html) and "<link" not in html.lower()
    assert "http://" not in html and "https://" not in html and "@import" not in html
    m = re.search(r"<script type='application/json' id='tbv-data'>(.*?)</script>", html, re.S)
    got = json.loads(m.group(1))
    r = got["results"][0]
    t = np.frombuffer(__import__("base64").b64decode(r["t"]), "<f8")
    poses = np.frombuffer(__import__("base64").b64decode(r["poses"]), "<f4").reshape(len(t), -1)
    idx = subsample(res.t, 50)
    np.testing.assert_array_equal(t, res.t[idx])
    np.testing.assert_allclose(poses, d.result_poses(res)[idx], rtol=1e-7, atol=1e-7 * 0.1)
    assert len(res.t) > 50 and r["note"].startswith(f"{len(idx)} of {len(res.t)} outputs, evenly spread")


def test_a_result_of_another_scene_is_refused(mbd_run):
    res = mbd_run("pendulum", t_end=1.0)
    with pytest.raises(tb.SceneError, match=r"not made from scene 'squeezer'.*no bodies \['K1'"):
        view_data(drawing(tb.load_scene("squeezer")), tracks([res]))


def _pixels(png: bytes) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(float)


@pytest.mark.parametrize("name", ["squeezer", "robot"])
def test_still_png_is_drawn(name):
    """A still of the scene: the size asked for (8 x 5 in at 120 dpi = 960 x 600 px) and drawn on
    (over 2 % of the pixels differ from the white background; pixel variance far above a blank's 0)."""
    png = still.still_png(drawing(tb.load_scene(name)))
    px = _pixels(png)
    assert px.shape == (600, 960, 3)
    ink = np.any(px < 250, axis=2).mean()
    assert ink > 0.02 and px.var() > 100.0, (ink, px.var())


@pytest.mark.parametrize("name, t_end", [("pendulum", 1.0), ("robot", 2.0)])
def test_animated_gif_moves(name, t_end, tmp_path, mbd_run):
    """The GIF has the frames asked for, of the size asked for (6.4 x 4 in at 100 dpi), and the
    mechanism moves (planar and spatial): its first and middle frames differ."""
    res = mbd_run(name, t_end=t_end)
    path = still.animated_gif(drawing(tb.load_scene(name)), tracks([res]), tmp_path / "p.gif", frames=8)
    im = Image.open(path)
    assert im.n_frames == 8 and im.size == (640, 400)
    im.seek(0)
    a = np.asarray(im.convert("RGB")).astype(float)
    im.seek(4)
    b = np.asarray(im.convert("RGB")).astype(float)
    assert a.var() > 100.0 and np.abs(a - b).max() > 100 and (np.abs(a - b).sum(axis=2) > 60).mean() > 1e-3


def test_cli_view_writes_page_png_and_gif(tmp_path, mbd_run):
    res = mbd_run("pendulum", t_end=2.0)
    res.save(tmp_path / "p.h5")
    res.save(tmp_path / "p.csv")
    code = cli.main(["view", "pendulum", "--result", str(tmp_path / "p.h5"), "--result", str(tmp_path / "p.csv"),
                     "--label", "from h5", "--out", str(tmp_path / "v"), "--png", str(tmp_path / "s.png"),
                     "--gif", str(tmp_path / "a.gif"), "--gif-frames", "4", "--trace", "P1"])
    assert code == 0
    html = (tmp_path / "v" / "view.html").read_text()
    data = json.loads(re.search(r"id='tbv-data'>(.*?)</script>", html, re.S).group(1))
    assert [(r["label"], r["color"]) for r in data["results"]] == [("from h5", "#000000"), ("CSV (p.csv)", "#8c564b")]
    assert data["traces"] == [[0, drawing(tb.load_scene("pendulum")).bodies[0].centre]]
    assert Image.open(tmp_path / "s.png").size == (960, 600) and Image.open(tmp_path / "a.gif").n_frames == 4


@pytest.mark.parametrize("args, message", [
    (["--gif", "x.gif"], "--gif needs a result"),
    (["--trace", "K9"], "no body 'K9'"),
    (["--trace", "K3.Z"], "no point 'Z'"),
    (["--result", "nothere.h5"], "no such file"),
    (["--time", "1"], "--time picks an output of a result"),
])
def test_cli_view_refuses_bad_input(args, message, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["view", "squeezer", "--out", "v", *args]) == 2
    assert message in capsys.readouterr().err


def test_cli_view_refuses_a_time_outside_the_results_and_another_scenes_result(tmp_path, mbd_run, capsys):
    mbd_run("pendulum", t_end=1.0).save(tmp_path / "p.h5")
    assert cli.main(["view", "pendulum", "-r", str(tmp_path / "p.h5"), "--png", str(tmp_path / "s.png"),
                     "--time", "3"]) == 2
    assert "--time 3: outside the results' times 0..1 s" in capsys.readouterr().err
    assert cli.main(["view", "squeezer", "-r", str(tmp_path / "p.h5"), "--out", str(tmp_path / "v")]) == 2
    assert "was not made from scene 'squeezer'" in capsys.readouterr().err


def test_names_are_shown_for_small_scenes_only():
    """Names by default up to NAMES_UP_TO (40) named elements: the squeezer (7 bodies, 10 joints, 1
    spring, 4 ground points: 22) has them, the four-bar chain (81 + 121 + 41) not."""
    sq, fb = drawing(tb.load_scene("squeezer")), drawing(tb.load_scene("four-bar-chain"))
    assert page.named_elements(sq) <= page.NAMES_UP_TO < page.named_elements(fb) == 81 + 121 + 41
    assert view_data(sq)["labels"] is True and view_data(fb)["labels"] is False
