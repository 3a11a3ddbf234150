"""URDF import (twinbody.importers): the mapping onto a Scene, the joint-space views, TOML scenes
that include a model, the command line, and every refusal (each a SceneError naming the element
and its line, all problems of a file at once; hostile XML refused).

References: hand-built equivalents (the same pendulum written as a twinbody scene), the parallel-
axis rule by hand, forward kinematics by hand. The checks against Pinocchio are in
test_import_pinocchio.py.
"""
from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

import twinbody as tb
from helpers import imported, write_file
from twinbody import cli
from twinbody.importers.tree import quat_matrix

INERTIAL = """<inertial><origin xyz="{com}" rpy="{rpy}"/><mass value="{m}"/>
  <inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/></inertial>"""


def link(name, m=1.0, com="0 0 0", rpy="0 0 0", ixx=0.01, iyy=0.02, izz=0.025, extra=""):
    inertial = INERTIAL.format(com=com, rpy=rpy, m=m, ixx=ixx, iyy=iyy, izz=izz) if m is not None else ""
    return f'<link name="{name}">{inertial}{extra}</link>'


def joint(name, type, parent, child, xyz="0 0 0", rpy="0 0 0", axis="1 0 0", extra=""):
    return (f'<joint name="{name}" type="{type}"><origin xyz="{xyz}" rpy="{rpy}"/><parent link="{parent}"/>'
            f'<child link="{child}"/><axis xyz="{axis}"/>{extra}</joint>')


def robot(*parts, name="r"):
    return f'<?xml version="1.0"?>\n<robot name="{name}">\n' + "\n".join(parts) + "\n</robot>\n"


def write(tmp_path, text, name="r.urdf"):
    return write_file(tmp_path, text, name)


load = imported


PENDULUM = robot(link("world", m=None), link("arm", m=2.0, com="0 0 -0.5", ixx=0.2, iyy=0.2, izz=0.01),
                 joint("hinge", "continuous", "world", "arm", xyz="0 0 1", axis="0 1 0"))


def test_pendulum_maps_onto_the_scene_a_user_would_write(tmp_path):
    """One continuous joint about y at z = 1, a 2 kg arm with its centre 0.5 m below: a spatial
    body at (0, 0, 0.5), a revolute joint at the pivot, axis y, gravity -9.81 z."""
    s = load(write(tmp_path, PENDULUM))
    assert s.dimension == 3 and s.gravity == [0.0, 0.0, -9.81]
    (b,) = s.bodies
    assert (b.name, b.mass) == ("arm", 2.0)
    np.testing.assert_allclose(b.position, [0, 0, 0.5], atol=1e-15)
    np.testing.assert_allclose(b.inertia, np.diag([0.2, 0.2, 0.01]), atol=1e-15)
    (j,) = s.joints
    assert (j.name, j.type, j.body1, j.body2) == ("hinge", "revolute", "ground", "arm")
    np.testing.assert_allclose(j.point1, [0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(j.point2, [0, 0, 0.5], atol=1e-15)
    np.testing.assert_allclose(j.axis1, [0, 1, 0], atol=1e-15)


def test_small_swings_have_the_compound_pendulum_period(tmp_path):
    """The period of small swings about y: 2 pi sqrt(I_pivot / (m g d)), I_pivot = 0.2 + 2 * 0.5^2
    (parallel axes), d = 0.5 m; initial angle 1e-3 rad given in joint coordinates. The joint view
    (res.joint("hinge").coordinates) follows theta0 cos(w t) to the small-angle error (theta0^2/16
    relative to the amplitude: 6e-8 rad) plus IDA's at rtol 1e-10."""
    s = load(write(tmp_path, PENDULUM), positions={"hinge": 1e-3})
    w = math.sqrt(2 * 9.81 * 0.5 / (0.2 + 2 * 0.25))
    T = np.linspace(0, 2.0, 41)
    res = tb.simulate(s, "mbd", rtol=1e-10, output_times=T, t_end=2.0)
    th = res.joint("hinge").coordinates[:, 0]
    np.testing.assert_allclose(th, 1e-3 * np.cos(w * T), rtol=0, atol=3e-9)
    np.testing.assert_allclose(res.joint("hinge").coordinate_rates[:, 0], -1e-3 * w * np.sin(w * T), rtol=0,
                               atol=3e-8)


def test_fixed_links_merge_by_the_parallel_axis_rule(tmp_path):
    """arm (1 kg at its origin) + a fixed 0.5 kg tip rotated 90 deg about z, 0.4 m along x: one
    body of 1.5 kg, centre at x = 0.5 * 0.4 / 1.5, inertia sum R I R^T + m (|d|^2 1 - d d^T)."""
    text = robot(link("world", m=None), link("arm", m=1.0, ixx=0.01, iyy=0.02, izz=0.025),
                 link("tip", m=0.5, ixx=0.002, iyy=0.003, izz=0.004),
                 joint("j", "revolute", "world", "arm", axis="0 0 1", extra='<limit lower="-1" upper="1" effort="1" velocity="1"/>'),
                 joint("weld", "fixed", "arm", "tip", xyz="0.4 0 0", rpy="0 0 1.5707963267948966"))
    s = load(write(tmp_path, text))
    (b,) = s.bodies
    c = 0.5 * 0.4 / 1.5
    np.testing.assert_allclose(b.position, [c, 0, 0], atol=1e-15)
    d_arm, d_tip = np.array([-c, 0, 0]), np.array([0.4 - c, 0, 0])
    R = quat_matrix([math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)])
    I = (np.diag([0.01, 0.02, 0.025]) + 1.0 * (d_arm @ d_arm * np.eye(3) - np.outer(d_arm, d_arm))
         + R @ np.diag([0.002, 0.003, 0.004]) @ R.T + 0.5 * (d_tip @ d_tip * np.eye(3) - np.outer(d_tip, d_tip)))
    np.testing.assert_allclose(b.inertia, I, rtol=0, atol=1e-15)
    # the tip's frame maps into the body: its origin is 0.4 - c along x
    assert s.joint_space.links["tip"][0] == "arm"
    np.testing.assert_allclose(s.joint_space.link_point("tip", [0, 0, 0])[1], [0.4 - c, 0, 0], atol=1e-15)
    kept = load(write(tmp_path, text), merge_fixed=False)
    assert [b.name for b in kept.bodies] == ["arm", "tip"] and kept.joints[1].type == "fixed"


def test_ignored_elements_are_listed_in_one_warning(tmp_path):
    text = robot(link("world", m=None), link("arm", extra='<visual><geometry><mesh filename="package://nowhere/arm.stl"/>'
                                                     '</geometry></visual>'),
                 link("other"),
                 joint("j", "revolute", "world", "arm", extra='<limit lower="-1" upper="1" effort="1" velocity="1"/>'
                                                              '<dynamics damping="0.1" friction="0.2"/>'),
                 joint("k", "revolute", "arm", "other", xyz="0 0 0.1", extra='<mimic joint="j"/>'),
                 '<transmission name="t1"/>')
    with pytest.warns(tb.ModelImportWarning) as rec:
        tb.load_scene(write(tmp_path, text))  # the package:// mesh is never opened
    assert len(rec) == 1
    msg = str(rec[0].message)
    for what in ("geometry", "arm", "joint limits: j", "damping and friction", "mimic joints: k", "transmissions: t1"):
        assert what in msg, what


def test_continuous_joint_reports_the_branch_it_starts_on(tmp_path):
    """A joint given 4 rad (beyond pi) reports 4 rad at t = 0, not 4 - 2 pi; the velocity 2 rad/s
    carries it on (gravity off by putting the arm's centre on the axis)."""
    text = robot(link("world", m=None), link("arm", m=2.0, ixx=0.2, iyy=0.2, izz=0.01),
                 joint("hinge", "continuous", "world", "arm", axis="0 1 0"))
    s = load(write(tmp_path, text), positions={"hinge": 4.0}, rates={"hinge": 2.0})
    res = tb.simulate(s, "mbd", rtol=1e-8, output_times=[0.0, 0.5, 1.0], t_end=1.0)
    # IDA at rtol 1e-8 over 1 s: errors of order 1e-8 rad; the branch would be off by 2 pi
    np.testing.assert_allclose(res.joint("hinge").coordinates[:, 0], [4.0, 5.0, 6.0], rtol=0, atol=1e-6)
    csv = res.save(tmp_path / "r.csv")  # the CSV carries the joint view, and reads back as it
    np.testing.assert_array_equal(tb.Result.from_csv(csv).joint("hinge").coordinates, res.joint("hinge").coordinates)
    h5 = res.save(tmp_path / "r.h5")
    np.testing.assert_allclose(tb.Result.load(h5).joint("hinge").coordinates, res.joint("hinge").coordinates,
                               rtol=0, atol=0)


def test_floating_joint_is_a_free_body(tmp_path):
    """A floating joint makes its child a free body (no scene joint); positions [x y z w x y z],
    rates [v in the parent frame, w in the child frame]; joint_positions reads the pose back. A
    free body under gravity: z(t) = z0 + vz t - g t^2 / 2, the spin constant."""
    text = robot(link("world", m=None), link("box", m=3.0, com="0.1 0 0"),
                 joint("float", "floating", "world", "box"))
    e = np.array([0.9, 0.1, -0.3, 0.2])
    e /= np.linalg.norm(e)
    s = load(write(tmp_path, text), positions={"float": [1.0, 2.0, 3.0, *e]}, rates={"float": [0, 0, 1.0, 0, 0, 0]})
    assert s.joints == [] and s.joint_space.joints["float"] == ("free", None, "box")
    res = tb.simulate(s, "mbd", rtol=1e-10, output_times=[0.0, 0.5], t_end=0.5)
    pose = s.joint_space.joint_positions(res, "float")
    np.testing.assert_allclose(pose[0], [1, 2, 3, *e], atol=1e-12)
    np.testing.assert_allclose(pose[1], [1, 2, 3 + 0.5 - 9.81 * 0.125, *e], atol=1e-9)


def line_of(text: str, fragment: str) -> int:
    return next(i for i, ln in enumerate(text.splitlines(), 1) if fragment in ln)


def test_every_problem_of_a_file_is_reported_at_once_with_its_line(tmp_path):
    text = robot(link("world", m=None),
                 link("a", ixx=-1.0),                                   # not positive semi-definite
                 link("b", m="heavy"),                                  # not a number
                 joint("ja", "revolute", "world", "a"),
                 joint("jb", "revolute", "a", "missing"),               # no such link
                 joint("jc", "planar", "a", "b"),                       # no planar joint (so b is a second root)
                 joint("jd", "revolute", "world", "a"))                 # a second parent
    with pytest.raises(tb.SceneError) as ei:
        tb.importers.load_urdf(write(tmp_path, text))
    msg = str(ei.value)
    assert "6 problem(s)" in msg
    la, lb, ljb, ljc, ljd = (line_of(text, k) for k in ('ixx="-1.0"', "heavy", 'name="jb"', 'name="jc"', 'name="jd"'))
    for frag in (f"link 'a' (line {la}): <inertia>: not positive semi-definite",
                 f"link 'b' (line {lb}): <mass value='heavy'>: must be 1 finite number",
                 f"joint 'jb' (line {ljb}): <child link='missing'>: no such link",
                 f"joint 'jc' (line {ljc}): type='planar': not supported",
                 f"joint 'jd' (line {ljd}): link 'a' is already the child",
                 "the model has 2 root links"):
        assert frag in msg, (frag, msg)


def test_kinematic_loop_and_several_roots_are_refused(tmp_path):
    loop = robot(link("world", m=None), link("a"), link("b"),
                 joint("j1", "revolute", "world", "a"), joint("j2", "revolute", "b", "a"), joint("j3", "revolute", "a", "b"))
    l1, l2 = line_of(loop, 'name="j1"'), line_of(loop, 'name="j2"')
    with pytest.raises(tb.SceneError, match=rf"joint 'j2' \(line {l2}\): link 'a' is already the child of joint "
                       rf"'j1' \(line {l1}\)"):
        tb.importers.load_urdf(write(tmp_path, loop))
    cycle = robot(link("world", m=None), link("a"), link("b"), link("c"),
                  joint("j1", "revolute", "world", "a"), joint("j2", "revolute", "b", "c"), joint("j3", "revolute", "c", "b"))
    with pytest.raises(tb.SceneError, match=r"kinematic loop"):
        tb.importers.load_urdf(write(tmp_path, cycle))
    two = robot(link("world", m=None), link("a"), link("b"), joint("j1", "revolute", "world", "a"))
    with pytest.raises(tb.SceneError, match=r"2 root links"):
        tb.importers.load_urdf(write(tmp_path, two))


def test_massless_links(tmp_path):
    """A massless leaf on a moving joint carries nothing: dropped (and said so). A massless link that
    carries others, or a point mass (no inertia), cannot be a body: refused with its name."""
    leaf = robot(link("world", m=None), link("arm"), link("sensor", m=None),
                 joint("j", "revolute", "world", "arm"), joint("s", "revolute", "arm", "sensor"))
    with pytest.warns(tb.ModelImportWarning, match=r"massless leaf links \(dropped, with their joints\): sensor"):
        s = tb.importers.load_urdf(write(tmp_path, leaf))
    assert [b.name for b in s.bodies] == ["arm"] and [j.name for j in s.joints] == ["j"]
    middle = robot(link("world", m=None), link("mid", m=None), link("arm"),
                   joint("j", "revolute", "world", "mid"), joint("k", "revolute", "mid", "arm", axis="0 1 0"))
    with pytest.raises(tb.SceneError, match=r"link 'mid' \(line 4\): link 'mid' has no mass but moves and carries"):
        load(write(tmp_path, middle))
    point = robot(link("world", m=None), link("bob", ixx=0, iyy=0, izz=0), joint("j", "revolute", "world", "bob"))
    with pytest.raises(tb.SceneError, match=r"link 'bob' \(line 4\).*positive-definite inertia"):
        load(write(tmp_path, point))
    ground = robot(link("world", m=None), link("ground"), joint("j", "revolute", "world", "ground"))
    with pytest.raises(tb.SceneError, match=r"'ground' is reserved"):
        load(write(tmp_path, ground))


@pytest.mark.parametrize("text,what", [
    ("<robot name='r'><link name='a'></robot>", "line 1, column"),
    ("<robot name='r'>\n<link name='a'/>\n<joint name='j' type='revolute'>\n</robot>", "line 4"),
    ("", "line 1"),
    ("<notrobot/>", "<robot>"),
])
def test_malformed_xml_names_the_line(tmp_path, text, what):
    with pytest.raises(tb.SceneError, match=re_escape(what)):
        tb.load_scene(write(tmp_path, text))


def re_escape(s):
    import re

    return re.escape(s)


BOMB = """<?xml version="1.0"?>
<!DOCTYPE lolz [<!ENTITY lol "lol"><!ENTITY lol2 "&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;">
 <!ENTITY lol3 "&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;">]>
<robot name="&lol3;"><link name="a"/></robot>"""
EXTERNAL = """<?xml version="1.0"?>
<!DOCTYPE r [<!ENTITY secret SYSTEM "file:///etc/passwd">]>
<robot name="r"><link name="&secret;"/></robot>"""


@pytest.mark.parametrize("text", [BOMB, EXTERNAL], ids=["entity-expansion", "external-entity"])
def test_hostile_xml_is_refused(tmp_path, text):
    with pytest.raises(tb.SceneError, match="refused") as ei:
        tb.load_scene(write(tmp_path, text))
    assert "root:" not in str(ei.value) and "lollol" not in str(ei.value)


def test_state_problems_name_the_joint(tmp_path):
    p = write(tmp_path, PENDULUM)
    with pytest.raises(tb.SceneError) as ei:
        load(p, positions={"nope": 1.0, "hinge": [1.0, 2.0]}, rates={"hinge": float("nan")})
    msg = str(ei.value)
    assert "positions.nope: no such joint" in msg and "positions.hinge: [1.0, 2.0]: a revolute joint takes 1" in msg
    assert "rates.hinge: nan" in msg
    with pytest.raises(tb.SceneError, match="base 'floating'"):
        load(p, base="floating")


def test_toml_scene_adds_to_the_model_by_link_and_joint_names(tmp_path):
    """A [model] table includes the URDF; an actuator on its joint, a spring whose points are in
    link frames, and a closing joint (a second pendulum arm welded... here: a spherical joint from
    the arm's tip to a ground point where the tip is at t = 0, which locks the swing)."""
    write(tmp_path, PENDULUM, "pend.urdf")
    toml = tmp_path / "scene.toml"
    toml.write_text("""[scene]
name = "pendulum-plus"
t_end = 0.2
output_interval = 0.1

[model]
file = "pend.urdf"
positions = { hinge = 0.3 }

[[actuator]]
name = "motor"
joint = "hinge"
kind = "torque"
value = 0.5

[[spring]]
name = "s"
body1 = "world"
point1 = [0.0, 0.0, 0.0]
body2 = "arm"
point2 = [0.0, 0.0, -1.0]
stiffness = 10.0
""")
    s = tb.load_scene(toml)
    assert s.name == "pendulum-plus" and s.t_end == 0.2 and s.joint_space is not None
    sp = s.springs[0]
    assert (sp.body1, sp.body2) == ("ground", "arm")
    # the arm's tip, 1 m below the pivot in the arm's frame, is at pivot + Ry(0.3) (0, 0, -1) at t = 0
    R = quat_matrix(s.body("arm").orientation)
    tip = np.asarray(s.body("arm").position) + R @ np.asarray(sp.point2)
    np.testing.assert_allclose(tip, [-math.sin(0.3), 0, 1 - math.cos(0.3)], atol=1e-15)
    res = tb.simulate(s, "mbd", rtol=1e-8)
    assert res.joint("hinge").coordinates[0, 0] == pytest.approx(0.3, abs=1e-12)
    assert "drive motor [N or N m]" in res.columns()
    # a problem in the TOML part names its line
    toml.write_text(toml.read_text().replace('joint = "hinge"', 'joint = "hinje"'))
    with pytest.raises(tb.SceneError, match=rf"actuator\[0\]\.joint \(line {line_of(toml.read_text(), 'hinje')}\): "
                       "'hinje': no such joint"):
        tb.load_scene(toml)
    toml.write_text(toml.read_text().replace("[model]", "[model]\nbase = 3\nfoo = 1"))
    with pytest.raises(tb.SceneError, match=r"model.foo \(line \d+\): unknown key"):
        tb.load_scene(toml)


def test_closing_joint_by_link_names(tmp_path):
    """Two pendulums side by side, their tips joined by a [[joint]] in the TOML: a closed loop (the
    pair swings as one). Checked: it assembles (violation at rounding) and moves as a rigid pair."""
    text = robot(link("world", m=None),
                 link("a", m=1.0, com="0 0 -0.5", ixx=0.1, iyy=0.1, izz=0.01),
                 link("b", m=1.0, com="0 0 -0.5", ixx=0.1, iyy=0.1, izz=0.01),
                 joint("ja", "continuous", "world", "a", xyz="0 0 0", axis="0 1 0"),
                 joint("jb", "continuous", "world", "b", xyz="0.3 0 0", axis="0 1 0"))
    write(tmp_path, text, "two.urdf")
    toml = tmp_path / "loop.toml"
    toml.write_text("""[scene]
name = "parallelogram"
t_end = 0.5

[model]
file = "two.urdf"
positions = { ja = 0.4, jb = 0.4 }

[[body]]
name = "bar"
mass = 0.5
inertia = [0.001, 0.004, 0.004]
position = [0.0, 0.0, 0.0]

[[joint]]
name = "pin_a"
type = "revolute"
body1 = "a"
point1 = [0.0, 0.0, -1.0]
body2 = "bar"
point2 = [-0.15, 0.0, 0.0]
axis1 = [0.0, 1.0, 0.0]

[[joint]]
name = "pin_b"
type = "revolute"
body1 = "b"
point1 = [0.0, 0.0, -1.0]
body2 = "bar"
point2 = [0.15, 0.0, 0.0]
axis1 = [0.0, 1.0, 0.0]
""")
    s = tb.load_scene(toml)
    # place the bar where the tips are: pivot a + Ry(0.4) (0, 0, -1), shifted 0.15 m along x
    tip_a = np.array([-math.sin(0.4), 0, -math.cos(0.4)])
    s.body("bar").position = list(tip_a + [0.15, 0, 0])
    res = tb.simulate(s, "mbd", rtol=1e-8, output_times=[0, 0.25, 0.5], t_end=0.5)
    assert res.constraint_violation.max() < 1e-9
    np.testing.assert_allclose(res.joint("ja").coordinates, res.joint("jb").coordinates, atol=1e-7)
    assert abs(res.joint("ja").coordinates[-1, 0] - 0.4) > 0.1  # it swings


def test_command_line_takes_urdf_files(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    write(tmp_path, PENDULUM, "pend.urdf")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", tb.ModelImportWarning)
        assert cli.main(["check", "pend.urdf"]) == 0
        assert "true mobility      1" in capsys.readouterr().out
        assert cli.main(["run", "pend.urdf", "--t-end", "0.1", "-o", "out.csv"]) == 0
        assert cli.main(["check", "missing.urdf"]) == 2
    assert (tmp_path / "out.csv").exists()
