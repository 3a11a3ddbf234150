"""Failure messages with context (point 6 of the reliability issue), provoked one by one: an IDA
failure names time, step size, flag and the largest residuals by body/joint; an FE blow-up names
the joint whose separation grew and the time (also in the results metadata); a redundant
constraint set names the joints. (More detailed checks: test_mbd_errors.py, test_fe_stepper.py,
test_hard_mbd.py.)"""
from __future__ import annotations

import re

import numpy as np
import pytest

import twinbody as tb


def test_ida_failure_names_time_step_flag_and_worst_residuals(time_limit):
    from twinbody.model import compile_scene
    from twinbody.solvers import ida

    s = tb.load_scene("squeezer-testset")
    s.torques[0].value = "0.033*log(0.005 - t)/log(0.005)"   # -inf at 5 ms, NaN after
    with pytest.raises(tb.SceneError, match=r"torque\[0\].value: .* is inf at t = 0.005 s"):
        tb.simulate(s, t_end=0.01)  # refused before the run; the solver, called directly, meets it:
    with time_limit(60), pytest.raises(tb.SolverError) as ei:
        ida.solve(compile_scene(s), t_end=0.01, output_times=np.linspace(0, 0.01, 101))
    msg = str(ei.value)
    m = re.search(r"IDA failed at t = ([0-9.e-]+) s \(step size ([0-9.e+-]+) s, flag (-\d+)", msg)
    assert m, msg
    assert float(m.group(1)) == pytest.approx(0.005, abs=1e-6) and ei.value.time == pytest.approx(0.005, abs=1e-6)
    assert "Largest residual components at t + h: dynamics of body 'K1'" in msg
    assert re.search(r"largest constraint violation: joint '\w+'", msg)
    assert ei.value.partial.t[-1] < 0.005 and ei.value.partial.meta["status"] == "failed"


def test_fe_blow_up_names_joint_and_time():
    from twinbody.solvers import explicit

    plan = explicit.plan("squeezer", kp=1e8)
    with pytest.raises(tb.SolverError) as ei:
        tb.simulate("squeezer", method="fe", kp=1e8, dt=1.5 * plan.critical_dt, allow_unstable=True, t_end=0.01,
                    output_times=np.arange(0, 1e-3, 1e-5))
    e, msg = ei.value, str(ei.value)
    m = re.search(r"went unstable at t = ([0-9.e-]+) s \(step (\d+), dt = ([0-9.e-]+) s\): .*joint '(\w+)' has the "
                  r"largest penalty deflection", msg)
    assert m, msg
    assert float(m.group(1)) == pytest.approx(e.time, rel=1e-5)
    assert m.group(4) == e.partial.meta["fail_joint"] == "E23"
    assert e.partial.meta["fail_time"] == e.time


def test_redundant_constraints_name_the_joints():
    with pytest.raises(tb.SolverError) as ei:
        tb.simulate("bricard", redundant="error", t_end=0.1)
    msg = str(ei.value)
    assert "has redundant constraints" in msg and "rows joint 'j6' row 4" in msg and "joints 'j6'" in msg


def test_large_dense_mbd_run_gets_a_cost_note(capsys):
    """Guard rail (reliability issue, point 5): a large scene forced onto the dense linear solver
    prints a cost note naming the scene, the size and the sparse alternative before it runs."""
    import twinbody as tb

    res = tb.simulate("chain-60", method="mbd", rtol=1e-4, t_end=1e-3, linear_solver="dense")
    err = capsys.readouterr().err
    assert "chain-60" in err and "dense linear solver" in err and "sparse" in err
    assert res.t[-1] == 1e-3
    tb.simulate("chain-60", method="mbd", rtol=1e-4, t_end=1e-3)  # auto picks sparse: no note
    assert "dense linear solver" not in capsys.readouterr().err
