"""The step counter of the MBD path (StepCounter in cpp/include/twinbody/dae.hpp infers accepted
steps from the times IDA evaluates the residual at) against IDA itself: the same problem driven
through scikit-sundae in 'onestep' mode returns once per internal step, so counting returns
counts IDA's steps; IDA's own residual and Jacobian evaluation counts (nfev, njev) are checked too.

The reference is built directly on a DaeSystem, as solvers/ida.py does (consistent start, same
tolerances, tstop at every breakpoint and a restart after a jump), with scikit-sundae's defaults
otherwise. IDA's first step is 0.001 x the first output time when the initial derivatives do not
limit it (index 3), so the twinbody runs ask for a single output at t_end, the reference's first
target too. Measured: 2163 (GGL), 1476 (index 1), 795 (index 3), 23842 (squeezer to 0.15 s).
"""
from __future__ import annotations

import numpy as np
import pytest
import sksundae

import twinbody as tb
from twinbody import _core
from twinbody.model import FORMULATIONS, compile_scene
from twinbody.solvers import ida


def onestep_reference(scene: str, *, rtol: float, formulation: str, t_end: float | None = None):
    """(number of internal steps, residual evaluations, Jacobian evaluations) of plain IDA."""
    cs = compile_scene(tb.load_scene(scene))
    sys = _core.DaeSystem(cs.model, FORMULATIONS[formulation], 0.0, 0.0)
    L = sys.layout
    t_end = cs.scene.t_end if t_end is None else t_end
    q, v, a, lam = ida.consistent_state(sys, cs, 0.0, cs.q0, cs.v0)
    y0, yp0 = ida.pack(sys, 0.0, q, v, a, lam)
    atol = ida.absolute_tolerances(cs, sys, rtol, None, 1.0)
    atol[L["il"]:L["il"] + sys.nc] = ida.ALGEBRAIC_ATOL
    if L["im"] >= 0:
        atol[L["im"]:L["im"] + sys.nc] = ida.ALGEBRAIC_ATOL
    if formulation == "index3":
        atol[L["iv"]:L["iv"] + sys.nv] = ida.ALGEBRAIC_ATOL
    solver = sksundae.ida.IDA(lambda t, y, yp, res: sys.residual(t, y, yp, res), rtol=rtol, atol=atol,
                              max_num_steps=10 ** 7, linsolver="dense",
                              jacfn=lambda t, y, yp, res, cj, JJ: sys.jacobian(t, y, yp, cj, JJ))
    r = solver.init_step(0.0, y0, yp0)
    assert r.success
    steps = nfev = njev = 0
    t = 0.0
    jumps = {b for b, jump in cs.breakpoints if jump}
    for b in [b for b, _ in cs.breakpoints if 0.0 < b < t_end] + [t_end]:
        while t < b:
            r = solver.step(b, method="onestep", tstop=b)
            assert r.success, r.message
            assert r.t > t
            t = r.t
            steps += 1
        assert t == b
        nfev, njev = nfev + r.nfev, njev + r.njev   # IDA's counters restart with each init_step
        if b < t_end and b in jumps:
            qb, vb = r.y[L["iq"]:L["iq"] + sys.nq], r.y[L["iv"]:L["iv"] + sys.nv]
            ab, lb = sys.accelerations(b, qb, vb)
            y1, yp1 = ida.pack(sys, b, qb, vb, ab, lb, energy=r.y)
            assert solver.init_step(b, y1, yp1).success
    return steps, nfev, njev


@pytest.mark.parametrize("scene,formulation,t_end", [
    ("squeezer-testset", "ggl", None),
    ("squeezer-testset", "index1", None),
    ("squeezer-testset", "index3", None),
    ("squeezer", "ggl", 0.15),           # through the torque's jump at 0.1 s and the restart
])
def test_step_count_equals_onestep_count(mbd_run, scene, formulation, t_end):
    end = tb.load_scene(scene).t_end if t_end is None else t_end
    res = mbd_run(scene, output_times=(end,), t_end=t_end, rtol=1e-8, formulation=formulation,
                  linear_solver="sundials-dense")  # the reference's linear solver
    steps, nfev, njev = onestep_reference(scene, rtol=1e-8, formulation=formulation, t_end=t_end)
    assert steps > 500
    assert res.stats["steps"] == steps
    assert res.stats["residual_evals"] == nfev
    assert res.stats["jacobian_evals"] == njev
    assert 0 <= res.stats["failed_steps"] < steps


def test_step_count_does_not_depend_on_outputs(mbd_run):
    """GGL: more outputs do not change the integration (interpolated) nor the count."""
    few = mbd_run("squeezer-testset", output_times=(0.03,), rtol=1e-8)
    many = mbd_run("squeezer-testset", output_times=tuple(k / 10000 for k in range(301)), rtol=1e-8)
    assert few.stats["steps"] == many.stats["steps"]
    assert few.q[-1].tolist() == many.q[-1].tolist()
