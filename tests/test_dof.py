"""The degree-of-freedom analysis at scale (twinbody.solvers.dof): the sparse Q-less QR in scene order
against dense Gram-Schmidt, redundant rows found on 10,000 bodies, and the MBD set-up of a
2000-body chain in seconds (benchmarks/bench_dof.py has the timings)."""
from __future__ import annotations

import numpy as np
import pytest

import twinbody as tb
from twinbody import cli
from twinbody.solvers import dof


def gram_schmidt_dropped(G: np.ndarray, tol: float) -> list[int]:
    """The reference: rows in order, each dropped when its distance from the span of the rows kept
    before it (Gram-Schmidt with re-orthogonalization, dense) is at most tol x ||G||_2."""
    thr = tol * np.linalg.norm(G, 2)
    basis = np.zeros((0, G.shape[1]))
    dropped = []
    for i, g in enumerate(G):
        r = g.copy()
        for _ in range(2):
            r -= basis.T @ (basis @ r)
        n = np.linalg.norm(r)
        if n > thr:
            basis = np.vstack([basis, r / n])
        else:
            dropped.append(i)
    return dropped


def test_sparse_qr_drops_the_rows_gram_schmidt_drops():
    """300 random sparse matrices (2-30 rows and columns, 30 % nonzero, then rows replaced by
    multiples and sums of others, so that some depend exactly on earlier or later ones): the
    same dropped rows as dense Gram-Schmidt, row for row."""
    rng = np.random.default_rng(1)
    cases = 0
    for _ in range(300):
        m, n = rng.integers(2, 30, size=2)
        A = rng.standard_normal((m, n)) * (rng.random((m, n)) < 0.3)
        for _ in range(rng.integers(0, 4)):
            i, j, k = rng.integers(0, m, size=3)
            A[i] = A[j] * rng.standard_normal() + (A[k] if rng.random() < 0.5 else 0.0)
        ref = gram_schmidt_dropped(A, dof.RANK_TOL)
        cases += bool(ref)
        assert dof.independent_rows(A, dof.RANK_TOL, np.linalg.norm(A, 2))[1] == ref
    assert cases > 100  # most cases have dependent rows


def test_norm_estimate_is_the_largest_singular_value():
    """Power iteration from a fixed start: within 1 % of the SVD's largest singular value (a lower
    bound), the same number on every call."""
    from twinbody.model import compile_scene
    from twinbody import _core
    from twinbody.solvers import constraints

    cs = compile_scene(tb.load_scene("four-bar-chain"))
    G = constraints.jacobian(_core.DaeSystem(cs.model), cs.q0)
    s0 = np.linalg.svd(G.toarray(), compute_uv=False)[0]
    est = dof.norm2(G)
    assert 0.99 * s0 <= est <= s0 * (1 + 1e-12) and dof.norm2(G) == est


def test_redundant_rows_are_found_on_10000_bodies():
    """chain-10000 with its first joint repeated at the end: G (20,002 x 30,000) loses exactly the
    repeat's 2 rows (they equal the first joint's), in every nearby configuration too, so they are
    redundant; the chain itself is a tree: full rank, mobility 10,000. The stages report progress
    in order. (The dense analysis needed 0.7 GB and 13 s for chain-1000.)"""
    s = tb.load_scene("chain-10000")
    j = s.joints[0]
    s.add_revolute("again", j.body1, j.point1, j.body2, j.point2)
    stages = []
    rep = dof.analyse(s, progress=lambda stage, f: stages.append(f))
    assert (rep.n_rows, rep.rank, rep.mobility) == (20002, 20000, 10000)
    assert rep.row_names == ["joint 'again' row 0", "joint 'again' row 1"] and not rep.singular
    assert stages == sorted(stages) and stages[0] == 0.0 and stages[-1] == 1.0 and len(stages) == 5
    assert "rank of G (sparse QR)    20000 of 20002 rows" in rep.describe()


def test_mbd_set_up_of_a_2000_body_chain_takes_seconds():
    """The MBD path's start (assembly, accelerations and multipliers, the redundancy check) on
    chain-2000 was dense: 103 s of CPU before the first step, 2.7 GB (benchmarks/bench_dof.py,
    before); sparse it takes 1.4 s. The solve's CPU time (which includes the start) of a run of a
    few steps is asserted below 20 s: a tenth of the dense cost, ten times the sparse one."""
    res = tb.simulate("chain-2000", t_end=1e-6, output_times=[0.0, 1e-6])
    assert res.stats["cpu_time"] < 20.0 and res.meta["status"] == "ok"


def test_check_prints_the_sparse_rank_of_a_large_scene(capsys):
    assert cli.main(["check", "chain-1000"]) == 0
    out = capsys.readouterr().out
    assert "rank of G (sparse QR)    2000 of 2000 rows" in out and "true mobility      1000 = 3000 - 2000" in out


@pytest.mark.parametrize("name,counts", [("bricard", (0, 29, 1)), ("four-bar-chain", (1, 242, 1))])
def test_small_scenes_keep_their_svd_rank(name, counts):
    rep = dof.analyse(name)
    assert (rep.grubler, rep.rank, rep.mobility) == counts and len(rep.singular_values) == rep.n_rows
