"""jacobian="first-order": IDA's Newton matrix without the joints' second-order terms
(DaeLayout::first_order in cpp/include/twinbody/dae.hpp; ida.set_jacobian).

The exact matrix dF/dy + cj dF/dy' is checked against finite differences of the residual elsewhere
(test_mbd_jacobian.py, test_spatial_mbd.py). The first-order one leaves out d(G^T lambda)/dq,
d(B^T mu)/dq, d(G v)/dq, d(G a)/dq and d gamma/d(q, v): every term that carries a joint
multiplier, a velocity or an acceleration through the second derivatives of the constraints.
Hence, by construction: at zero multipliers, velocities and accelerations those terms vanish and
the two matrices agree; the first-order matrix reads neither the multipliers nor y' (in scenes
without motions: a motion's work row lambda (G v) keeps its first-order lambda G); elsewhere the
two differ. A run converges to the same residual's root, so its answer meets the same
oracles within the tolerance's error.
"""
from __future__ import annotations

import zlib

import numpy as np
import pytest

import twinbody as tb
from twinbody import _core
from twinbody.model import FORMULATIONS, compile_scene
from twinbody.solvers import constraints

from helpers import assert_same_arithmetic, check_ida_jacobian
from oracles import robot as robot_oracle
from test_mbd_jacobian import _forces_scene
from test_oracle_andrews import TESTSET_REF
from test_spatial_mbd import ROBOT_TIMES, _all_elements_scene, _joint_coordinates


def _spatial(jtype):
    def make():
        return _all_elements_scene(jtype, np.random.default_rng(zlib.crc32(jtype.encode())))
    return make


SCENES = {"squeezer": lambda: tb.load_scene("squeezer-testset"), "forces": _forces_scene,
          "robot": lambda: tb.load_scene("robot"), "spherical": _spatial("spherical"),
          "cylindrical": _spatial("cylindrical"), "universal": _spatial("universal")}
CASES = [(s, f) for s in SCENES for f in FORMULATIONS]


def _matrices(sys, t, y, yp, cj):
    """(exact, first-order) dense Jacobians at (t, y, y', cj)."""
    n = sys.n
    out = []
    for first in (False, True):
        sys.first_order_jacobian = first
        J = np.full((n, n), np.nan)
        sys.jacobian(t, y, yp, cj, J)
        out.append(J)
    return out


def _state(cs, sys, rng):
    L, n = sys.layout, sys.n
    y, yp = rng.normal(size=n), rng.normal(size=n)
    q = cs.q0 + 0.05 * rng.normal(size=sys.nq)
    y[L["iq"]:L["iq"] + sys.nq] = constraints.displace(cs, q, np.zeros(sys.nv)) if cs.model.dim == 3 else q
    y[L["iv"]:L["iv"] + sys.nv] *= 5.0
    y[L["il"]:L["il"] + sys.nc] *= 50.0
    return 0.01, y, yp, 10.0 ** rng.uniform(1.0, 4.0)


def _multipliers(sys):
    L = sys.layout
    idx = list(range(L["il"], L["il"] + sys.nc))
    if L["im"] >= 0:
        idx += range(L["im"], L["im"] + sys.nc)
    return np.array(idx, int)


@pytest.mark.parametrize("scene,formulation", CASES)
def test_first_order_matrix_drops_exactly_the_second_order_terms(scene, formulation):
    cs = compile_scene(SCENES[scene]())
    sys = _core.DaeSystem(cs.model, FORMULATIONS[formulation], 2.0, 3.0)
    rng = np.random.default_rng(zlib.crc32(f"{scene}/{formulation}".encode()))
    t, y, yp, cj = _state(cs, sys, rng)
    L, mult = sys.layout, _multipliers(sys)
    exact, first = _matrices(sys, t, y, yp, cj)
    scale = np.maximum(np.max(np.abs(exact), axis=1, keepdims=True), 1e-300)
    # elsewhere they differ (joints with multipliers and motion)
    assert np.max(np.abs(exact - first) / scale) > 1e-6
    # the first-order matrix reads neither the joints' multipliers nor y' (bit for bit)
    y2, yp2 = y.copy(), 3.0 * rng.normal(size=sys.n)
    y2[mult] = 40.0 * rng.normal(size=len(mult))
    _, first2 = _matrices(sys, t, y2, yp2, cj)
    assert np.array_equal(first, first2)
    # at zero multipliers, velocities and accelerations the left-out terms vanish: the matrices agree
    # to the rounding of the exact one's sums of zero terms (a few ulps of each row's largest entry),
    # and the exact one there is the finite differences' (check_ida_jacobian's tolerance)
    y0, yp0 = y.copy(), yp.copy()
    y0[mult] = 0.0
    y0[L["iv"]:L["iv"] + sys.nv] = 0.0
    yp0[L["iv"]:L["iv"] + sys.nv] = 0.0
    sys.first_order_jacobian = False
    exact0 = check_ida_jacobian(sys, t, y0, yp0, cj)
    _, first0 = _matrices(sys, t, y0, yp0, cj)
    scale0 = np.maximum(np.max(np.abs(exact0), axis=1, keepdims=True), 1e-300)
    assert np.max(np.abs(exact0 - first0) / scale0) <= 1e-14
    # its sparse data are the dense matrix on its own pattern, which holds every non-zero (bit for bit
    # but where the build contracts: the sparse accumulator's add and the product before it are fused
    # or not otherwise than the dense one's)
    sys.first_order_jacobian = True
    check_sparse = _core.DaeSystem(cs.model, FORMULATIONS[formulation], 2.0, 3.0)
    check_sparse.first_order_jacobian = True
    colptr, rowind = check_sparse.sparsity()
    data = np.full(len(rowind), np.nan)
    check_sparse.jacobian_sparse(t, y, yp, cj, data)
    S, mask = np.zeros_like(first), np.zeros(first.shape, bool)
    for c in range(sys.n):
        rows = rowind[colptr[c]:colptr[c + 1]]
        S[rows, c], mask[rows, c] = data[colptr[c]:colptr[c + 1]], True
    assert_same_arithmetic(np.where(mask, S, 0.0), np.where(mask, first, 0.0))
    assert not np.any(first[~mask])
    # and the residual is the exact one's
    r1, r2 = np.zeros(sys.n), np.zeros(sys.n)
    sys.first_order_jacobian = False
    sys.residual(t, y, yp, r1)
    sys.first_order_jacobian = True
    sys.residual(t, y, yp, r2)
    assert np.array_equal(r1, r2)


def test_first_order_runs_meet_the_oracles():
    """The robot (spatial, index-1 and GGL) at rtol 1e-8 against its minimal-coordinate oracle
    within the 1e-6 of test_robot_joint_coordinates_match_the_oracle; the squeezer of the IVP test
    set (planar, index-1) at rtol 1e-8 against the PSIDE value of beta(0.03): closer to it than the
    exact Newton matrix's run at a tolerance 10 x looser. The argument is tolerance proportionality:
    an error-controlled BDF run's global error scales with rtol (here the exact matrix's error is
    24-28 rtol |beta| from rtol 1e-6 to 1e-8), and the Newton matrix changes how the corrector
    converges, not what it converges to; so at 1e-8 either matrix must beat the 1e-7 run (by ~10x
    by proportionality; measured 3.7e-6 and 6.1e-6 against 3.7e-5). The options say what they ran
    with; an unknown value is refused by name."""
    oracle = robot_oracle.solve([0.0] + ROBOT_TIMES)
    for form in ("index1", "ggl"):
        r = tb.simulate("robot", rtol=1e-8, output_times=ROBOT_TIMES, formulation=form, jacobian="first-order")
        q, qd = _joint_coordinates(r)
        np.testing.assert_allclose(q, oracle.q, rtol=0, atol=1e-6)
        np.testing.assert_allclose(qd, oracle.qd, rtol=0, atol=1e-6)
        assert r.meta["options"]["jacobian"] == "first-order"
    beta = TESTSET_REF[0]

    def error(rtol, jac):
        r = tb.simulate("squeezer-testset", rtol=rtol, formulation="index1", jacobian=jac, output_times=[0.0, 0.03])
        return abs(r.body("K1").angle[-1] - beta)

    looser = error(1e-7, "exact")
    for jac in ("exact", "first-order"):
        assert error(1e-8, jac) < looser, jac
    with pytest.raises(tb.SolverError, match="unknown jacobian='second'.*'first-order'"):
        tb.simulate("robot", jacobian="second", t_end=1e-3)
    # a stepped run (tb.Simulation) takes the option too: the robot to 0.5 s against the oracle
    sim = tb.Simulation("robot", formulation="index1", rtol=1e-8, jacobian="first-order")
    sim.advance(to=0.5)
    assert sim._sys.first_order_jacobian
    q, _ = _joint_coordinates(sim.result())
    np.testing.assert_allclose(q[-1], oracle.q[1], rtol=0, atol=1e-6)
