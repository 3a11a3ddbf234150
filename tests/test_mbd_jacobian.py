"""The analytic IDA Jacobian dF/dy + cj dF/dy' of the MBD path's DAE (cpp/src/dae.cpp) against
central finite differences of the residual, at random states and random cj: every formulation,
with and without Baumgarte terms, dense and sparse.

Two scenes: the squeezer (revolute joints, an undamped spring, a torque on ground) and a small
scene that reaches the other force terms (a damped spring between two bodies, a damped spring to
ground, a torque with a reaction body, a point force, gravity). Measured: largest difference
1.5e-7 of the row's largest entry (central differences, h = 1e-6 max(|y|, 0.01)).
"""
from __future__ import annotations

import zlib

import numpy as np
import pytest

import twinbody as tb
from twinbody import _core
from twinbody.model import FORMULATIONS, compile_scene

from helpers import check_ida_jacobian


def _forces_scene() -> tb.Scene:
    s = tb.Scene("forces", gravity=[0.3, -9.81], t_end=1.0)
    s.add_ground_point("P", [0.0, 0.0])
    s.add_body("a", mass=1.2, inertia=0.05, position=[0.5, 0.0], angle=0.1,
               points={"o": [-0.5, 0.0], "e": [0.5, 0.0]})
    s.add_body("b", mass=0.7, inertia=0.02, position=[1.3, 0.0], angle=-0.2,
               points={"o": [-0.3, 0.0], "e": [0.3, 0.1]})
    s.add_revolute("J0", "ground", "P", "a", "o")
    s.add_revolute("J1", "a", "e", "b", "o")
    s.add_spring("s_ground", "b", "e", "ground", [2.0, 1.0], stiffness=50.0, damping=3.0, free_length=1.0)
    s.add_spring("s_ab", "a", [0.1, 0.2], "b", [0.0, -0.1], stiffness=20.0, damping=1.5)
    s.add_torque("tq", "a", "2*sin(10*t)", reaction_body="b")
    s.add_force("f", "b", [0.1, 0.05], ["1 + t", "-2*cos(t)"])
    return s


SCENES = {"squeezer": lambda: tb.load_scene("squeezer-testset"), "forces": _forces_scene}
BAUMGARTE = {"none": (0.0, 0.0), "baumgarte": (30.0, 50.0)}
CASES = [(s, f, b) for s in SCENES for f in FORMULATIONS for b in BAUMGARTE]


def _random_state(cs, sys, rng):
    L, n = sys.layout, sys.n
    y = rng.normal(size=n)
    yp = rng.normal(size=n)
    y[L["iq"]:L["iq"] + sys.nq] = cs.q0 + 0.05 * rng.normal(size=sys.nq)   # off the constraints too
    y[L["iv"]:L["iv"] + sys.nv] *= 20.0
    y[L["il"]:L["il"] + sys.nc] *= 100.0
    cj = 10.0 ** rng.uniform(0.0, 6.0)
    t = rng.uniform(0.0, 0.05)
    return t, y, yp, cj


@pytest.mark.parametrize("scene,formulation,baumgarte", CASES)
def test_jacobian_matches_finite_differences(scene, formulation, baumgarte):
    cs = compile_scene(SCENES[scene]())
    sys = _core.DaeSystem(cs.model, FORMULATIONS[formulation], *BAUMGARTE[baumgarte])
    rng = np.random.default_rng(zlib.crc32(f"{scene}/{formulation}/{baumgarte}".encode()))
    for _ in range(3):
        t, y, yp, cj = _random_state(cs, sys, rng)
        check_ida_jacobian(sys, t, y, yp, cj)


# scikit-sundae's notice that our jacfn is used rather than its own sparse approximation
@pytest.mark.filterwarnings("ignore:Custom sparse Jacobian approximation:UserWarning")
def test_sparse_and_dense_runs_agree(mbd_run):
    """The sparse linear solver (SuperLU_MT) on the squeezer: same solution as the dense one to
    the integration accuracy (measured 2.2e-8 in q at 0.03 s, rtol 1e-10)."""
    dense = mbd_run("squeezer-testset", output_times=(0.0, 0.015, 0.03), rtol=1e-10)
    sparse = tb.simulate("squeezer-testset", output_times=[0.0, 0.015, 0.03], rtol=1e-10, linear_solver="sparse")
    assert sparse.meta["linear_solver"] == "sparse"
    assert np.max(np.abs(sparse.q - dense.q)) < 1e-6
