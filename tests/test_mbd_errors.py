"""Failures of the MBD path: each raises the package's own error with a message that says where
and what (the scene-file errors are in test_scene.py)."""
from __future__ import annotations

import re

import numpy as np
import pytest

import twinbody as tb
from twinbody import _core
from twinbody.model import compile_scene
from twinbody.solvers import ida

GRID = [k / 10000 for k in range(301)]
JOINTS = ["O", "F", "E23", "E34", "E36", "G", "H", "A5", "A7", "B"]


def _initial_worst_joints(scene):
    """Joints with the largest initial violation (ties: all of them), and that violation."""
    cs = compile_scene(scene)
    C = _core.DaeSystem(cs.model, 0, 0.0, 0.0).constraints(cs.q0)
    v = {name: np.max(np.abs(C[r0:r0 + n])) for name, (r0, n) in zip(cs.joint_names, cs.joint_rows)}
    top = max(v.values())
    return [k for k, x in v.items() if x >= top * (1 - 1e-9)], top


@pytest.mark.parametrize("edit", ["ground point A 5 m away", "K5's point G 1 m out"])
def test_assembly_error_names_the_joint(edit):
    """A configuration no motion of the bodies can close: AssemblyError naming the joint that is
    still violated most after the Newton projection, and the one violated most at first."""
    scene = tb.load_scene("squeezer-testset")
    if edit.startswith("ground"):
        scene.ground_points["A"] = [5.0, 5.0]
    else:
        scene.body("K5").points["G"] = [1.0, 0.0]
    worst0, val0 = _initial_worst_joints(scene)
    with pytest.raises(tb.AssemblyError) as ei:
        tb.simulate(scene, t_end=0.001)
    msg = str(ei.value)
    m = re.search(r"joint '(\w+)' is still violated by ([0-9.e+-]+) m", msg)
    assert m and m.group(1) in JOINTS and float(m.group(2)) > 1e-3, msg
    m0 = re.search(r"initially the worst was joint '(\w+)', ([0-9.e+-]+) m", msg)
    assert m0 and m0.group(1) in worst0 and m0.group(2) == f"{val0:.3g}", (msg, worst0)
    assert "t = 0 s" in msg


def test_body_far_away_is_refused_then_assembled_when_accepted():
    """Moving one body 7.1 m away (K5 to (5, 5) on a mechanism of 6.4 m, as measured by
    constraints.length_scale) is refused by default: more than assembly.RAISE_SHARE of the scene's size.
    Accepted, positions enter the constraints linearly, so the mass-weighted projection puts K5
    back where the mechanism holds it, and the Result's meta says by how much it moved."""
    scene = tb.load_scene("squeezer-testset")
    original = np.array(scene.body("K5").position)
    scene.body("K5").position = [5.0, 5.0]
    with pytest.raises(tb.AssemblyError, match=r"joints 'A5' .*, 'G' .* open.*body 'K5' by 7\.1 m"):
        tb.simulate(scene, t_end=1e-4, output_times=[0.0])
    with pytest.warns(tb.AssemblyWarning, match="moved body 'K5'"):
        res = tb.simulate(scene, t_end=1e-4, output_times=[0.0], assembly="accept")
    assert res.constraint_violation[0] < 1e-12
    assert np.max(np.abs(res.body("K5").position[0] - original)) < 1e-12
    moved = res.meta["assembly"]["moved"]
    assert list(moved) == ["K5"]
    assert moved["K5"]["translation"] == pytest.approx(np.linalg.norm([5.0, 5.0] - original), rel=1e-12)


@pytest.fixture(scope="module")
def nan_failure(time_limit):
    """A drive law that is 0.033 N m up to t = 0.00995 s and NaN after (sqrt of a negative number):
    IDA cannot step past 0.00995 s. The time lies between two outputs, so the last output IDA reaches
    is 0.0099 s on any build (a law that fails at an output time, 0.01 s, is reached exactly or not
    by the last bits). (Without a minimum step IDA used to loop for ever there, taking
    steps too small to change t; solvers/ida.py now sets one.)"""
    scene = tb.load_scene("squeezer-testset")
    scene.torques[0].value = "0.033 + 0*sqrt(0.01 - t)"
    with pytest.raises(tb.SceneError, match=r"torque\[0\].value: .* is nan at t = 0.01"):
        tb.simulate(scene)  # refused before the run (Scene.check_laws); the solver itself, called
    scene.torques[0].value = "0.033 + 0*sqrt(0.00995 - t)"  # directly, meets the NaN state
    with time_limit(60), pytest.raises(tb.SolverError) as ei:
        ida.solve(compile_scene(scene), rtol=1e-8, output_times=GRID)
    return ei.value


def test_solver_error_message(nan_failure):
    e, msg = nan_failure, str(nan_failure)
    assert e.time == pytest.approx(0.00995, abs=1e-12)
    assert "IDA failed at t = 0.00995 s" in msg
    h = float(re.search(r"step size ([0-9.e+-]+) s", msg).group(1))
    assert 0 < h < 1e-12                                   # IDA shrank its step to nothing
    assert re.search(r"flag -\d+: ", msg)
    assert "formulation 'ggl', rtol 1e-08" in msg
    # worst components by name: the NaN enters through the drive on K1 (and the work integral)
    worst = msg.split("Largest residual components at t + h: ")[1].split(";")[0]
    assert worst.startswith("dynamics of body 'K1' omega (nan)"), worst
    m = re.search(r"largest constraint violation: joint '(\w+)' \(([0-9.e+-]+) m\)", msg)
    assert m and m.group(1) in JOINTS and float(m.group(2)) < 1e-9
    assert "results up to t = 0.0099 s are in .partial" in msg


def test_solver_error_partial_result(mbd_run, nan_failure):
    """.partial holds every output up to the failure, equal to the run of the plain constant
    torque (the law is exactly 0.033 before 0.00995 s)."""
    p = nan_failure.partial
    assert isinstance(p, tb.Result)
    assert p.meta["status"] == "failed" and p.meta["scene"] == "squeezer-testset"
    assert p.t[0] == 0.0 and p.t[-1] == 0.0099 and len(p.t) == 100
    ok = mbd_run("squeezer-testset", output_times=tuple(GRID), rtol=1e-8)
    assert np.array_equal(p.t, ok.t[:100])
    assert np.max(np.abs(p.q - ok.q[:100])) < 1e-12
    assert np.max(np.abs(p.joint("B").force - ok.joint("B").force[:100])) < 1e-9
    assert p.stats["steps"] > 0


def test_solver_error_impossible_tolerance(time_limit):
    """rtol 1e-16 cannot be met in double precision (the machine epsilon is 2.2e-16): refused before
    IDA starts. (Handed to IDA, it failed at t = 0 on one build and crawled to 0.027 s in a minute on
    another: the outcome depended on the last bits.) 1e-12 is accepted: the pendulum runs at it."""
    with time_limit(60), pytest.raises(tb.SolverError, match=r"rtol 1e-16 is below what double-precision .* "
                                                              r"use rtol >= 2.2e-14"):
        tb.simulate("squeezer-testset", rtol=1e-16)
    assert tb.simulate("squeezer-testset", rtol=1e-12, t_end=1e-4).meta["status"] == "ok"


@pytest.mark.parametrize("kwargs,match", [
    (dict(formulation="index2"), r"unknown formulation 'index2'; choose one of \['ggl', 'index1', 'index3'\]"),
    (dict(method="rk4"), r"unknown method 'rk4'"),
    (dict(linear_solver="lu"), r"unknown linear_solver 'lu'"),
    (dict(rtol=0.0), r"rtol must be a positive number"),
    (dict(rtol=float("nan")), r"rtol must be a positive number"),
    (dict(t_end=-1.0), r"t_end must be a finite number of seconds > 0, got -1.0"),
    (dict(t_end=float("inf")), r"t_end must be a finite number of seconds > 0, got inf"),
    (dict(output_times=[0.0, 0.05]), r"output_times must lie in \[0, 0.03\] s"),
    (dict(output_times=[-0.001, 0.01]), r"output_times must lie in \[0, 0.03\] s"),
    (dict(output_times=[0.0, 0.02], t_end=0.01), r"output_times must lie in \[0, 0.01\] s"),
    (dict(output_times=[[0.0, 0.01]]), r"output_times must be a 1-D list of finite times"),
    (dict(output_times=[0.0, float("nan")]), r"output_times must be a 1-D list of finite times"),
])
def test_bad_options(kwargs, match):
    with pytest.raises(tb.SolverError, match=match):
        tb.simulate("squeezer-testset", **kwargs)


def test_errors_are_twinbody_errors():
    assert issubclass(tb.SceneError, tb.TwinbodyError) and issubclass(tb.SceneError, ValueError)
    assert issubclass(tb.SolverError, tb.TwinbodyError) and issubclass(tb.SolverError, RuntimeError)
    assert issubclass(tb.AssemblyError, tb.TwinbodyError)
    assert issubclass(tb.ExpressionError, tb.SceneError)


def test_unknown_names_in_a_result(mbd_run):
    res = mbd_run("squeezer-testset", output_times=(0.0,), t_end=1e-4, rtol=1e-8, formulation="ggl")
    for view, name in ((res.body, "K9"), (res.joint, "E"), (res.spring, "D"), (res.drive, "motor")):
        with pytest.raises(tb.TwinbodyError, match=f"named '{name}'"):
            view(name)


def test_errors_pickle_with_their_attributes():
    """Errors cross process pools and Dask (twinbody.sweep): their time, partial Result and key
    path must survive pickling, not only the message."""
    import pickle

    from twinbody.errors import SceneError, SolverError

    try:
        # 1.5 x the critical step (5.66e-6 s at kp = 1e8): blows up at 6.8e-5 s (tests/test_fe_squeezer.py)
        tb.simulate("squeezer", method="fe", kp=1e8, dt=8.5e-6, allow_unstable=True, t_end=0.01)
        raise AssertionError("expected a blow-up")
    except SolverError as e:
        err = e
    back = pickle.loads(pickle.dumps(err))
    assert type(back) is SolverError and str(back) == str(err) and back.time == err.time > 0
    assert np.array_equal(back.partial.t, err.partial.t) and len(back.partial.t) > 0
    s = SceneError("must be > 0", path="body[2].mass", file="x.toml")
    back = pickle.loads(pickle.dumps(s))
    assert (str(back), back.key_path, back.file) == ("x.toml: body[2].mass: must be > 0", "body[2].mass", "x.toml")
    r = tb.simulate("pendulum", t_end=0.1)
    e = pickle.loads(pickle.dumps(SolverError("stalled", time=0.05, partial=r)))
    assert e.time == 0.05 and np.array_equal(e.partial.q, r.q)


def test_energy_balance_check_refuses_a_wrong_answer(tmp_path):
    """The squeezer (0.5 s) on index-3 at rtol 1e-6: its velocities are not error-controlled, so the
    energy balance K + V - W + D drifts (seen: 0.15 to 0.34 of the energy scale, by build and output
    grid) and the crank angle at 0.5 s is far off the oracle's (tests/oracles/andrews.py, DOP853 at
    1e-12: seen 85 rad off, where GGL at the same rtol is 0.08 rad off). Asserted: the answer is
    wrong (more than 10x GGL's error), and the check refuses it, because its drift is above
    ENERGY_RAISE (0.05 of the energy scale): a SolverError naming the formulation, with the whole
    run in .partial and in the streamed file; energy='warn' returns it with an AccuracyWarning. GGL
    says nothing: its drift (seen 1.8e-4) is below the warning level, 0.01."""
    import warnings

    from oracles import andrews as ao
    from twinbody.solvers import ida

    beta = ao.solve([k / 100 for k in range(51)], switch_off=0.1).phi[-1, 0]  # the paper scenario's outputs: one oracle run for both tests
    out = tmp_path / "run.h5"
    with pytest.raises(tb.SolverError, match="formulation 'index3'.*energy balance") as e:
        tb.simulate("squeezer", rtol=1e-6, formulation="index3", output=out)
    part = e.value.partial
    streamed = tb.Result.load(out)  # the streamed file: every output, marked failed with the message
    assert streamed.meta["status"] == "failed" and "energy balance" in streamed.meta["error"]
    assert np.array_equal(streamed.q, part.q)
    assert part.t[-1] == pytest.approx(0.5) and part.stats["energy_balance_error"] > ida.ENERGY_RAISE
    assert part.meta["status"] == "failed" and e.value.time == part.stats["energy_balance_worst_time"]
    with pytest.warns(tb.AccuracyWarning, match="index-3"):
        r = tb.simulate("squeezer", rtol=1e-6, formulation="index3", energy="warn")
    assert r.stats["energy_balance_error"] == part.stats["energy_balance_error"]
    with warnings.catch_warnings():
        warnings.simplefilter("error", tb.AccuracyWarning)
        g = tb.simulate("squeezer", rtol=1e-6)
    assert 0 < g.stats["energy_balance_error"] < ida.ENERGY_WARN
    err3, errg = abs(r.body("K1").angle[-1] - beta), abs(g.body("K1").angle[-1] - beta)
    assert err3 > 10 * errg, (err3, errg)


def test_energy_check_off_derives_nothing():
    """energy='off': no check (the index-3 run above that 'raise' refuses returns), no
    energy_balance_* stats, the same motion bit for bit as energy='warn' (the check only reads the
    rows), and the balance still derived when read: its drift the one the check measures."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", tb.AccuracyWarning)
        w = tb.simulate("squeezer", rtol=1e-6, formulation="index3", energy="warn", t_end=0.2)
    off = tb.simulate("squeezer", rtol=1e-6, formulation="index3", energy="off", t_end=0.2)
    assert not any(k.startswith("energy_balance") for k in off.stats)
    assert np.array_equal(off.q, w.q) and np.array_equal(off.v, w.v)
    bal = off.energy.balance
    e = off.energy
    scale = (np.max(np.abs(e.kinetic)) + np.max(np.abs(e.potential - e.potential[0])) + np.max(np.abs(e.work))
             + np.max(np.abs(e.dissipated)))
    assert np.max(np.abs(bal - bal[0])) / scale == w.stats["energy_balance_error"]


@pytest.mark.parametrize("method,option,hint", [("mbd", "tolerance", ""), ("mbd", "rtl", " ('rtl': did you mean 'rtol'?)"),
                                                ("fe", "time_step", "")])
def test_unknown_options_list_the_valid_ones(method, option, hint):
    """Issue 18: an unknown option gave "TypeError: solve() got an unexpected keyword argument
    'tolerance'"; now a SolverError that names it, suggests a near one and lists the valid ones."""
    from twinbody.solvers.simulate import solver_options

    with pytest.raises(tb.SolverError) as e:
        tb.simulate("squeezer-testset", method=method, **{option: 1e-6})
    msg = str(e.value)
    assert msg.startswith(f"unknown option {option!r} for method {method!r}{hint}; its options: ")
    assert all(o in msg for o in solver_options(method)) and ("rtol" in msg) == (method == "mbd")
