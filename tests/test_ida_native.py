"""The native IDA driver (C++ over the SUNDIALS that scikit-sundae ships) against the scikit-sundae
path: the same IDA with the same options, calls and linear solver must give the same bits, and
what only the native driver does (errors captured, a fallback, Ctrl-C between calls, our own
linear solvers) must hold."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import twinbody as tb
from twinbody import _core
from twinbody.solvers import ida_backends

from oracles import andrews as ao

ARRAYS = ("t", "q", "v", "a", "multipliers")
COUNTS = ("steps", "failed_steps", "residual_evals", "jacobian_evals")


@pytest.mark.parametrize("scene,t_end,rtol,linear_solver", [
    ("squeezer", 0.15, 1e-6, "sundials-dense"),   # planar, through the torque's jump at 0.1 s (a restart)
    ("squeezer", 0.15, 1e-6, "superlumt"),
    ("robot", None, 1e-7, "sundials-dense"),      # spatial: quaternions, the AD Jacobian
    ("robot", None, 1e-7, "superlumt"),
])
def test_backends_give_the_same_bits_and_step_counts(scene, t_end, rtol, linear_solver):
    """Same options and linear solver: every output array equal bit for bit, and equal step,
    failure, residual and Jacobian counts; the native driver's step count is IDA's own."""
    runs = {be: tb.simulate(scene, t_end=t_end, rtol=rtol, linear_solver=linear_solver, backend=be)
            for be in ("native", "sksundae")}
    nat, sks = runs["native"], runs["sksundae"]
    assert (nat.meta["backend"], sks.meta["backend"]) == ("native", "sksundae")
    for k in ARRAYS:
        assert np.array_equal(getattr(nat, k), getattr(sks, k)), k
    assert np.array_equal(nat.joint(nat.names["joints"][0]).force, sks.joint(sks.names["joints"][0]).force)
    for k in COUNTS:
        assert nat.stats[k] == sks.stats[k], k
    assert nat.stats["ida_steps"] == nat.stats["steps"] and nat.stats["ida_jacobian_evals"] == nat.stats["jacobian_evals"]
    assert nat.stats["reinitializations"] == sks.stats["reinitializations"] > 0  # restarts at drive-law jumps


@pytest.mark.parametrize("scene,t_end,rtol,n", [("squeezer", 0.15, 1e-4, 20001), ("robot", 0.5, 1e-7, 2001)])
def test_one_pass_output_interpolation_gives_the_same_bits(monkeypatch, scene, t_end, rtol, n):
    """The outputs' interpolation in one pass over the unknowns (cpp/src/ida_lincomb.cpp, installed
    in the output vectors' operations table) sums the same products in the same order as IDA's
    own scale-and-axpy passes: every output array equal bit for bit with it off, on a planar and a
    spatial scene with outputs at every order IDA uses (several in most steps: the squeezer 4593
    steps for 20001 outputs, the robot 65 for 2001) and through the squeezer's restart at 0.1 s. It must be in use here (the slot was found in the
    SUNDIALS that scikit-sundae ships), or the comparison is vacuous."""
    from twinbody import _core

    t = np.linspace(0.0, t_end, n)
    runs = {}
    for one_pass in (True, False):
        monkeypatch.setattr(ida_backends, "ONE_PASS_OUTPUTS", one_pass)
        runs[one_pass] = tb.simulate(scene, t_end=t_end, rtol=rtol, output_times=t)
    assert _core.sundials_info()["one_pass_outputs"]  # (loaded by the runs)
    assert runs[True].stats["steps"] < len(t) / 2
    for k in ARRAYS:
        assert np.array_equal(getattr(runs[True], k), getattr(runs[False], k)), k


def test_chunked_advance_gives_the_same_bits(monkeypatch):
    """Returning to Python after every IDA step (a zero time budget: what a slow stretch between
    two outputs does every 50 ms, so that Ctrl-C and progress are served) changes nothing."""
    ref = tb.simulate("squeezer-testset", rtol=1e-6, output_times=[0.0, 0.03])
    calls = []
    monkeypatch.setattr(ida_backends, "BUDGET_SECONDS", 0.0)
    res = tb.simulate("squeezer-testset", rtol=1e-6, output_times=[0.0, 0.03], progress=calls.append)
    assert len(calls) >= res.stats["steps"] > 100  # control came back after every step
    for k in ARRAYS:
        assert np.array_equal(getattr(res, k), getattr(ref, k)), k


def test_ida_failure_is_captured_not_printed(capfd):
    """A drive law that turns NaN past 0.00995 s (between two outputs: the failure time does not
    depend on the bits, tests/test_mbd_errors.py): IDA's own text ends up in the SolverError, nothing
    of SUNDIALS reaches the terminal (scikit-sundae prints it). simulate() refuses such a law up
    front, so the solver is called directly."""
    from twinbody.model import compile_scene
    from twinbody.solvers import ida

    scene = tb.load_scene("squeezer-testset")
    scene.torques[0].value = "0.033 + 0*sqrt(0.00995 - t)"
    capfd.readouterr()
    with pytest.raises(tb.SolverError, match=r"flag -[34]: IDAHandleFailure: At t = 0.0099(5|49)") as e:
        ida.solve(compile_scene(scene), rtol=1e-8, output_times=[k / 10000 for k in range(301)])
    out, err = capfd.readouterr()
    assert "IDA" not in out + err and e.value.time == pytest.approx(0.00995, abs=1e-12)
    assert e.value.partial.meta["backend"] == "native"


def test_falls_back_to_scikit_sundae_with_the_reason(monkeypatch):
    """Where the native driver cannot use the installed SUNDIALS, the run goes through
    scikit-sundae with a BackendWarning saying why, and gives that path's numbers."""
    monkeypatch.setattr(ida_backends, "_NATIVE_PROBLEM", ["it uses 64-bit indices (sunindextype int64)"])
    with pytest.warns(tb.BackendWarning, match="64-bit indices.*scikit-sundae instead"):
        res = tb.simulate("pendulum", t_end=0.1)
    ref = tb.simulate("pendulum", t_end=0.1, backend="sksundae")
    assert res.meta["backend"] == "sksundae" and np.array_equal(res.q, ref.q)
    with pytest.raises(tb.SolverError, match="unknown backend 'cvode'"):
        tb.simulate("pendulum", t_end=0.1, backend="cvode")


def test_loader_says_why_it_cannot_load(tmp_path):
    """With no SUNDIALS mapped and a directory without it, the loader's error names what it
    looked for and where (a fresh process: the libraries are loaded once per process)."""
    code = ("from twinbody import _core\n"
            "try:\n"
            f"    _core.sundials_info({str(tmp_path)!r})\n"
            "except RuntimeError as e:\n"
            "    print('refused:', e)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60).stdout
    assert f"refused: libsundials_core not found in {tmp_path}" in out
    info = _core.sundials_info()
    assert info["version"].startswith("7.") and info["superlumt"]


@pytest.mark.parametrize("linear_solver", ["eigen-dense", "eigen-sparse"])
def test_eigen_linear_solvers_meet_the_oracle(linear_solver):
    """Our Eigen LU solvers (dense; sparse with the pattern analysed once): the squeezer test set's
    7 angles at 0.005, 0.01, 0.015, 0.03 s, GGL at rtol 1e-10, each within 1e-6 relative of the
    minimal-coordinate oracle: the bound test_mbd_squeezer holds SUNDIALS' dense LU to (measured
    there 1.2e-7; another LU changes rounding only)."""
    times = [0.005, 0.01, 0.015, 0.03]
    res = tb.simulate("squeezer-testset", rtol=1e-10, output_times=[0.0] + times, linear_solver=linear_solver)
    assert res.meta["linear_solver_impl"] == linear_solver
    o = ao.solve([0.0] + times)
    phi = np.column_stack([res.body(b).angle for b in ("K1", "K2", "K3", "K4", "K5", "K6", "K7")])[1:]
    ref = o.phi[1:]
    assert np.all(np.abs(phi - ref) / np.abs(ref) < 1e-6)


@pytest.mark.parametrize("scene,formulation,reduced,sparse", [
    ("robot", "index1", 56 - 21 - 3, False),      # spatial: q (21) and the 3 quaternion-norm multipliers out
    ("robot", "index3", 56 - 21 - 3, False),
    ("squeezer-testset", "index1", 63 - 21, True),  # planar: q out; S's pattern fills 9 %: sparse LU
    ("squeezer-testset", "index3", 63 - 21, True),
    ("slider-crank", "index1", 28 - 9, True),     # 54 of 19^2, 15 %: sparse (the robot's 31 %: dense)
    ("robot", "ggl", 69, True),                   # GGL's kinematic rows couple the bodies: nothing eliminated (J fills 19 %: sparse)
])
def test_reduced_dense_solve_is_a_stable_solve(scene, formulation, reduced, sparse):
    """The reduced dense solver ("eigen-schur", the native default for index 1 and 3) eliminates the
    kinematic unknowns block by block and factorizes the rest (dense, or with the refactorizing
    sparse LU where the rest's pattern is sparse): on the Newton matrix at random
    states and cj from 10 to 1e6 its normwise backward error |J x - b| / (|J| |x| + |b|) is within
    the bound of Gaussian elimination with partial pivoting, 2 n eps x a growth factor (allowed 10;
    measured worst 0.03 n eps), and it agrees with LAPACK's LU (numpy) to the forward bound that
    follows, 20 n eps cond(J)."""
    from twinbody.model import FORMULATIONS, compile_scene

    cs = compile_scene(tb.load_scene(scene))
    sys_ = _core.DaeSystem(cs.model, FORMULATIONS[formulation], 0.0, 0.0)
    n, eps = sys_.n, np.finfo(float).eps
    rng = np.random.default_rng(7)
    for _ in range(4):
        y, yp, b = rng.standard_normal(n), rng.standard_normal(n), rng.standard_normal(n)
        for cj in (1e1, 1e3, 1e6):
            J = np.zeros((n, n))
            sys_.jacobian(0.1, y, yp, cj, J)
            x, r, is_sparse = sys_.reduced_solve(0.1, y, yp, cj, b)
            assert (r, is_sparse) == (reduced, sparse)
            norm_j = np.max(np.abs(J).sum(axis=1))
            backward = np.max(np.abs(J @ x - b)) / (norm_j * np.max(np.abs(x)) + np.max(np.abs(b)))
            assert backward <= 20 * n * eps
            ref = np.linalg.solve(J, b)
            assert np.max(np.abs(x - ref)) <= 20 * n * eps * np.linalg.cond(J, np.inf) * np.max(np.abs(ref))


def test_dense_is_the_reduced_solve_on_index1_and_index3():
    """linear_solver='dense' (and 'auto' below the crossover) runs the reduced solve with the native
    driver on index 1 and 3, SUNDIALS' dense LU on GGL and with scikit-sundae. The robot's index-1
    run with it meets the minimal-coordinate oracle: its 5 joint coordinates on the 0.05 s grid
    within 1e-6 (absolute, SI), the bound tests/test_spatial_mbd.py holds the GGL run at rtol 1e-8
    to (measured here, rtol 1e-9: 2.2e-8 with either LU)."""
    from oracles import robot as ro

    ts = np.linspace(0.0, 2.0, 41)
    res = tb.simulate("robot", rtol=1e-9, formulation="index1", output_times=ts)
    assert res.meta["linear_solver_impl"] == "eigen-schur" and res.meta["linear_solver"] == "dense"
    q = np.column_stack([res.joint("base").coordinates[:, 0], res.joint("base").coordinates[:, 1],
                         res.joint("arm").coordinates[:, 0], res.joint("arm").coordinates[:, 1],
                         res.joint("wrist").coordinates[:, 0]])
    assert np.max(np.abs(q - ro.solve(ts).q)) < 1e-6
    assert tb.simulate("robot", t_end=0.01, formulation="index3").meta["linear_solver_impl"] == "eigen-schur"
    assert tb.simulate("robot", t_end=0.01).meta["linear_solver_impl"] == "sundials-dense"  # GGL
    sks = tb.simulate("robot", t_end=0.01, formulation="index1", backend="sksundae")
    assert sks.meta["linear_solver_impl"] == "sundials-dense"


def _bounded_against_exact(monkeypatch, scene, t, passages: int) -> None:
    """GGL at rtol 1e-7 over output times t, the monitor bounded (and deferring the outputs inside
    an IDA step after a certified one, singular.DEFER) and factorizing at every output: the same
    passages (bit for bit) and candidates, and more than a quarter of the outputs certified or
    deferred and more than a tenth deferred, so the comparison is not vacuous for either."""
    from twinbody.solvers import singular

    runs = {}
    for bounded in (False, True):
        monkeypatch.setattr(singular, "BOUNDED", bounded)
        with pytest.warns(tb.SingularPassageWarning, match=f"passed {passages} singular configuration"):
            runs[bounded] = tb.simulate(scene, rtol=1e-7, output_times=t)
    exact, bounded = runs[False], runs[True]
    assert bounded.stats["singular_configurations"] == exact.stats["singular_configurations"]
    assert bounded.stats["singular_candidates"] == exact.stats["singular_candidates"] == passages
    n_exact, n_cert, n_def = bounded.stats["singular_monitor_evaluations"]
    assert list(exact.stats["singular_monitor_evaluations"][1:]) == [0, 0]
    assert n_cert + n_def > len(t) / 4 and n_def > len(t) / 10 and n_exact + n_cert + n_def >= len(t) - 1


def test_bounded_passage_monitor_sees_what_the_exact_one_sees(monkeypatch):
    """The monitor's bound between outputs (MinorSign::push) certifies outputs without a
    factorization only where no sign change and no dip can hide: on the 8-link four-bar chain
    (GGL, rtol 1e-7, outputs every 1 ms over 10 s: 10 passages, a dense 26-row minor) it reports
    the same passages as factorizing at every output, bit for bit. Measured: 2562 of the 10001
    outputs certified, 5706 deferred (2770 IDA steps: about 3.6 outputs a step; near the passages,
    where log|det| falls like 8 log|t - t*|, the bound fails and every output is factorized, as it
    must). (Two runs: ~4 s.)"""
    from twinbody.scenes import builders

    _bounded_against_exact(monkeypatch, builders.four_bar_chain(8, t_end=10.0), np.linspace(0.0, 10.0, 10001), 10)


def test_bounded_passage_monitor_on_a_sparse_minor_sees_what_the_exact_one_sees(monkeypatch):
    """The same bound on a minor above MinorSign::kDenseMax (sparse LU): the 81-link four-bar
    chain's 242-row minor, with an output every 0.1 ms up to its first flat position (0.72 s).
    Measured: 367 of the 7501 outputs certified, 6586 deferred, 702 factorized (R^-1 from the
    sparse factors once per reference, and the Gram matrices of its columns at the pattern's rows
    for |R^-1 E|_F; with the coarser |R^-1|_F |E|_F, large for 242 rows, 1421 certified and 2855
    deferred). (Two runs of 4600 steps of 970 unknowns: ~4 s; the only test of the sparse bounded
    path on a passage.)"""
    _bounded_against_exact(monkeypatch, "four-bar-chain", np.linspace(0.0, 0.75, 7501), 1)


def test_a_certified_output_is_within_the_bound_of_r_inverse_e():
    """MinorSign::certifies (minor.hpp): an output is certified without a factorization only where
    X = R^-1 (G - R), R the minor at the last exactly evaluated output, has |X|_F <= 1/2 and
    |tr X| + |X|_F^2 <= depth/4 (then det G has R's sign and log|det G| lies within depth/4 of
    log|det R|). Checked with numpy's solve at every certified output of a squeezer run pushed one
    by one (no deferral), to 1e-12 relative (rounding of both sums). And the bound from X itself is
    what certifies them: some certified outputs have |R^-1|_F |E|_F > 1/2, where the coarser bound
    (before) would have factorized."""
    from twinbody.solvers import singular

    cs = tb.compile_scene(tb.load_scene("squeezer"))
    res = tb.simulate(cs, t_end=0.01, output_times=np.linspace(0.0, 0.01, 1001))
    sys = _core.DaeSystem(cs.model)
    rows = list(range(sys.nc))
    G0 = sys.constraint_jacobian(res.q[0])
    cols = singular.PassageMonitor._partition(type("S", (), {"sys": sys, "rows": rows})(), res.q[0])
    sys.set_minor(rows, cols, True, False)
    sys.minor_restart(0.0, res.q[0])
    minor = lambda q: sys.constraint_jacobian(q)[np.ix_(rows, cols)]  # noqa: E731
    assert G0.shape == (sys.nc, sys.nv)
    certified = coarse = 0
    for t, q in zip(res.t[1:], res.q[1:]):
        before = sys.minor_counts()[1]
        ref_q = sys.minor_history()[-1][1]  # the last exactly evaluated output: the reference
        assert sys.minor_push(float(t), q, 0, singular.DEPTH) == 0  # no passage in this stretch
        if sys.minor_counts()[1] == before:
            continue
        certified += 1
        R, E = minor(ref_q), minor(q) - minor(ref_q)
        X = np.linalg.solve(R, E)
        rho = np.linalg.norm(X)
        assert rho <= 0.5 * (1 + 1e-12)
        assert abs(np.trace(X)) + rho ** 2 <= singular.DEPTH / 4 * (1 + 1e-12)
        coarse += np.linalg.norm(np.linalg.inv(R)) * np.linalg.norm(E) > 0.5
    assert certified > len(res) / 4 and coarse > 0


def test_a_sparse_minor_is_evaluated_exactly_once_before_its_inverse_is_bought():
    """After a (re)start the monitor evaluates a sparse minor's next output exactly before it
    computes R^-1 for the bound (MinorSign::restart: the inverse of the four-bar chain's 242-row
    minor costs about fifteen exact evaluations), so a two-output run never pays it: both outputs
    factorized, none certified; with more outputs close together the bound certifies again."""
    two = tb.simulate("four-bar-chain", t_end=1e-6, output_times=[0.0, 1e-6])
    assert list(two.stats["singular_monitor_evaluations"]) == [2, 0, 0]
    many = tb.simulate("four-bar-chain", t_end=1e-5, output_times=np.linspace(0.0, 1e-5, 11))
    n_exact, n_cert, n_def = many.stats["singular_monitor_evaluations"]
    assert n_exact >= 2 and n_cert >= 1 and n_exact + n_cert + n_def == 11


def test_index3_velocities_cannot_be_in_the_error_test(monkeypatch):
    """Item 4 of the native-IDA issue, measured (benchmarks/index3_error_test.py): the index-3
    velocities are index-2 variables; with them in IDA's error test at their tolerance the step
    is driven to nothing at the first step (h ~ 1e-15 s, convergence failures) - a SolverError
    at t = 0, never a result - so index 3 keeps them out (INDEX3_ERROR_TEST 'off')."""
    from twinbody.solvers import ida

    assert ida.INDEX3_ERROR_TEST == "off"
    monkeypatch.setattr(ida, "INDEX3_ERROR_TEST", "velocities")
    with pytest.raises(tb.SolverError, match=r"IDA failed at t = 0 s \(step size [0-9.]+e-1[5-9] s") as e:
        tb.simulate("squeezer-testset", rtol=1e-6, formulation="index3")
    assert e.value.time == 0.0
    with pytest.raises(tb.SolverError, match="needs backend='native'"):
        tb.simulate("squeezer-testset", rtol=1e-6, formulation="index3", backend="sksundae")


def test_sparse_is_our_sparse_lu_with_the_native_driver():
    """linear_solver='sparse' (and 'auto' from SPARSE_CROSSOVER unknowns) runs our refactorizing
    sparse LU with the native driver, SuperLU_MT through scikit-sundae; the two agree to the
    tolerance (different rounding, so not bitwise): rtol 1e-8 with the 1 m chain's atol 1e-8 m over
    ~100 steps of 0.05 s accumulates at most ~1e-6 m; the bound is 10x that."""
    sc = "chain-20"
    nat = tb.simulate(sc, t_end=0.05, rtol=1e-8, output_times=[0.0, 0.05])
    sks = tb.simulate(sc, t_end=0.05, rtol=1e-8, output_times=[0.0, 0.05], linear_solver="sparse",
                      backend="sksundae")
    assert nat.meta["linear_solver_option"] == "auto" and nat.meta["linear_solver"] == "sparse"
    assert nat.meta["linear_solver_impl"] == "eigen-sparse" and sks.meta["linear_solver_impl"] == "superlumt"
    assert np.max(np.abs(nat.q[-1] - sks.q[-1])) < 1e-5


@pytest.mark.parametrize("scene,t_end,formulation,tuning", [
    ("robot", None, "index1", {"init_step": 1e-5}), ("robot", None, "ggl", {"init_step": "estimate"}),
    ("squeezer", 0.15, "ggl", {}), ("squeezer", 0.15, "index1", {"init_step": 1e-6})])
def test_native_restart_is_the_python_one(monkeypatch, scene, t_end, formulation, tuning):
    """IdaNative::restart (DaeSystem::restart_vectors at a drive law's jump, IDAReInit, the first
    step in C++) against the restart composed from Python (DaeSystem.accelerations, then
    ida_backends.pack, then init with the first step of ida_backends.first_step): the same bits,
    counts and restarts; IDA's own first step, a fixed one and the estimate; the squeezer's drive
    work integral carried over."""
    monkeypatch.setattr(ida_backends, "TUNING", dict(tuning))
    kw = dict(t_end=t_end, rtol=1e-7, formulation=formulation, energy="off")
    nat = tb.simulate(scene, **kw)

    def python_restart(self, t, y_last):
        L, sys = self.sys.layout, self.sys
        q, v = y_last[L["iq"]:L["iq"] + sys.nq], y_last[L["iv"]:L["iv"] + sys.nv]
        a, lam = sys.accelerations(t, q, v)
        return self.init(t, *ida_backends.pack(sys, t, q, v, a, lam, energy=y_last))

    monkeypatch.setattr(ida_backends.NativeIntegrator, "restart", python_restart)
    py = tb.simulate(scene, **kw)
    assert nat.stats["reinitializations"] == py.stats["reinitializations"] > 0
    for k in ARRAYS:
        assert np.array_equal(getattr(nat, k), getattr(py, k)), k
    for k in COUNTS:
        assert nat.stats[k] == py.stats[k], k


@pytest.mark.parametrize("tuning", [{"dcj": 0.9}, {"nonlin_conv_coef": 0.1}, {"eta_max": 4.0}, {"init_step": 1e-4},
                                    {"init_step": "estimate"}, {"startup_dcj": 0.9}])
def test_benchmark_settings_reach_ida(monkeypatch, tuning):
    """ida_backends.TUNING (benchmarks/ida_options.py) reaches IDA: with each setting the robot's
    counts differ from the default run's (identical counts would mean the setting was dropped),
    and the result stays at the run's accuracy: within 100 rtol of the default run."""
    kw = dict(rtol=1e-7, formulation="index1", t_end=0.5, output_times=[0.0, 0.25, 0.5], energy="off")
    ref = tb.simulate("robot", **kw)
    monkeypatch.setattr(ida_backends, "TUNING", dict(tuning))
    res = tb.simulate("robot", **kw)
    counts = ("steps", "residual_evals", "jacobian_evals")
    assert [res.stats[k] for k in counts] != [ref.stats[k] for k in counts]
    np.testing.assert_allclose(res.body("body3").position, ref.body("body3").position, rtol=0, atol=100 * 1e-7)


def test_the_profile_parts_lie_inside_its_total(monkeypatch):
    """Profile mode (benchmarks/native_ida.py's breakdown): every timed part runs inside advance()'s
    total, so the parts sum to at most the total, and the clock's own cost per read (measured in
    C++, subtracted by the benchmark) is positive and far below a microsecond's scale (a steady-clock
    read is tens of ns: 10 us would mean the measurement is broken)."""
    monkeypatch.setattr(ida_backends, "PROFILE", True)
    p = tb.simulate("squeezer-testset", rtol=1e-7, energy="off").stats["ida_profile"]
    parts = sum(p[k] for k in ("residual", "jacobian", "setup", "solve", "outputs"))
    assert p["residual_calls"] > 0 and p["solve_calls"] > 0 and 0 < parts <= p["total"]
    assert 0 < p["clock_read"] < 1e-5


def test_startup_dcj_holds_the_jacobian_only_while_the_step_doubles(monkeypatch):
    """TUNING startup_dcj (benchmarks/ida_options.py): IDASetDeltaCjLSetup from each (re)start until
    the step stops growing. Over the squeezer's first 1e-6 s IDA's step doubles from ~1e-9 s, so cj
    halves at every step: IDA's dcj 0.25 (|0.5 - 1| > 0.25) asks for a new Jacobian at nearly every
    step, dcj 0.9 only when cj has moved by more than 90 % (0.5^4 = 0.06: at most every fourth
    doubling), so at most half as many. (Not a default: the stale Jacobians change the step history
    after the start-up; measured over 0.01 s: 189 steps against 161.)"""
    kw = dict(t_end=1e-6, output_times=[0.0, 1e-6])
    ref = tb.simulate("squeezer", **kw)
    monkeypatch.setattr(ida_backends, "TUNING", {"startup_dcj": 0.9})
    res = tb.simulate("squeezer", **kw)
    assert ref.stats["jacobian_evals"] >= 6 and 2 * res.stats["jacobian_evals"] <= ref.stats["jacobian_evals"]


def _start(scene: str, rtol: float, formulation: str = "index1"):
    """(system, y0, yp0, atol) of a scene's consistent start, as solvers/ida.py builds them."""
    from twinbody.model import FORMULATIONS, compile_scene
    from twinbody.solvers import ida

    cs = compile_scene(tb.load_scene(scene))
    sys = _core.DaeSystem(cs.model, FORMULATIONS[formulation], 0.0, 0.0)
    L = sys.layout
    q, v, a, lam = ida.consistent_state(sys, cs, 0.0, cs.q0, cs.v0)
    y0, yp0 = ida_backends.pack(sys, 0.0, q, v, a, lam)
    atol = ida.absolute_tolerances(cs, sys, rtol, None, 1.0)
    atol[L["il"]:L["il"] + sys.nc] = ida.ALGEBRAIC_ATOL
    return sys, y0, yp0, atol


def test_first_step_puts_the_order_one_error_at_half_the_bound():
    """The estimated first step (ida_backends.first_step, init_step="estimate") is the h at which the
    order-1 local error h^2 y'' has weighted RMS norm 1/2 in IDA's error weights. Pendulum released
    at rest from the horizontal: y'' is known exactly (the positions' y'' is the acceleration
    (0, -g), the velocities' y'' the jerk, 0 at rest: every term of it carries the angular rate; the
    rod's multiplier is out of the test), so h = (0.5 / |(0, -g, 0, 0, 0) w|_rms)^(1/2). The estimate
    takes y'' from one backward-Euler correction at IDA's own step delta = 0.5 / |y'|_wrms ~ 6e-8 s: its
    error is O(delta y'''/y'') = 0 here, O(delta^2) ~ 1e-15 and rounding of the residual (1e-16
    of terms ~ g, against a residual ~ delta g): ~1e-8 relative, so 1e-6. And it scales as
    sqrt(rtol) (weights ~ 1/rtol, atol ~ rtol): on the robot, rtol 1e-10 against 1e-8 gives 1/10
    within the O(delta) terms (delta < 1e-8 s against the motion's ~0.1 s: 1e-3 is ample)."""
    sys, y0, yp0, atol = _start("pendulum", 1e-6)
    w = 1.0 / (1e-6 * np.abs(y0) + atol)
    ydd = np.zeros(sys.n)
    ydd[sys.layout["iq"] + 1] = -9.81
    exact = np.sqrt(0.5 / np.sqrt(np.mean((ydd * w) ** 2)))
    h = ida_backends.first_step(sys, 0.0, y0, yp0, 1e-6, atol, "estimate")
    assert h == pytest.approx(exact, rel=1e-6)
    assert ida_backends.first_step(sys, 0.0, y0, yp0, 1e-6, atol, 0.0) == 0.0  # the default: IDA's own
    hs = []
    for r in (1e-8, 1e-10):
        s, y, yp, at = _start("robot", r)
        hs.append(ida_backends.first_step(s, 0.0, y, yp, r, at, "estimate"))
    h8, h10 = hs
    assert h10 / h8 == pytest.approx(0.1, rel=1e-3)
    assert 1e-8 < h10 < h8 < 1e-4


def test_sparsity_pattern_is_kept_by_the_compiled_scene():
    """A sparse run analyses the Jacobian's pattern once per compiled scene (~0.9 ms on the four-bar
    chain's 970 unknowns) and later runs set it (DaeSystem.set_sparsity): a later run equals, bit
    for bit and step for step, a run of a freshly compiled scene (its own analysis); a pattern that
    is not a CSC pattern of the system's size is refused."""
    from twinbody import model

    opts = dict(t_end=0.02, output_times=np.linspace(0, 0.02, 41), linear_solver="eigen-sparse")
    scene = tb.load_scene("four-bar-chain")
    model._compiled.clear()
    fresh = tb.simulate(scene, **opts)
    cs = model.compile_scene(scene)
    assert any(isinstance(k, tuple) and k[0] == "sparsity" for k in cs.memo)
    again = tb.simulate(scene, **opts)
    for name in ARRAYS:
        assert np.array_equal(getattr(fresh, name), getattr(again, name)), name
    assert all(fresh.stats[k] == again.stats[k] for k in COUNTS)
    sys = _core.DaeSystem(cs.model, 0, 0.0, 0.0, [])
    colptr, rowind = sys.sparsity()
    for bad in ((colptr[:-1], rowind), (colptr, rowind[:-1]), (colptr, np.where(rowind == 0, sys.n, rowind))):
        with pytest.raises(ValueError, match="CSC pattern of 970 columns"):
            sys.set_sparsity(*bad)


def _pattern(sys_) -> np.ndarray:
    n = sys_.n
    colptr, rowind = sys_.sparsity()
    pattern = np.zeros((n, n), bool)
    for c in range(n):
        pattern[rowind[colptr[c]:colptr[c + 1]], c] = True
    return pattern


@pytest.mark.parametrize("scene,formulation", [("robot", "index1"), ("robot", "ggl"), ("bricard", "index1"),
                                                ("squeezer", "ggl"), ("slider-crank", "index3")])
def test_sparsity_pattern_holds_the_joints_generic_nonzeros_alone(scene, formulation):
    """The Jacobian's recorded pattern (DaeSystem::analyse_sparsity) holds every entry nonzero at
    three random states (random y, y', cj and time; completeness is also every Jacobian test's,
    helpers.check_ida_jacobian), and in the joints' rows and columns (the constraint rows, the
    multipliers' columns: only joints write there) nothing else: each of those entries is nonzero
    at one of the states, for the first-order and the exact Newton matrix. (The joints' constant
    zeros are out of the pattern; the force elements' entries stay structural, as their laws may
    vanish at some times only.) And an actuator whose law is 0 adds no entry (the Bricard mechanism
    with an idle torque on a joint has its pattern, besides its work integral's cj), one whose law
    is 0 at t = 0 only does."""
    from twinbody.model import FORMULATIONS, compile_scene

    cs = compile_scene(tb.load_scene(scene))
    rng = np.random.default_rng(11)
    for first_order in (False, True):
        sys_ = _core.DaeSystem(cs.model, FORMULATIONS[formulation], 0.0, 0.0)
        sys_.first_order_jacobian = first_order
        n, L = sys_.n, sys_.layout
        pattern, seen = _pattern(sys_), np.zeros((n, n), bool)
        for _ in range(3):
            J = np.zeros((n, n))
            sys_.jacobian(float(rng.uniform(0.0, 1.0)), rng.standard_normal(n), rng.standard_normal(n),
                          float(rng.uniform(10.0, 1e3)), J)
            seen |= J != 0.0
        assert not np.any(seen & ~pattern), "a nonzero outside the pattern"
        joint = np.zeros(n, bool)
        for k in ("il", "im"):
            if L[k] >= 0:
                joint[L[k]:L[k] + sys_.nc] = True
        idle = pattern & ~seen
        assert not np.any(idle[joint, :]) and not np.any(idle[:, joint]), "a joint entry zero at every state"
    if scene == "bricard":  # (no force elements of its own)
        def with_torque(law):
            sc = tb.load_scene("bricard")
            sc.add_actuator("m", "j2", "torque", law)
            s2 = _core.DaeSystem(compile_scene(sc).model, FORMULATIONS[formulation], 0.0, 0.0)
            return _pattern(s2), s2.layout["iw"]

        plain = _pattern(_core.DaeSystem(cs.model, FORMULATIONS[formulation], 0.0, 0.0))
        idle, iw = with_torque(0.0)
        keep = np.arange(len(idle)) != iw  # (a scene with an actuator has a work integral: its row)
        assert np.array_equal(idle[np.ix_(keep, keep)], plain) and np.count_nonzero(idle[iw]) == 1
        # but a torque whose law is 0 at the analysis' t = 0 alone keeps its entries
        driven, _ = with_torque("sin(3*t)")
        assert np.all(driven >= idle) and np.count_nonzero(driven[np.ix_(keep, keep)] & ~plain) > 0


def test_kept_linear_solver_analyses_give_the_bits_of_a_fresh_one(tmp_path):
    """The reduced (eigen-schur) and sparse solvers' symbolic analyses are kept per pattern and
    copied for the next run (cpp/src/linsol_eigen.cpp, AnalysisCache; the reduced solver's pattern
    shared through the compiled scene like the sparse one's): a run made from kept analyses, here
    after two others of the same scenes, gives the bits of one in a fresh process, which analyses
    from nothing (the robot index-1 on the reduced solver, the four-bar chain on the sparse one)."""
    code = ("import sys, numpy as np, twinbody as tb\n"
            "r = tb.simulate('robot', formulation='index1', rtol=1e-7, t_end=0.5)\n"
            "f = tb.simulate('four-bar-chain', t_end=0.05)\n"
            "np.savez(sys.argv[1], rq=r.q, ra=r.a, rl=r.multipliers, fq=f.q, fl=f.multipliers,\n"
            "         impl=[r.meta['linear_solver_impl'], f.meta['linear_solver_impl']])\n")
    out = tmp_path / "fresh.npz"
    proc = subprocess.Popen([sys.executable, "-c", code, str(out)])
    for _ in range(2):
        r = tb.simulate("robot", formulation="index1", rtol=1e-7, t_end=0.5)
        f = tb.simulate("four-bar-chain", t_end=0.05)
    assert proc.wait(timeout=120) == 0
    with np.load(out) as z:
        assert list(z["impl"]) == ["eigen-schur", "eigen-sparse"] == [r.meta["linear_solver_impl"],
                                                                      f.meta["linear_solver_impl"]]
        for k, x in (("rq", r.q), ("ra", r.a), ("rl", r.multipliers), ("fq", f.q), ("fl", f.multipliers)):
            assert np.array_equal(z[k], x), k


def test_rows_of_accelerations_hold_the_bits_of_whole_rows(monkeypatch):
    """A run's rows keep of y' only the accelerations (ida.row_buffers: the rest of y' was half an
    MBD row's bytes): the native driver writing rows of nv accelerations gives the y rows and the
    velocities' block of the y' rows it writes whole, bit for bit, and last_yp() is the whole y' of
    the last output (what a singular crossing restarts the loose integrator from). An output with
    another one before IDA's next step interpolates that block alone (IdaNative::emit); the last
    output before a step, or before a return, the whole y'. Integrators of the squeezer's run from
    the same start, 2000 outputs over 0.01 s (~7 an IDA step): in one call, and returning after
    every IDA step and every 32 outputs (a zero time budget), last_yp() checked at each return."""
    import math

    made = {}
    init, make = ida_backends.NativeIntegrator.init, ida_backends.NativeIntegrator.__init__

    def record_make(self, sys, **kw):
        made.setdefault("make", (sys, kw))
        make(self, sys, **kw)

    def record_init(self, t0, y0, yp0):
        made.setdefault("init", (t0, np.array(y0), np.array(yp0)))
        return init(self, t0, y0, yp0)

    monkeypatch.setattr(ida_backends.NativeIntegrator, "__init__", record_make)
    monkeypatch.setattr(ida_backends.NativeIntegrator, "init", record_init)
    tb.simulate("squeezer", t_end=1e-3)
    sys, kw = made["make"]
    t0, y0, yp0 = made["init"]
    n, nv, iv = sys.n, sys.nv, sys.layout["iv"]
    N = 2000
    grid = np.linspace(t0, 0.01, N + 1)[1:]  # (the start is a run's first row, from Python)
    whole, part, returning = (ida_backends.NativeIntegrator(sys, **kw) for _ in range(3))
    T1, Y1, YP1 = np.empty(N), np.empty((N, n)), np.empty((N, n))
    T2, Y2, A2 = np.empty(N), np.empty((N, n)), np.empty((N, nv))
    for it, (T, Y, YP) in ((whole, (T1, Y1, YP1)), (part, (T2, Y2, A2))):
        it.init(t0, y0, yp0)
        assert it._ida.advance(grid, 0, N, 0.01, T, Y, YP, 0, False, 0.0, math.inf)[:2] == (N, 0)
    assert whole._ida.stats()["ida_steps"] < N / 5  # most outputs have another one before the next step
    assert np.array_equal(T1, T2) and np.array_equal(Y1, Y2)
    assert np.array_equal(A2, YP1[:, iv:iv + nv])
    assert np.array_equal(part._ida.last_yp(), YP1[-1])
    T3, Y3, A3 = np.empty(N), np.empty((N, n)), np.empty((N, nv))
    returning.init(t0, y0, yp0)
    k = calls = within = 0
    while k < N:
        k1, status, _, t = returning._ida.advance(grid, k, N, 0.01, T3, Y3, A3, k, False, 0.0, 0.0)
        calls += 1
        if k1 > k:
            within += k1 < N and grid[k1] <= t  # returned between two outputs of one step
            assert np.array_equal(returning._ida.last_yp(), YP1[k1 - 1]), k1
        k = k1
    # a return after every IDA step (> N / 32 of them) and after every 32nd output, which with ~7
    # outputs a step falls between two outputs of one step about 6 times in 7 (~50 of the 62)
    assert calls > N / 32 and within > 10 and np.array_equal(Y3, Y1) and np.array_equal(A3, A2)
    with pytest.raises(ValueError, match="y' rows of n or nv"):
        part._ida.advance(grid, 0, N, 0.01, T2, Y2, np.empty((N, nv + 1)), 0, False, 0.0, math.inf)


def test_deferred_outputs_flushed_at_every_return_see_the_same_passages(monkeypatch):
    """The native driver returns to Python after each IDA step when its time budget is zero (what a
    slow stretch does every 50 ms), and within a step after every 32 outputs; outputs the monitor
    deferred are tested before it returns (MinorSign::flush: their q point into the driver's
    buffers). The 8-link four-bar chain over 1.5 s (GGL, rtol 1e-7, 30001 outputs: ~65 a step, 2
    passages) reports the same passages, bit for bit, with the same results, as the run that
    returns only when its outputs are done. That the flushes happen: each one tests an output the
    undisturbed run skips, and with ~65 outputs a step there is one at every 32nd output of a step
    (~465 steps here), so the zero-budget run certifies more outputs; measured 2774 against 2180."""
    from twinbody.scenes import builders

    scene = builders.four_bar_chain(8, t_end=1.5)
    t = np.linspace(0.0, 1.5, 30001)
    runs = []
    for budget in (ida_backends.BUDGET_SECONDS, 0.0):
        monkeypatch.setattr(ida_backends, "BUDGET_SECONDS", budget)
        with pytest.warns(tb.SingularPassageWarning, match="passed 2 singular configuration"):
            runs.append(tb.simulate(scene, rtol=1e-7, output_times=t))
    a, b = runs
    assert a.stats["singular_configurations"] == b.stats["singular_configurations"]
    assert np.array_equal(a.q, b.q) and np.array_equal(a.multipliers, b.multipliers)
    assert b.stats["singular_monitor_evaluations"][1] > a.stats["singular_monitor_evaluations"][1]
