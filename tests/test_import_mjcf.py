"""MJCF import through MuJoCo's compiler, checked against MuJoCo itself.

* accelerations at random states against MuJoCo's mj_forward (its own recursive algorithms) on
  a tree with hinge (with ref), slide, ball and free joints and a body merged into its parent, to
  1e-9 relative (both exact up to rounding: measured 4.7e-15);
* a weld closing joint against MuJoCo on the same bodies merged into one (MuJoCo's welds are
  soft, so the reference is the model without the constraint);
* a parallelogram closed by a connect constraint against its analytic small-swing period;
* the same MJCF run in MuJoCo (RK4) and in twinbody (both paths), side by side, joint
  coordinates in MuJoCo's qpos convention (the hinge's ref and the slide's ref included);
* every refusal by name, with the line.
"""
from __future__ import annotations

import math
import time

import mujoco
import numpy as np
import pytest

import twinbody as tb
from helpers import imported, write_file
from twinbody import _core
from twinbody.importers.tree import quat_matrix
from twinbody.model import compile_scene

TREE = """<mujoco model="tree">
  <option><flag contact="disable"/></option>
  <worldbody>
    <body name="a" pos="0 0 1">
      <joint name="h1" type="hinge" axis="0 1 0" pos="0 0 0.1"/>
      <geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.05"/>
      <body name="b" pos="0.5 0 0" euler="0 0 30">
        <joint name="h2" type="hinge" axis="0 1 1" ref="20"/>
        <geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.05"/>
        <body name="e" pos="0.5 0 0" euler="10 0 30">
          <joint name="s" type="slide" axis="1 0 1" ref="0.1"/>
          <geom type="box" size=".1 .2 .05"/>
          <body name="f" pos="0.2 0.1 0" euler="10 40 30">
            <joint name="ball" type="ball" pos="0.01 0.02 0.03"/>
            <geom type="box" size=".1 .2 .05" pos="0.1 0 0"/>
          </body>
        </body>
      </body>
    </body>
    <body name="c" pos="1 0 1"><freejoint name="free"/>
      <geom type="box" size=".1 .2 .3" pos="0.1 0.2 0.3" euler="10 20 30"/>
      <body name="g" pos="0.1 0 0"><geom type="sphere" size="0.1"/></body>
    </body>
  </worldbody>
</mujoco>
"""


def write(tmp_path, text, name="m.xml"):
    return write_file(tmp_path, text, name)


load = imported


def _random_state(m, d, rng):
    """A random MuJoCo state and the same state as twinbody joint positions and rates (MuJoCo's
    qpos/qvel conventions are the importer's)."""
    positions, rates = {}, {}
    for i in range(m.njnt):
        name, qa, va, jt = m.joint(i).name, m.jnt_qposadr[i], m.jnt_dofadr[i], m.jnt_type[i]
        nq, nv = {0: (7, 6), 1: (4, 3), 2: (1, 1), 3: (1, 1)}[int(jt)]
        q = rng.uniform(-1, 1, nq)
        if nq >= 4:
            q[-4:] /= np.linalg.norm(q[-4:])
        d.qpos[qa:qa + nq] = q
        d.qvel[va:va + nv] = rng.uniform(-1, 1, nv)
        positions[name], rates[name] = list(q), list(d.qvel[va:va + nv])
    return positions, rates


def _mujoco_body_accelerations(m, d, cs):
    """MuJoCo's accelerations at twinbody's body points (the merged centres of mass): the body
    frame's 6D acceleration (mj_objectAcceleration, which carries -gravity) moved to the point."""
    mujoco.mj_rnePostConstraint(m, d)
    out = np.zeros(len(cs.v0))
    for b, name in enumerate(cs.body_names):
        bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)
        acc, vel = np.zeros(6), np.zeros(6)
        mujoco.mj_objectAcceleration(m, d, mujoco.mjtObj.mjOBJ_XBODY, bid, acc, 0)
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_XBODY, bid, vel, 0)
        sq, sv = cs.body_slices(b)
        r, w = cs.q0[sq][:3] - d.xpos[bid], vel[:3]
        lin = acc[3:] + m.opt.gravity + np.cross(acc[:3], r) + np.cross(w, np.cross(w, r))
        out[sv] = np.concatenate([lin, quat_matrix(cs.q0[sq][3:]).T @ acc[:3]])
    return out


def _twinbody_accelerations(scene, positions, rates):
    scene = scene.copy()
    scene.joint_space.set_state(scene, positions, rates)
    cs = compile_scene(scene)
    sys = _core.DaeSystem(cs.model)
    a, _ = sys.accelerations(0.0, cs.q0, cs.v0)
    return cs, a


def test_accelerations_match_mujoco_at_random_states(tmp_path):
    path = write(tmp_path, TREE)
    m = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(m)
    scene = load(path)
    assert [b.name for b in scene.bodies] == ["a", "c", "b", "e", "f"]  # g merged into c
    rng = np.random.default_rng(11)
    for _ in range(3):
        positions, rates = _random_state(m, d, rng)
        cs, a = _twinbody_accelerations(scene, positions, rates)
        mujoco.mj_forward(m, d)
        for b, name in enumerate(cs.body_names):  # the same configuration
            sq, _ = cs.body_slices(b)
            bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)
            R = quat_matrix(cs.q0[sq][3:]) @ scene.joint_space.links[name][1]  # body frame -> MuJoCo's
            np.testing.assert_allclose(R, d.xmat[bid].reshape(3, 3), rtol=0, atol=1e-12)
        ref = _mujoco_body_accelerations(m, d, cs)
        assert np.max(np.abs(a - ref)) <= 1e-9 * np.max(np.abs(ref))


def test_joint_view_in_mujoco_coordinates(tmp_path):
    """At t = 0 res.joint(name).coordinates are MuJoCo's qpos: the file's initial state is qpos0
    (the hinge's ref 20 deg = 0.349 rad, the slide's ref 0.1 m)."""
    scene = load(write(tmp_path, TREE))
    res = tb.simulate(scene, "mbd", rtol=1e-8, output_times=[0.0, 0.01], t_end=0.01)
    assert res.joint("h2").coordinates[0, 0] == pytest.approx(math.radians(20), abs=1e-12)
    assert res.joint("s").coordinates[0, 0] == pytest.approx(0.1, abs=1e-12)
    np.testing.assert_allclose(scene.joint_space.joint_positions(res, "ball")[0], [1, 0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(scene.joint_space.joint_positions(res, "free")[0], [1, 0, 1, 1, 0, 0, 0], atol=1e-12)


WELD = """<mujoco model="weld">
  <option><flag contact="disable"/></option>
  <worldbody>
    <body name="a" pos="0 0 1">
      <joint name="h1" type="hinge" axis="0 1 0"/>
      <geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.05"/>
      {inner}
    </body>
    {outer}
  </worldbody>
  {equality}
</mujoco>
"""
BLOCK = '<geom name="blk" type="box" size=".1 .1 .1" pos="{x} 0 0" euler="0 30 0"/>'


def test_weld_against_mujoco_on_the_merged_model(tmp_path):
    """A free block welded to a pendulum arm moves with it: twinbody's fixed joint (from the weld)
    gives the accelerations MuJoCo computes with the block as part of the arm."""
    welded = write(tmp_path, WELD.format(inner="", outer='<body name="blk" pos="0.5 0 1"><freejoint name="fb"/>'
                                         + BLOCK.format(x=0) + "</body>",
                                         equality='<equality><weld body1="a" body2="blk"/></equality>'), "welded.xml")
    merged = write(tmp_path, WELD.format(inner=BLOCK.format(x=0.5), outer="", equality=""), "merged.xml")
    s = load(welded)
    assert [j.type for j in s.joints] == ["revolute", "fixed"]
    cs = compile_scene(s.joint_space.set_state(s, {"h1": 0.4}, {"h1": 1.5}))
    a, _ = _core.DaeSystem(cs.model).accelerations(0.0, cs.q0, cs.v0)
    m = mujoco.MjModel.from_xml_path(str(merged))
    d = mujoco.MjData(m)
    d.qpos[0], d.qvel[0] = 0.4, 1.5
    mujoco.mj_forward(m, d)
    # the arm's angular acceleration about y (body frame y is the hinge axis)
    assert a[cs.body_slices(0)[1]][4] == pytest.approx(d.qacc[0], rel=1e-9)


PARALLELOGRAM = """<mujoco model="parallelogram">
  <option><flag contact="disable"/></option>
  <worldbody>
    <body name="crank1" pos="0 0 0">
      <joint name="p1" type="hinge" axis="0 1 0"/>
      <geom type="capsule" fromto="0 0 0 0 0 -1" size="0.02" mass="1"/>
      <body name="coupler" pos="0 0 -1">
        <joint name="c1" type="hinge" axis="0 1 0"/>
        <geom type="capsule" fromto="0 0 0 0.4 0 0" size="0.02" mass="0.5"/>
      </body>
    </body>
    <body name="crank2" pos="0.4 0 0">
      <joint name="p2" type="hinge" axis="0 1 0"/>
      <geom type="capsule" fromto="0 0 0 0 0 -1" size="0.02" mass="1"/>
    </body>
  </worldbody>
  <equality><connect body1="coupler" body2="crank2" anchor="0.4 0 0"/></equality>
</mujoco>
"""


def test_connect_closes_a_parallelogram_with_the_analytic_period(tmp_path):
    """Two equal cranks and a coupler closed by a connect: the coupler translates, both cranks turn
    alike, and small swings have the period 2 pi sqrt(I / (g S)) with I = I1 + I2 + m_c L^2 about
    the pivots and S = m1 d1 + m2 d2 + m_c L (the coupler moves as a point mass at the crank tips).
    The capsules' inertias are MuJoCo's (read back from the compiled model)."""
    path = write(tmp_path, PARALLELOGRAM)
    m = mujoco.MjModel.from_xml_path(str(path))
    s = load(path, positions={"p1": 1e-3, "p2": 1e-3, "c1": -1e-3})
    assert s.joints[-1].type == "spherical"
    crank = m.body("crank1")
    I1 = crank.inertia[1] + crank.mass[0] * crank.ipos[2] ** 2  # about the pivot's y axis
    d1 = -crank.ipos[2]
    mc = m.body("coupler").mass[0]
    w = math.sqrt(9.81 * (2 * crank.mass[0] * d1 + mc * 1.0) / (2 * I1 + mc * 1.0))
    T = np.linspace(0, 2.0, 21)
    res = tb.simulate(s, "mbd", rtol=1e-10, output_times=T, t_end=2.0)
    th1, th2 = (res.joint(j).coordinates[:, 0] for j in ("p1", "p2"))
    assert res.constraint_violation.max() < 1e-10
    np.testing.assert_allclose(th1, th2, rtol=0, atol=1e-10)
    np.testing.assert_allclose(res.joint("c1").coordinates[:, 0], -th1, rtol=0, atol=1e-10)
    # small-angle error theta0^2/16 ~ 6e-8 relative, IDA's ~1e-9
    np.testing.assert_allclose(th1, 1e-3 * np.cos(w * T), rtol=0, atol=2e-9)


DOUBLE = """<mujoco model="double">
  <option gravity="0 0 -9.81"><flag contact="disable"/></option>
  <worldbody>
    <body name="l1" pos="0 0 1">
      <joint name="j1" type="hinge" axis="0 1 0" ref="10"/>
      <geom type="capsule" fromto="0 0 0 0.3 0 -0.1" size="0.03"/>
      <body name="l2" pos="0.3 0 -0.1" euler="0 20 0">
        <joint name="j2" type="hinge" axis="0.2 1 0"/>
        <geom type="box" size="0.1 0.03 0.02" pos="0.1 0 0"/>
        <body name="l3" pos="0.2 0 0">
          <joint name="j3" type="slide" axis="1 0 0"/>
          <geom type="sphere" size="0.04"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="m1" joint="j1" gear="2"/>
    <motor name="m3" joint="j3"/>
  </actuator>
</mujoco>
"""
CONTROLS = {"m1": (0.3, 4.0), "m3": (0.2, 7.0)}  # ctrl = A sin(w t)


def _mujoco_run(path, dt, t_out):
    """MuJoCo RK4 at step dt with ctrl sampled at each step's midpoint (second order in dt for the
    time-varying load; the dynamics are fourth order). Returns qpos at t_out and the CPU time."""
    m = mujoco.MjModel.from_xml_path(str(path))
    m.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    m.opt.timestep = dt
    d = mujoco.MjData(m)
    out = [d.qpos.copy()]
    cpu = time.process_time()
    n_per = int(round((t_out[1] - t_out[0]) / dt))
    for _ in range(len(t_out) - 1):
        for _ in range(n_per):
            tm = d.time + dt / 2
            d.ctrl[:] = [A * math.sin(w * tm) for A, w in CONTROLS.values()]
            mujoco.mj_step(m, d)
        out.append(d.qpos.copy())
    return np.array(out), time.process_time() - cpu


def test_the_same_mjcf_in_mujoco_and_twinbody(tmp_path):
    """Gravity and sinusoidal motor controls (gear 2 on j1) over 1 s, joint coordinates in MuJoCo's
    qpos convention (j1's ref 10 deg). MuJoCo RK4 at dt 5e-5 is the reference: its error is at most
    16/15 of its difference to dt 1e-4 (fourth order; measured 6.9e-9 rad). twinbody MBD at rtol
    1e-10: within 1e-6 (IDA's global error, as for the URDF pendulum; measured 5.3e-9); FE: second
    order, 3.6-4.4 times less per halving of its step (measured 9.0e-5 -> 2.2e-5)."""
    path = write(tmp_path, DOUBLE)
    t_out = np.linspace(0, 1.0, 11)
    q_coarse, _ = _mujoco_run(path, 1e-4, t_out)
    q_mj, _ = _mujoco_run(path, 5e-5, t_out)
    assert np.max(np.abs(q_mj - q_coarse)) < 1e-7
    assert q_mj[0, 0] == pytest.approx(math.radians(10))
    s = load(path, controls={an: f"{A!r}*sin({w!r}*t)" for an, (A, w) in CONTROLS.items()})
    assert [a.value for a in s.actuators] == ["2.0*(0.3*sin(4.0*t))", "0.2*sin(7.0*t)"]
    err = {}
    for method, opts in (("mbd", {"rtol": 1e-10}), ("fe", {"dt": 2e-5}), ("fe", {"dt": 1e-5})):
        res = tb.simulate(s, method, output_times=t_out, t_end=1.0, **opts)
        q = np.column_stack([res.joint(j).coordinates[:, 0] for j in ("j1", "j2", "j3")])
        err[(method, *opts.values())] = np.max(np.abs(q - q_mj))
    assert np.ptp(q_mj[:, 0]) > 0.5  # it moves
    assert err[("mbd", 1e-10)] < 1e-6, err
    assert 3.6 < err[("fe", 2e-5)] / err[("fe", 1e-5)] < 4.4, err


def test_refusals_name_the_element_and_line(tmp_path):
    text = """<mujoco model="bad">
  <worldbody>
    <site name="anchor" pos="0 0 0"/>
    <body name="two" pos="0 0 1">
      <joint name="a" type="hinge" axis="1 0 0"/>
      <joint name="b" type="hinge" axis="0 1 0"/>
      <geom type="sphere" size="0.1" contype="0" conaffinity="0"/>
    </body>
    <body name="one" pos="1 0 1">
      <joint name="c" type="hinge" axis="1 0 0"/>
      <geom type="sphere" size="0.1" contype="0" conaffinity="0"/>
      <site name="tip"/>
    </body>
    <geom name="floor" type="plane" size="1 1 0.1" pos="0 0 -0.05"/>
    <body name="ball" pos="0 0 0"><freejoint/><geom name="rock" type="sphere" size="0.1"/></body>
  </worldbody>
  <tendon><spatial name="cable"><site site="anchor"/><site site="tip"/></spatial></tendon>
  <actuator><position name="servo" joint="c" kp="10"/></actuator>
</mujoco>
"""
    with pytest.raises(tb.SceneError) as ei:
        load(write(tmp_path, text))
    msg = str(ei.value)
    lines = text.splitlines()

    def line(frag):
        return next(i for i, ln in enumerate(lines, 1) if frag in ln)

    l_two, l_cable, l_floor, l_servo = (line(f) for f in ('body name="two"', 'name="cable"', 'name="floor"',
                                                          'name="servo"'))
    for frag in (f"<body name='two'> (line {l_two}): has 2 joints (['a', 'b'])",
                 f"<spatial name='cable'> (line {l_cable}): tendons are not supported",
                 f"<position name='servo'> (line {l_servo}): not a plain joint torque",
                 f"<geom name='floor'> (line {l_floor}): touches <geom name='rock'>"):
        assert frag in msg, (frag, msg)
    # without the feedback actuator and the contact, and with one joint per body, it loads
    ok = (text.replace('<joint name="b" type="hinge" axis="0 1 0"/>', "")
          .replace('<tendon><spatial name="cable"><site site="anchor"/><site site="tip"/></spatial></tendon>', "")
          .replace('<geom name="floor" type="plane" size="1 1 0.1" pos="0 0 -0.05"/>', ""))
    with pytest.warns(tb.ModelImportWarning, match=r"actuators \(actuators = 'ignore'\): servo"):
        s = tb.importers.load_mjcf(write(tmp_path, ok), actuators="ignore")
    assert s.actuators == [] and len(s.bodies) == 3


def test_mujoco_compile_errors_and_hostile_xml(tmp_path):
    with pytest.raises(tb.SceneError, match=r"(?s)MuJoCo's compiler refused the file: .*'spinning'.*line 3"):
        load(write(tmp_path, "<mujoco>\n<worldbody>\n<body><joint type='spinning'/></body>\n</worldbody>\n</mujoco>"))
    bomb = '<?xml version="1.0"?>\n<!DOCTYPE m [<!ENTITY a "aaaa">]>\n<mujoco model="&a;"/>'
    with pytest.raises(tb.SceneError, match="refused"):
        tb.load_scene(write(tmp_path, bomb))
    with pytest.raises(tb.SceneError, match=r"controls.nope: no such actuator"):
        load(write(tmp_path, DOUBLE), controls={"nope": 1.0})
    with pytest.raises(tb.SceneError, match=r"gear 2: give its control as a number or an expression"):
        load(write(tmp_path, DOUBLE), controls={"m1": {"ramp": {"t0": 0, "t1": 1, "from": 0, "to": 1}}})


REFS = """<mujoco model="refs"><option><flag contact="disable"/></option><worldbody>
<body name="a" pos="0 0 1"><joint name="h" type="hinge" axis="0 1 0" ref="20"/>
<geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.05"/>
<body name="e" pos="0.5 0 0"><joint name="s" type="slide" axis="1 0 0" ref="0.1"/>
<geom type="box" size=".1 .2 .05"/></body></body></worldbody></mujoco>"""


@pytest.mark.parametrize("method,options,tol", [("mbd", {"rtol": 1e-9}, 1e-9),
                                                ("fe", {"dt": 1e-5}, 1e-7)])
def test_motions_and_state_laws_read_the_files_coordinates(tmp_path, method, options, tol):
    """A hinge with ref = 20 deg and a slide with ref = 0.1 m: the Result reports their coordinates
    in the file's convention (20 deg and 0.1 m at the start), and so do motions and state laws
    read them: motions 20 deg + t and 0.1 + 0.2 t are met from the start without assembling (MBD
    to IDA's tolerance, FE to the penalty rows' deflection, measured 4e-8 rad at dt = 1e-5), and a
    servo -100 (q('s') - 0.1) on the slide is zero at the start (it read 0, giving 10 N, before)."""
    import warnings

    path = write(tmp_path, REFS)
    a0 = math.radians(20.0)
    s = imported(path)
    s.add_motion("mh", "h", f"{a0!r} + t")
    s.add_motion("ms", "s", "0.1 + 0.2*t")
    res = tb.simulate(s, method, t_end=0.5, output_times=np.linspace(0.0, 0.5, 6), **options)
    assert np.max(np.abs(res.joint("h").coordinates[:, 0] - (a0 + res.t))) < tol
    assert np.max(np.abs(res.joint("s").coordinates[:, 0] - (0.1 + 0.2 * res.t))) < tol
    s = imported(path)
    s.add_actuator("servo", "s", "force", "-100*(q('s') - 0.1) - 5*qd('s')")
    with warnings.catch_warnings():
        warnings.simplefilter("error", tb.AssemblyWarning)
        res = tb.simulate(s, method, t_end=1e-3, output_times=[0.0, 1e-3], **options)
    assert res.joint("s").coordinates[0, 0] == pytest.approx(0.1, abs=1e-15)
    assert abs(res.drive("servo")[0]) < 1e-12
