"""State laws (python/twinbody/statelaw.py, cpp/src/state_laws.cpp): drive and force laws that read
joint coordinates and rates, body positions and velocities.

* the grammar and its errors (unknown joints and bodies named with the law's key path);
* the MBD Jacobian's state-law terms against central finite differences of the residual
  (planar and spatial, every formulation), as tests/test_mbd_jacobian.py does for the rest;
* a PD-servoed pendulum on both paths against the linear second-order response for small
  angles, within a bound derived from the small-angle error, and against the nonlinear
  minimal-coordinate equation integrated by scipy at tight tolerance.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

import twinbody as tb
from twinbody import _core
from twinbody.model import FORMULATIONS, compile_scene
from twinbody.timelaw import compile_law

from helpers import check_ida_jacobian, check_jacobian_near_start, sigint_at


# ------------------------------------------------------------------------------- grammar, errors
def test_state_references_compile_to_slots():
    law = compile_law("-800*(q('arm') - 0.3*sin(2*t)) - 40*qd('arm') + q('arm')", state=True)
    assert [r.text() for r in law.refs] == ["q('arm')", "qd('arm')"]  # one slot per distinct quantity
    # the pure-Python evaluator with the slots: -800 (0.1 - 0.3 sin 1) - 40 * 2 + 0.1
    assert law.eval_py(0.5, [0.1, 2.0]) == pytest.approx(-800 * (0.1 - 0.3 * math.sin(1.0)) - 80 + 0.1, rel=1e-15)
    assert compile_law("q('base', 1) + x(\"body3\")", state=True).refs[0].index == 1


@pytest.mark.parametrize("expr,what", [
    ("q(arm)", "takes a quoted name"),
    ("q('arm'", "unexpected end of expression"),
    ("q('arm', 0.5)", "must be an integer"),
    ("x('a', 1)", "unexpected ','"),
    ("q 'arm'", "without parentheses"),
    ("q('a", "unclosed quote"),
    ("+".join(f"x('b{i}')" for i in range(9)), "more than 8 distinct state quantities"),
])
def test_state_reference_syntax_errors(expr, what):
    with pytest.raises(tb.ExpressionError) as e:
        compile_law(expr, "torque[0].value", state=True)
    assert what in str(e.value) and str(e.value).startswith("torque[0].value: bad expression")


def test_a_time_law_cannot_read_the_state():
    with pytest.raises(tb.ExpressionError, match="reads the state, which this law cannot"):
        compile_law("q('arm')")
    with pytest.raises(tb.ExpressionError, match="unknown name 'd'"):
        compile_law("d*2")


def _pendulum(value, *, t_end=2.0) -> tb.Scene:
    """A bar (1 kg, 1 m, I = 1/12 kg m^2) hanging from a revolute joint 'hinge' at its top end,
    at rest at angle 0, with an actuator 'servo' of the given torque law."""
    s = tb.Scene("pd-pendulum", gravity=[0.0, -9.81], t_end=t_end, output_interval=0.01)
    s.add_ground_point("P", [0.0, 0.0])
    s.add_body("bar", mass=1.0, inertia=1.0 / 12.0, position=[0.0, -0.5], points={"top": [0.0, 0.5]})
    s.add_revolute("hinge", "ground", "P", "bar", "top")
    s.add_actuator("servo", "hinge", "torque", value)
    return s


@pytest.mark.parametrize("value,field,what", [
    ("-20*q('hnge')", "actuator[0].value", "no joint is named 'hnge' (joints: 'hinge')"),
    ("vx('barr')", "actuator[0].value", "no body is named 'barr'"),
    ("z('bar')", "actuator[0].value", "a 2-D scene has no z coordinate"),
    ("q('hinge', 1)", "actuator[0].value", "has coordinate 0 only"),
    ("d*2", "actuator[0].value", "unknown name 'd'"),
])
def test_validation_names_what_a_law_reads(value, field, what):
    with pytest.raises(tb.SceneError) as e:
        _pendulum(value).validate()
    assert field in str(e.value) and what in str(e.value)


def test_a_cylindrical_joint_needs_its_coordinate_index():
    s = tb.load_scene("robot")
    s.actuators[0].value = "-100*q('base')"
    with pytest.raises(tb.SceneError, match=r"actuator\[0\].value.*has 2 coordinates: write q\('base', 0\) or "
                                            r"q\('base', 1\)"):
        s.validate()


def test_a_law_of_the_state_has_no_value_of_t_alone():
    from twinbody.timelaw import eval_law, first_nonfinite

    with pytest.raises(tb.ExpressionError, match="reads the state"):
        eval_law(compile_law("q('a')", state=True), 0.0)
    assert first_nonfinite(compile_law("1/q('a')", state=True), 0.0, 1.0) is None  # checked by the solvers


# ------------------------------------------------------------------------------- the MBD Jacobian
def _planar_scene() -> tb.Scene:
    """Every planar reader in nonlinear laws on every drive kind: a torque with a reaction body, a
    joint actuator, both components of a point force (the two bodies of test_mbd_jacobian's scene)."""
    from test_mbd_jacobian import _forces_scene

    s = _forces_scene()
    s.name = "state-forces"
    s.springs.clear()
    s.torques.clear()
    s.forces.clear()
    s.add_torque("tq", "a", "2*sin(q('J0'))*qd('J1') + x('b')^2 - cos(t)", reaction_body="b")
    s.add_actuator("act", "J1", "torque",
                   "-5*(q('J1') - 0.1) - 0.3*qd('J1') + atan2(vy('a'), 1 + omega('b')^2)")
    s.add_force("f", "b", [0.1, 0.05], ["max(vx('b'), 0.2) + exp(-angle('a'))*y('a')",
                                         "sqrt(1 + vy('b')^2)*tanh(qd('J0'))/(2 + abs(x('a')))"])
    return s


def _spatial_scene() -> tb.Scene:
    """The robot with every actuator's law reading the state (translations, rotations and their
    rates, body positions and velocities), a torque and a point force that do too."""
    s = tb.load_scene("robot")
    laws = {"F1Z": "-1e4*(q('base', 0) - 2.3) - 100*qd('base', 0) + 50*z('body3')",
            "L1Z": "-500*(q('base', 1) + 0.5) - 50*qd('base', 1)*vx('body2')",
            "F2Y": "200*sqrt(1 + q('arm', 0)^2) - 30*qd('arm', 0)*cos(q('arm', 1))",
            "L3X": "-40*sin(q('wrist')) - 3*qd('wrist')*(1 + qd('arm', 1)^2) + vy('body1')"}
    for a in s.actuators:
        a.value = laws[a.name]
    s.add_torque("tq", "body3", "10*x('body3')*vz('body2')", reaction_body="body2")
    s.add_force("f", "body3", "P", ["y('body2')*vx('body3')", "-5*qd('base', 1)", "exp(-z('body1'))"])
    return s


@pytest.mark.parametrize("form", list(FORMULATIONS))
def test_planar_state_law_jacobian_matches_finite_differences(form):
    cs = compile_scene(_planar_scene())
    assert cs.model.nprobes == 12  # distinct quantities read, over all laws
    check_jacobian_near_start(cs, FORMULATIONS[form], 11)


@pytest.mark.parametrize("form", list(FORMULATIONS))
def test_spatial_state_law_jacobian_matches_finite_differences(form):
    from twinbody.solvers import ida

    cs = compile_scene(_spatial_scene())
    sys = _core.DaeSystem(cs.model, FORMULATIONS[form], 2.0, 3.0)
    rng = np.random.default_rng(5)
    q, _, _, _ = ida.consistent_state(_core.DaeSystem(cs.model, 0, 0.0, 0.0), cs, 0.0, cs.q0, cs.v0)
    y, yp = rng.normal(size=sys.n), rng.normal(size=sys.n)
    y[:sys.nq] = q + 0.01 * rng.normal(size=sys.nq)
    check_ida_jacobian(sys, 0.7, y, yp, 13.7)


# ------------------------------------------------------------------------------- a PD servo
KP, KD, REF = 20.0, 1.0, 0.05         # N m/rad, N m s/rad, rad
M, ARM, J = 1.0, 0.5, 1.0 / 12.0 + 0.25  # kg, m (pivot to centre), kg m^2 about the pivot
MGL = M * 9.81 * ARM
SERVO = f"-{KP!r}*(q('hinge') - {REF!r}) - {KD!r}*qd('hinge')"


def _linear(t):
    """J th'' + KD th' + (KP + MGL) th = KP REF from rest at 0 (sin th ~ th): the damped step."""
    K = KP + MGL
    sig = KD / (2 * J)
    wd = math.sqrt(K / J - sig * sig)
    ss = KP * REF / K
    return ss * (1 - np.exp(-sig * t) * (np.cos(wd * t) + sig / wd * np.sin(wd * t)))


def _small_angle_bound() -> float:
    """|th - th_linear| <= ||h||_1 max |MGL (th - sin th)|: the nonlinear term is a disturbance
    torque on the linear system, whose impulse response h(t) = exp(-sig t) sin(wd t) / (J wd) has
    the L1 norm computed here; th - sin th <= th^3 / 6, th at most 1.1 x the linear response's peak
    (the difference is below 1e-3 of it: the bound itself)."""
    K = KP + MGL
    sig = KD / (2 * J)
    wd = math.sqrt(K / J - sig * sig)
    h1 = quad(lambda s: abs(math.exp(-sig * s) * math.sin(wd * s)) / (J * wd), 0.0, 60.0, limit=2000)[0]
    th = 1.1 * float(np.max(np.abs(_linear(np.linspace(0.0, 2.0, 4001)))))
    return h1 * MGL * th ** 3 / 6


def _nonlinear(t):
    """The same pendulum in its one minimal coordinate, sin th kept, scipy at 1e-12."""
    def f(_, y):
        return [y[1], (-MGL * math.sin(y[0]) - KP * (y[0] - REF) - KD * y[1]) / J]

    return solve_ivp(f, (0.0, float(t[-1])), [0.0, 0.0], t_eval=t, rtol=1e-12, atol=1e-14, method="DOP853").y


@pytest.mark.parametrize("method,options", [("mbd", {"rtol": 1e-8}), ("fe", {"dt": 1e-4})])
def test_pd_servo_pendulum_follows_the_linear_response(method, options):
    """Both paths against the linear step response within the small-angle bound (4.9e-5 rad; the
    response peaks at 0.063 rad) plus 1e-6 rad for the path's own error, which the second check
    bounds against the nonlinear equation. MBD at rtol 1e-8: 1e-6 rad, 1e-5 rad/s (measured
    1.5e-8 rad, 1.3e-7 rad/s). FE at dt = 1e-4 s: the central difference's phase error
    ~ th w T (w dt)^2 / 24 = 3e-8 rad (w = 8.6 rad/s, T = 2 s) plus the angle the joint's penalty
    deflection e allows, e / ARM (measured 5.1e-8 rad with e = 1.5e-7 m); the rates also carry the
    penalty mode the torque step at t = 0 rings, at most w_pen e / ARM with w_pen < 2 / dt (the
    stability limit; measured 6.6e-5 rad/s, halving with dt)."""
    res = tb.simulate(_pendulum(SERVO), method=method, **options)
    th = res.joint("hinge").coordinates[:, 0]
    bound = _small_angle_bound()
    assert 1e-5 < bound < 1e-4
    assert np.max(np.abs(th - _linear(res.t))) < bound + 1e-6
    ref = _nonlinear(res.t)
    e = float(np.max(res.joint("hinge").violation))
    tol_q, tol_v = (1e-6, 1e-5) if method == "mbd" else (1e-7 + e / ARM, 2 / options["dt"] * e / ARM)
    assert tol_q <= 1e-6
    assert np.max(np.abs(th - ref[0])) < tol_q
    assert np.max(np.abs(res.joint("hinge").coordinate_rates[:, 0] - ref[1])) < tol_v
    # the servo torque reported is the law at the output's state
    assert np.max(np.abs(res.drive("servo") - (-KP * (ref[0] - REF) - KD * ref[1]))) < KP * tol_q + KD * tol_v
    # the servo's work is drive work: the energy balance holds (K + V - W constant)
    e = res.energy
    bal = e.kinetic + e.potential - e.work + e.dissipated + e.penalty
    assert np.max(np.abs(bal - bal[0])) < 1e-5 * MGL


# ------------------------------------------------------------------------------- robot-servo
@pytest.fixture(scope="module")
def robot_oracle():
    from oracles import robot

    return robot


@pytest.mark.parametrize("method,options", [("mbd", {"rtol": 1e-8}), ("fe", {"dt": 3.75e-5})])
def test_robot_servo_tracks_the_benchmark_with_the_papers_forces(method, options, robot_oracle):
    """The built-in robot-servo (tools/derive_robot_servo.py): PD servos (critically damped at
    w = 100 rad/s, no feed-forward) tracking the benchmark's joint trajectories.

    Tracking: a PD loop holds the coordinate off its reference by the force it must produce over
    its stiffness, |e| ~ |F| / kp, without overshoot (critically or over-damped): each error within
    1.05 max|F_paper| / kp (5 % for the coupling between the loops; measured 1.27e-3 m, 9.3e-6 rad,
    4.1e-4 m, 1.5e-3 rad, each equal to that ratio within 0.3 %).

    Forces: the servos produce the paper's forces except while they catch up with a jump (t = 0,
    0.5, 1.5 s: the loop's error decays as exp(-w s)(1 + w s)): beyond s = 0.1 s (w s = 10) of each
    jump, within 5e-4 of the jump (the transient left) plus 2e-3 of the largest force (the
    configuration the tracking error offsets, |e| / 1 m or rad <= 1.5e-3). Measured: MBD 0.84 N,
    0.22 N m, 0.42 N, 0.032 N m; FE 2.2 N, 0.48 N m, 0.42 N, 0.055 N m."""
    t = np.linspace(0.0, 2.0, 41)
    res = tb.simulate("robot-servo", method=method, output_times=t, **options)
    names = ("F1Z", "L1Z", "F2Y", "L3X")
    paper = robot_oracle.drive_laws(res.t)[:, [0, 1, 2, 4]]
    servo = np.stack([res.drive(n) for n in names], axis=1)
    scene = tb.load_scene("robot-servo")
    kp = [float(a.value["piecewise"][0][1].split("*")[0].lstrip("-")) for a in scene.actuators]
    sol = robot_oracle.solve(res.t[::4])
    q = np.stack([res.joint("base").coordinates[::4, 0], res.joint("base").coordinates[::4, 1],
                  res.joint("arm").coordinates[::4, 0], res.joint("wrist").coordinates[::4, 0]], axis=1)
    err = np.max(np.abs(q - sol.q[:, [0, 1, 2, 4]]), axis=0)
    assert np.all(err <= 1.05 * np.max(np.abs(paper), axis=0) / np.asarray(kp)), err
    settled = ~np.any([(res.t >= b) & (res.t < b + 0.1) for b in (0.0, 0.5, 1.5)], axis=0)
    jumps = np.max(np.abs(np.diff(robot_oracle.drive_laws(np.array([0.0, 0.5, 1.5]))[:, [0, 1, 2, 4]], axis=0,
                                  prepend=0.0)), axis=0)
    bound = 5e-4 * jumps + 2e-3 * np.max(np.abs(paper), axis=0)
    assert np.all(np.max(np.abs(servo - paper)[settled], axis=0) <= bound)


# ------------------------------------------------------------------------------- Simulation
def test_python_loop_equals_the_state_law_bitwise_on_fe():
    """A controller in Python that reads the state every step and sets an input equals the same
    law written as a state law, bit for bit: both sample at every step (the loop reads q_n from
    sim.state after step n and sets the input for kick n; the stepper's law reads q_n for F_n), the
    same IEEE operations in the same order (-20 (q - 0.05)). A law of q only: the stepper's laws
    read the predicted v~_n, which the loop does not see (it reads v_n, which needs F_n). The
    positions are equal bit for bit; the velocities of a row are reported before the loop's set
    (v_n with the input held through t_n), off by the half kick dt/2 |du| / I of the input's change
    du = 20 |dq| per step, I = 1/12 kg m^2 the bar's own inertia (the kick acts on the free body):
    the undamped loop's rate is at most th_ss w (th_ss = 20 0.05 / (20 + MGL), w^2 = (20 + MGL) / J),
    10 % margin (measured 4.16e-7 rad/s, the bound 4.6e-7)."""
    dt, n = 1e-4, 3000
    law = tb.simulate(_pendulum("-20*(q('hinge') - 0.05)", t_end=n * dt), method="fe", dt=dt,
                      output_times=np.arange(0, n + 1, 100) * dt)
    sim = tb.Simulation(_pendulum({"input": 0.0}), method="fe", dt=dt)
    assert sim.inputs == ["servo"]
    for _ in range(n):
        sim.set_input("servo", -20 * (sim.state.q("hinge") - 0.05))
        sim.step(1)
    loop = sim.result()
    assert len(loop.t) == n + 1
    assert np.array_equal(loop.q[::100], law.q)
    th_ss = 20 * 0.05 / (20 + MGL)
    rate = 1.1 * th_ss * math.sqrt((20 + MGL) / J)
    assert np.max(np.abs(loop.v[::100] - law.v)) < 0.5 * dt * 20 * rate * dt * 12.0


def test_sampled_controller_on_both_paths():
    """A PD controller sampled every 10 ms (zero-order hold), in a Python loop on both paths: the
    MBD run restarts IDA at every set (100 restarts), its hold switching at the sample times; the
    FE run applies a set from kick n, which begins dt/2 before t_n. Each switch du is then an
    impulse du dt/2 early, moving the angle by at most du dt/2 / (J wd) (the impulse response's
    peak): the runs agree within that sum plus the paths' own errors (1e-6 rad, as in the PD test
    above; measured 1.9e-5 rad against a bound of about 5e-5)."""
    runs = {}
    for method, opts in (("mbd", {"rtol": 1e-8}), ("fe", {"dt": 1e-4})):
        sim = tb.Simulation(_pendulum({"input": 0.0}), method=method, **opts)
        for k in range(1, 101):
            st = sim.state
            sim.set_input("servo", -KP * (st.q("hinge") - REF) - KD * st.qd("hinge"))
            sim.advance(to=0.01 * k)
        runs[method] = sim.result()
        if method == "mbd":
            assert sim.restarts == 100
    a, b = runs["mbd"], runs["fe"]
    assert np.allclose(a.t, b.t, rtol=0, atol=1e-12) and len(a.t) == 101
    wd = math.sqrt((KP + MGL) / J - (KD / (2 * J)) ** 2)
    du = np.abs(np.diff(b.drive("servo")[1:]))  # the switches after the first (at t0: the start itself)
    bound = float(np.sum(du)) * 0.5e-4 / (J * wd) + 1e-6
    assert np.max(np.abs(a.joint("hinge").coordinates - b.joint("hinge").coordinates)) < bound < 1e-4
    # the steady state of the sampled loop: the continuous law's KP REF / (KP + MGL) (sampling at
    # 10 ms against the loop's 0.7 s period changes no static gain)
    assert b.joint("hinge").coordinates[-1, 0] == pytest.approx(KP * REF / (KP + MGL), abs=0.01)


def test_simulation_errors_name_what_to_do():
    sim = tb.Simulation(_pendulum({"input": 0.0}), method="mbd")
    with pytest.raises(tb.SolverError, match="'motor' is not an input.*'servo'"):
        sim.set_input("motor", 1.0)
    with pytest.raises(tb.SolverError, match="advance\\(to=t\\)"):
        sim.step(3)
    sim.advance(to=0.1)
    with pytest.raises(tb.SolverError, match="not before the current time"):
        sim.advance(to=0.05)
    with pytest.raises(tb.SceneError, match=r"force\[0\].value\[0\].*input .* drives a torque or an actuator"):
        s = _pendulum(0.0)
        s.add_force("f", "bar", "top", [{"input": 1.0}, 0.0])
        s.validate()


def test_simulation_streams_and_stops_on_ctrl_c(tmp_path):
    """output=: the rows on disk equal result(); Ctrl-C in a long advance raises RunInterrupted
    with the rows so far (and the row where it stopped) in .partial and on disk."""
    import os
    import signal
    import threading

    from twinbody.stream import RunInterrupted

    sim = tb.Simulation(_pendulum(SERVO), method="mbd", output=tmp_path / "s.h5", flush_seconds=0.0)
    for k in range(1, 6):
        sim.advance(to=0.1 * k)
    res = sim.result()
    sim.close()
    back = tb.Result.load(tmp_path / "s.h5")
    assert np.array_equal(back.t, res.t) and np.array_equal(back.q, res.q) and len(back.t) == 6

    sim = tb.Simulation(_pendulum(SERVO), method="fe", dt=1e-7, output=tmp_path / "i.h5", flush_seconds=0.0)
    timer = threading.Timer(0.5, lambda: os.kill(os.getpid(), signal.SIGINT))
    timer.start()
    try:
        with pytest.raises(RunInterrupted) as ei:
            sim.advance(to=100.0)
    finally:
        timer.cancel()
    e = ei.value
    assert e.partial.meta["status"] == "interrupted" and 0 < e.time < 100.0 and len(e.partial.t) == 2
    sim.close()
    back = tb.Result.load(tmp_path / "i.h5")
    assert np.array_equal(back.t, e.partial.t)


@pytest.mark.parametrize("method,opts,held", [("mbd", {}, [1, 2, 3, 4, 5, 5]), ("fe", {"dt": 1e-4}, [1, 1, 2, 3, 4, 5])])
def test_held_inputs_are_a_stored_column(tmp_path, method, opts, held):
    """The inputs held at each row are stored (in memory and in the file), so the drive values a
    Result derives lazily are the held ones, also read back from the file in a fresh Result (whose
    model, compiled from the scene's text, starts from the scene's input 0). Input k set before
    advance k: the MBD row at the set's time is the restart's (the new input), the FE row keeps
    the input its a_n was stepped with (the set acts from the kick at t_n on), except at t0."""
    import h5py

    path = tmp_path / f"{method}.h5"
    sim = tb.Simulation(_pendulum({"input": 0.0}), method=method, output=path, flush_seconds=0.0, **opts)
    for k in range(1, 6):
        sim.set_input("servo", float(k))
        sim.advance(to=0.1 * k)
    res = sim.result()
    sim.close()
    assert np.array_equal(res.drive("servo"), held)
    with h5py.File(path) as f:
        assert np.array_equal(f["inputs"][:, 0], held)
    with tb.Result.open(path) as back:
        assert back.file_backed and np.array_equal(np.asarray(back.drive_values)[:, 0], held)


def test_a_run_with_inputs_keeps_them_in_its_file_and_resumes(tmp_path):
    """simulate() holds a scene's inputs at their values: the file's inputs column, keep='file'
    and a resume after Ctrl-C (the column copied and continued) give the uninterrupted run's rows
    bit for bit (FE), with the drive at the input's value."""
    import h5py

    from twinbody.stream import RunInterrupted

    scene = _pendulum({"input": 2.5}, t_end=0.05)
    scene.output_interval = 1e-4  # 500 rows: progress is called about 100 times
    out = tmp_path / "r.h5"
    with pytest.raises(RunInterrupted):
        tb.simulate(scene, method="fe", dt=1e-5, output=out, keep="file", progress=sigint_at(30))
    res = tb.resume(out, keep="file")
    ref = tb.simulate(scene, method="fe", dt=1e-5)
    assert res.file_backed and np.array_equal(np.asarray(res.q), ref.q)
    assert np.all(np.asarray(res.drive_values) == 2.5)
    res.close()
    with h5py.File(out) as f:
        assert f["inputs"].shape == (len(ref.t), 1) and np.all(f["inputs"][:] == 2.5)


# ------------------------------------------------------------------------------- planar prismatic
SK, SC, SM = 60.0, 1.2, 1.5          # N/m, N s/m, kg
SQ0, SV0 = 0.05, 0.2                  # m, m/s along the axis
SAXIS = (math.cos(math.pi / 6), math.sin(math.pi / 6))


def _slider(law=None) -> tb.Scene:
    """A slider on a planar prismatic joint to the ground along 30 degrees, pushed back along the
    axis by a force that reads the joint's translation and rate: a damped oscillator in q."""
    s = tb.Scene("slider-servo", gravity=[0.0, 0.0], t_end=2.0)
    s.add_ground_point("O", [0.0, 0.0])
    s.add_body("s", mass=SM, inertia=0.01, position=[SQ0 * SAXIS[0], SQ0 * SAXIS[1]],
               velocity=[SV0 * SAXIS[0], SV0 * SAXIS[1]])
    s.add_joint("rail", "prismatic", "ground", "s", point1="O", point2="centre", axis=list(SAXIS))
    f = law or f"-({SK!r}*q('rail') + {SC!r}*qd('rail'))"
    s.add_force("push", "s", "centre", [f"({f})*{SAXIS[0]!r}", f"({f})*{SAXIS[1]!r}"])
    return s


def _damped(t):
    """m q'' + c q' + k q = 0 from (q0, v0): q and q' in closed form."""
    sig, w0 = SC / (2 * SM), math.sqrt(SK / SM)
    wd = math.sqrt(w0 * w0 - sig * sig)
    a, b = SQ0, (SV0 + sig * SQ0) / wd
    e = np.exp(-sig * t)
    q = e * (a * np.cos(wd * t) + b * np.sin(wd * t))
    qd = -sig * q + e * (-a * wd * np.sin(wd * t) + b * wd * np.cos(wd * t))
    return q, qd


@pytest.mark.parametrize("method,options,tol", [
    # MBD at rtol 1e-10: 200 rtol x the amplitude (measured 3.7e-11 m)
    ("mbd", {"rtol": 1e-10, "atol": 1e-12}, 1e-9),
    # FE, dt = 1e-4 s: the phase error q0 w T (w dt)^2 / 24 = 1.1e-8 m (w = 6.3 rad/s, T = 2 s;
    # measured 5.5e-9 m, 1.4e-9 m at dt / 2: dt^2); the axis holds no penalty row; a 10x margin
    ("fe", {"dt": 1e-4}, 1.1e-7),
])
def test_planar_prismatic_translation_in_a_state_law(method, options, tol):
    """q('rail') and qd('rail') of a planar prismatic joint read its translation along the axis
    (what res.joint(name).coordinates reports) and its rate: the slider is the closed-form damped
    oscillator (MBD to IDA's tolerance; FE to the scheme's O(dt^2) bound), in q and in q' (the
    rate's bound: that bound times 10 w, w = 6.3 rad/s)."""
    res = tb.simulate(_slider(), method=method, output_times=np.linspace(0.0, 2.0, 41), **options)
    q, qd = _damped(res.t)
    c = res.joint("rail").coordinates[:, 0]
    assert np.max(np.abs(c - q)) < tol
    assert np.max(np.abs(res.joint("rail").coordinate_rates[:, 0] - qd)) < 10 * tol * math.sqrt(SK / SM)


def _prismatic_jacobian_scene() -> tb.Scene:
    """A slider on a planar prismatic joint on a swinging arm (the axis turns with the arm: the rate
    has the w0 n . d part), laws on a torque and a force reading its translation and rate."""
    s = tb.Scene("slide-on-arm", gravity=[0.0, -9.81], t_end=1.0)
    s.add_ground_point("O", [0.0, 0.0])
    s.add_body("arm", mass=2.0, inertia=0.2, position=[0.5, 0.0], angle=0.2, points={"o": [-0.5, 0.0]})
    s.add_body("s", mass=0.5, inertia=0.01, position=[0.7, 0.1], angle=0.2)
    s.add_revolute("pin", "ground", "O", "arm", "o")
    s.add_joint("p", "prismatic", "arm", "s", point1=[0.0, 0.1], point2="centre", axis1=[1.0, 0.0])
    s.add_torque("tq", "arm", "-3*q('p')*qd('p') + sin(q('p'))", reaction_body="s")
    s.add_force("f", "s", "centre", ["-40*q('p') - qd('p')^3", "2*qd('p')*q('pin')"])
    return s


@pytest.mark.parametrize("form", list(FORMULATIONS))
def test_planar_prismatic_probe_jacobian_matches_finite_differences(form):
    check_jacobian_near_start(compile_scene(_prismatic_jacobian_scene()), FORMULATIONS[form], 23)
