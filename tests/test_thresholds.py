"""Both sides of every size threshold that switches algorithms agree on the same scene, to a
stated tolerance (issue 23): the FE planner's dense/Lanczos critical step (penalty.DENSE_MAX_DOFS),
the MBD path's dense/sparse linear solver (ida.SPARSE_CROSSOVER), the passage monitor's dense/sparse
LU of its minor (MinorSign::kDenseMax = 64 rows). (dof.DENSE_LIMIT only switches the redundancy
analysis off, it has no second algorithm.)"""
from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sl

import twinbody as tb
from twinbody import _core
from twinbody.model import compile_scene
from twinbody.scenes.builders import chain_scene, four_bar_chain
from twinbody.solvers import explicit, ida, penalty


def _damped_chain(n: int) -> tb.Scene:
    """chain-n with stiff, heavily damped spring-dampers to the ground on every other link end,
    damping not proportional to anything: no modal (classical damping) shortcut is exact here."""
    s = chain_scene(n)
    for i in range(0, n, 2):
        s.add_ground_point(f"G{i}", [(i + 1) * 0.1, -0.05])
        s.add_spring(f"sd{i}", "ground", f"G{i}", f"L{i}", "b", stiffness=8e5 * (1 + i % 3), damping=40.0 * (i + 1))
    return s


@pytest.mark.parametrize("scene", [chain_scene(40), chain_scene(41), four_bar_chain(40), _damped_chain(41)],
                         ids=["chain-40", "chain-41", "four-bar-chain", "damped-chain-41"])
def test_critical_step_dense_and_lanczos_agree(scene):
    """chain-40 (120 velocity coordinates: the dense side by default), chain-41 (123: Lanczos), the
    four-bar chain (243) and a chain with non-proportional physical dampers: the two solvers of the
    same quadratic eigenproblem give the same critical step to 1e-10 relative (ARPACK's tolerance
    on the top eigenvalue, EIGSH_TOL; the safeguarded iteration's Rayleigh functional is as
    accurate, and the dense companion solve is good to ~1e-13 here), kp = 1e8 N/m."""
    S = explicit._Setup(scene, dt=None, kp=1e8, damping_ratio=0.1, safety=0.9, smoothing=None,
                        equilibrium_start=False)
    p = S.plan
    assert p.method == ("quadratic eigenproblem (dense)" if S.sys.nv <= penalty.DENSE_MAX_DOFS
                        else "quadratic eigenproblem (Lanczos, safeguarded iteration)")
    got = {m: penalty.critical_step(S.sys, 0.0, S.q0, S.v0, p.kp_rows, p.cp_rows, p.offset, method=m)
           for m in ("dense", "lanczos")}
    assert got["lanczos"].dt == pytest.approx(got["dense"].dt, rel=max(penalty.EIGSH_TOL, 1e-12))
    assert np.isfinite(got["dense"].dt)


# scikit-sundae's notice that our jacfn is used rather than its own sparse approximation
@pytest.mark.filterwarnings("ignore:Custom sparse Jacobian approximation:UserWarning")
@pytest.mark.parametrize("n", [14, 15])
def test_mbd_dense_and_sparse_linear_solvers_agree(n):
    """chain-14 (below SPARSE_CROSSOVER DAE unknowns: dense by default) and chain-15 (sparse),
    0.1 s at rtol 1e-8, run with both linear solvers: the linear solver changes only the rounding of
    the Newton corrections. Where both runs take the same steps that is all that differs: the same
    solution to 1 % of the integration error (each run's distance from an rtol 1e-11 reference,
    ~2e-7 m; measured 5e-12 m and 9e-13 m). A rounding-level difference may also tip an error test
    that sits on its bound the other way (chain-15 from the core's consistent start, whose last bits
    differ from the Python solve's: 263 steps with 10 failures dense, 260 with 8 sparse, 2.5e-9 m
    apart): then they are two integrations of the same tolerance, each within err of the reference,
    so within 2 err of each other (the triangle inequality), and no closer bound holds."""
    name, ts = f"chain-{n}", [0.0, 0.05, 0.1]
    runs = {ls: tb.simulate(name, method="mbd", output_times=ts, t_end=0.1, rtol=1e-8, linear_solver=ls)
            for ls in ("dense", "sparse", "auto")}
    assert runs["auto"].meta["linear_solver"] == ("sparse" if n == 15 else "dense")
    ref = tb.simulate(name, method="mbd", output_times=ts, t_end=0.1, rtol=1e-11)
    err = max(np.max(np.abs(runs[ls].q - ref.q)) for ls in ("dense", "sparse"))
    assert 0 < err < 1e-5
    d = np.max(np.abs(runs["dense"].q - runs["sparse"].q))
    same_steps = all(runs["dense"].stats[k] == runs["sparse"].stats[k] for k in ("steps", "failed_steps"))
    assert d < (0.01 if same_steps else 2.0) * err


@pytest.mark.parametrize("n", [10, 11])
def test_minor_dense_and_sparse_lu_agree_with_numpy(n):
    """The passage monitor's minor (a square block of G: all rows, the QR-pivoted columns) on the
    four-bar chain with 10 loops (62 rows: dense LU) and 11 (68 rows: sparse LU): sign and
    log|det| equal numpy's slogdet at the assembled state and two nearby states, to
    rows x eps x cond(minor) (the LU's backward error; cond ~ 35)."""
    cs = compile_scene(four_bar_chain(n))
    sys = _core.DaeSystem(cs.model)
    q, _, _, _ = ida.consistent_state(sys, cs, 0.0, cs.q0, cs.v0)
    rows = list(range(sys.nc))
    assert (len(rows) <= 64) == (n == 10)
    _, _, P = sl.qr(sys.constraint_jacobian(q), pivoting=True, mode="economic")
    cols = sorted(int(c) for c in P[:len(rows)])
    sys.set_minor(rows, cols)
    rng = np.random.default_rng(n)
    for k in range(3):
        qk = q + (0.0 if k == 0 else 1e-2) * rng.normal(size=len(q))
        sign, logdet = sys.minor(qk)
        Gk = sys.constraint_jacobian(qk)[np.ix_(rows, cols)]
        want_sign, want = np.linalg.slogdet(Gk)
        assert sign == want_sign
        assert abs(logdet - want) <= len(rows) * np.finfo(float).eps * np.linalg.cond(Gk)
