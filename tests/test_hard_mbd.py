"""Hard cases on the MBD path (issue "hard cases"): the pendulum against its exact solution, the
N-four-bar chain through its singular passages against a 1-DOF oracle, Bricard's redundant loop,
the degree-of-freedom analysis, a stiff squeezer, chain-N scenes and the automatic sparse solver.

The pendulum's 2000 s are asserted at rtol 1e-12 (one run, 22 s of CPU); the other tolerances'
2000 s runs and the scaling study are in benchmarks/hard_cases.py. The FE path: tests/test_fe_particles.py
(pendulum), tests/test_hard_fe.py (four-bar chain, stiff squeezer, chain-N)."""
from __future__ import annotations

import numpy as np
import pytest

import twinbody as tb
from twinbody import _core, cli
from twinbody.solvers import dof
from twinbody.model import compile_scene
from twinbody.scenes import builders, registry
from twinbody.solvers import ida

from oracles import four_bar, pendulum

# ---- pendulum ------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def pendulum_runs():
    times = [10.0, 100.0]
    return {rtol: tb.simulate("pendulum", rtol=rtol, t_end=100.0, output_times=times) for rtol in (1e-6, 1e-8, 1e-10)}


def test_pendulum_over_2000_s_at_rtol_1e_12():
    """The issue's long run: 2000 s (845 periods) at rtol 1e-12 (GGL, dense, 3.4e6 steps). Measured
    against the elliptic solution: error 2.0e-9 m at 10 s, 9.2e-6 m at 1000 s, 3.15e-5 m at 2000 s
    (the 1e-4 m of the issue's example needs rtol 1e-12 here: rtol 1e-10 gives 2.8e-3 m, 1e-11
    3.9e-4 m); energy drift 2.0e-7 J at 1000 s and 4.0e-7 J at 2000 s: linear in time."""
    r = tb.simulate("pendulum", rtol=1e-12, output_times=[0.0, 10.0, 1000.0, 2000.0])
    _, _, p, _ = pendulum.solve(r.t)
    err = np.linalg.norm(r.body("P1").position - p, axis=1)
    dE = np.abs(r.energy.total - r.energy.total[0])
    assert err[1] < 4e-9 and err[2] < 1.5e-5 and err[3] < 5e-5
    assert err[3] < 1e-4
    assert dE[3] < 6e-7
    assert 1.6 < dE[3] / dE[2] < 2.4


def test_pendulum_scene_is_the_specified_one():
    s = tb.load_scene("pendulum")
    (b,), (j,) = s.bodies, s.joints
    assert (b.name, b.kind, b.mass, b.position, b.velocity) == ("P1", "particle", 1.0, [-1.0, 0.0], [0.0, 0.0])
    assert (j.type, j.body1, j.body2, j.length) == ("distance", "ground", "P1", 1.0)
    assert s.gravity == [0.0, -9.81] and s.t_end == 2000.0
    assert 2000.0 / pendulum.period() == pytest.approx(844.7, abs=0.1)  # about 845 periods


def test_pendulum_matches_the_elliptic_solution(pendulum_runs):
    """Position error against sin(th/2) = -k sn(K - w0 t, k) (tests/oracles/pendulum.py) and energy
    drift (exact: constant, E = 0 J with the pivot as reference), measured at rtol 1e-6 / 1e-8 /
    1e-10 (GGL, dense):
        error at 10 s  3.1e-4 / 4.9e-6 / 9.5e-8 m,  at 100 s 4.4e-2 / 6.2e-4 / 8.6e-6 m;
        |E(100 s) - E0| 8.3e-3 / 1.2e-4 / 1.6e-6 J.
    The energy drifts linearly (BDF's numerical dissipation), so the frequency does and the phase
    error grows faster than linearly (about t^2); 2000 s at 1e-10: 2.8e-3 m, 3.6e-5 J
    (benchmarks/hard_cases.py). Asserted at rtol 1e-10 with a factor 2
    of margin, and the order of the errors across tolerances."""
    errs, drifts = {}, {}
    for rtol, r in pendulum_runs.items():
        _, _, p, _ = pendulum.solve(r.t)
        errs[rtol] = np.linalg.norm(r.body("P1").position - p, axis=1)
        drifts[rtol] = abs(r.energy.total[-1] - r.energy.total[0])
        np.testing.assert_allclose(np.linalg.norm(r.body("P1").position, axis=1), 1.0, atol=1e-9)
    r10 = pendulum_runs[1e-10]
    assert list(r10.t) == [0.0, 10.0, 100.0]
    assert errs[1e-10][1] < 2e-7 and errs[1e-10][2] < 2e-5
    assert drifts[1e-10] < 3.2e-6
    assert errs[1e-6][2] > errs[1e-8][2] > errs[1e-10][2]
    assert drifts[1e-6] > drifts[1e-8] > drifts[1e-10]


def test_pendulum_rod_force_is_the_multiplier(pendulum_runs):
    """The multiplier is the rod tension: m (g cos th + |v|^2 / l) from the radial free-body
    diagram of the computed state, and 3 m g cos th of the exact motion at 10 s (a release at rest
    from the horizontal: |v|^2 = 2 g l cos th) at rtol 1e-10. The multipliers are not in IDA's error
    test (atol 1e10: ida.ALGEBRAIC_ATOL), so their accuracy is that of the Newton iterations on the
    accelerations: over 10 runs with rtol perturbed at the 1e-7 level (docs/testing.md) they met the
    free-body value to 3e-9 .. 1.4e-7 relative and the exact tension at 10 s to 1e-8 .. 4.1e-6 N
    (at 100 s the 8.6e-6 m phase error alone moves it by 2.6e-4 N). Asserted 1e-6 relative and
    2e-5 N, above the largest seen."""
    r = pendulum_runs[1e-10]
    p, v = r.body("P1").position, r.body("P1").velocity
    lam = r.joint("rod").multipliers[:, 0]
    np.testing.assert_allclose(lam, 9.81 * -p[:, 1] + np.sum(v ** 2, axis=1), rtol=1e-6, atol=1e-8)
    th, _, _, _ = pendulum.solve(r.t)
    assert abs(lam[1] - 3 * 9.81 * np.cos(th[1])) < 2e-5


# ---- N-four-bar chain --------------------------------------------------------------------------

FB_TIMES = np.linspace(0.0, 20.0, 2001)

# GGL on the four-bar chain over 20 s: a global phase error through 20 singular passages, which no
# tolerance controls. Over 20 runs with rtol perturbed at the 1e-7 level (10 per build, portable and
# native + FMA; docs/testing.md) the errors against the oracle were
#   rtol 1e-8: B0 2.8e-4 .. 5.2e-3 m, energy 2.9e-3 .. 1.8e-2 J, branch spread <= 2.6e-9 rad;
#   rtol 1e-7: B0 6.5e-3 .. 3.3e-2 m, energy 3.0e-2 .. 8.5e-2 J, branch spread <= 3.0e-8 rad.
# The bounds sit about 3x above the largest seen; a run on another branch is metres off.
B0_BOUND_1E8, ENERGY_BOUND_1E8 = 1.5e-2, 0.05
B0_BOUND_1E7, ENERGY_BOUND_1E7 = 0.1, 0.25
BRANCH_BOUND = 1e-6


@pytest.fixture(scope="module")
def four_bar_oracle():
    return four_bar.solve(FB_TIMES)


def test_four_bar_chain_scene_names_and_counts():
    s = tb.load_scene("four-bar-chain")
    names = [b.name for b in s.bodies]
    assert names == [f"V{k}" for k in range(41)] + [f"H{k}" for k in range(40)]
    assert s.t_end == 20.0 and len(s.joints) == 121
    rep = dof.analyse("four-bar-chain")
    assert (rep.grubler, rep.rank, rep.mobility, rep.redundant_rows) == (1, 242, 1, [])


def test_four_bar_chain_passes_its_singular_configurations_on_the_physical_branch(four_bar_oracle):
    """GGL at rtol 1e-7 runs the 20 s through the 20 passages of the horizontal position (the
    oracle counts them): all 41 vertical links keep one angle (no branch change), B0 = V0's top
    follows the 1-DOF oracle (tests/oracles/four_bar.py, DOP853 at 1e-12) and the energy (620.3 J
    of motion) is conserved, within the bounds above (outside the perturbed runs' spread)."""
    th, _, B0 = four_bar_oracle
    assert four_bar.passages(th) == 20
    r = tb.simulate("four-bar-chain", rtol=1e-7, output_times=FB_TIMES)
    P = four_bar.b0_of(r)
    assert np.max(np.linalg.norm(P - B0, axis=1)) < B0_BOUND_1E7
    assert four_bar.branch_spread(r).max() < BRANCH_BOUND
    E = r.energy.total
    assert np.max(np.abs(E - E[0])) < ENERGY_BOUND_1E7
    assert r.meta["linear_solver"] == "sparse"  # 970 unknowns: above the crossover


def _near_flat(t_stall: float) -> bool:
    """t_stall lies where the oracle's links are within 0.2 rad of the flat position: where G's
    smallest singular values are below ida.NEAR_CUT = 3e-2 of the largest."""
    th_s = four_bar.solve(np.array([0.0, t_stall]))[0][-1]
    return abs(th_s / np.pi - np.round(th_s / np.pi)) * np.pi < 0.2


def test_four_bar_chain_at_rtol_1e8_stays_on_the_physical_branch(four_bar_oracle):
    """GGL at rtol 1e-8: 20 s through all 20 passages. Where IDA fails at or near a passage, the
    stretch from the last output is redone at ida.SINGULAR_RTOL = 1e-7 until G is regular again
    past the failure (stats["singular_passages"]; seen: 0 to 4 of them, by build and perturbation,
    each in the near-singular neighbourhood of a passage). B0, the branch and the energy within
    the bounds above."""
    th, _, B0 = four_bar_oracle
    r = tb.simulate("four-bar-chain", rtol=1e-8, output_times=FB_TIMES)
    for t_stall, t_resume, rtol in r.stats["singular_passages"]:
        assert _near_flat(t_stall) and t_resume - t_stall < 0.05 and rtol == ida.SINGULAR_RTOL
    P = four_bar.b0_of(r)
    assert np.max(np.linalg.norm(P - B0, axis=1)) < B0_BOUND_1E8
    assert four_bar.branch_spread(r).max() < BRANCH_BOUND
    assert np.max(np.abs(r.energy.total - r.energy.total[0])) < ENERGY_BOUND_1E8


def test_four_bar_chain_failures_near_a_passage_are_crossed_and_said(four_bar_oracle):
    """At rtol 1e-10 IDA cannot hold its tolerance near the flat positions (it failed 0.01-0.02 s
    past the first passage on every build seen, the links 0.05-0.07 rad from flat): each such
    stretch is crossed at ida.SINGULAR_RTOL, listed in stats["singular_passages"] near a passage
    of the oracle, and the SingularPassageWarning says that the result has that accuracy there.
    The run stays on the physical branch; B0 is held to the 1e-7 bound, the accuracy of the stretches
    crossed at 1e-7."""
    t3 = FB_TIMES[FB_TIMES <= 3.0]
    with pytest.warns(tb.SingularPassageWarning, match=r"integrated at rtol 1e-07 \(stats\['singular_passages'\]\)"):
        r = tb.simulate("four-bar-chain", rtol=1e-10, output_times=t3, t_end=3.0)
    relaxed = r.stats["singular_passages"]
    assert len(relaxed) >= 1
    for t_stall, t_resume, rtol in relaxed:
        assert _near_flat(t_stall) and rtol == ida.SINGULAR_RTOL
    _, _, B0 = four_bar.solve(r.t)
    assert np.max(np.linalg.norm(four_bar.b0_of(r) - B0, axis=1)) < B0_BOUND_1E7
    assert four_bar.branch_spread(r).max() < BRANCH_BOUND


def test_every_singular_passage_is_seen_and_reported_with_its_time():
    """The passage monitor (twinbody.solvers.singular): GGL at rtol 1e-8 passes the flat position
    (G loses N = 40 ranks there: a maximal minor dips like |t - t*|^40, no sign change), and the
    monitor lists all 20 passages in stats["singular_configurations"], with one
    SingularPassageWarning.

    Each reported time is where the run's own trajectory passes (its V0 angle, Hermite-interpolated
    from the outputs' angles and rates, crosses the multiple of pi) within the chord error: the
    monitor minimizes along the straight chord between outputs h = 0.01 s apart, whose angle
    deviates from the path by at most h^2/8 |th''| (th'' = -K cos th / I = K / I at the flat
    position, tests/oracles/four_bar.py), i.e. a time error of at most h^2 K / (8 I |th'|), 2.9e-5 s
    here (the bound is attained when a passage falls mid-interval). Against the oracle's times
    (DOP853 at 1e-12) they differ further by the run's phase error over the angular rate, which
    test_four_bar_chain_at_rtol_1e8_stays_on_the_physical_branch bounds by B0_BOUND_1E8 (B0 is
    l = 1 m from V0's pivot: a B0 error of e m is a phase error of about e rad)."""
    from scipy.interpolate import CubicHermiteSpline

    t = np.linspace(0.0, 20.0, 200001)
    th, thd, _ = four_bar.solve(t)
    ref = four_bar.passage_times(th, t)
    assert len(ref) == 20
    with pytest.warns(tb.SingularPassageWarning, match="passed 20 singular configuration"):
        r = tb.simulate("four-bar-chain", rtol=1e-8, output_times=FB_TIMES)
    got = np.array([p[0] for p in r.stats["singular_configurations"]])
    assert len(got) == 20
    for tp, ta, tb_ in r.stats["singular_configurations"]:
        assert ta <= tp <= tb_ and tb_ - ta <= 0.02 + 1e-12  # between the outputs around it
    assert "singular_note" in r.meta
    # where the run itself crosses: Newton on the Hermite interpolant of its V0 angle
    a = np.unwrap(r.body("V0").angle)
    a += 2 * np.pi * np.round((th[0] - a[0]) / (2 * np.pi))
    path = CubicHermiteSpline(r.t, a, r.body("V0").angular_velocity)
    crossed = np.pi * np.round(np.interp(ref, t, th) / np.pi)
    own = ref.copy()
    for _ in range(8):
        own -= (path(own) - crossed) / path(own, 1)
    assert np.max(np.abs(path(own) - crossed)) < 1e-12
    I, K = four_bar.constants()
    rate = np.abs(np.interp(ref, t, thd))
    chord = 0.01 ** 2 / 8 * K / I / rate
    # 1 % for the variation of th'' over the interval; 1e-7 s for the golden section's bracket
    assert np.all(np.abs(got - own) <= 1.01 * chord + 1e-7)
    assert np.all(np.abs(got - ref) <= B0_BOUND_1E8 / rate + 1.01 * chord + 1e-7)


def test_index1_branch_change_is_no_longer_silent():
    """Index-1 at rtol 1e-6 steps over the first flat position (0.72 s, the oracle's first passage)
    onto a motion its error test does not hold to the physical branch (the position constraints
    are not enforced). What follows depends on the last bits of the build: seen on one build,
    5 passages in 3 s and a returned run; on another, IDA stalls at t = 1.406 s at a singularity of
    the wandering motion (and for 3 of 6 starts moved by rounding). Both are honest outcomes and
    both are accepted: the run returns with a SingularPassageWarning listing the first passage, or
    it raises a SolverError whose message says that it had passed singular configurations before
    and whose partial Result lists them. A silent return fails. singular='error' does not depend on
    the bits: it stops at the first passage, which every run crosses on the physical branch, with
    its time and the partial Result."""
    import warnings

    t = np.linspace(0.0, 3.0, 30001)
    oracle_first = four_bar.passage_times(four_bar.solve(t)[0], t)[0]
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        try:
            r = tb.simulate("four-bar-chain", rtol=1e-6, formulation="index1", output_times=FB_TIMES[:301], t_end=3.0)
        except tb.SolverError as e:
            passages = e.partial.stats["singular_configurations"]
            assert "singular configuration(s) before" in str(e) and e.partial.meta["singular_note"], str(e)
            assert e.time > passages[-1][0]
        else:
            passages = r.stats["singular_configurations"]
            assert any(issubclass(w.category, tb.SingularPassageWarning) for w in seen)
    # the chord error (2.9e-5 s, test above) and index-1's phase error at 1e-6 by 0.72 s
    first = passages[0][0]
    assert abs(first - oracle_first) < 2e-3
    with pytest.raises(tb.SolverError, match="singular configuration at t = 0.72") as e:
        tb.simulate("four-bar-chain", rtol=1e-6, formulation="index1", output_times=FB_TIMES[:301], t_end=3.0,
                    singular="error")
    assert abs(e.value.time - first) < 1e-9
    assert e.value.partial.t[-1] == pytest.approx(0.73) and e.value.partial.meta["status"] == "failed"


def test_passage_monitor_rejects_singularities_of_its_coordinate_partition():
    """Regular scenes report nothing: the pendulum's minor (one coordinate of the particle)
    changes sign whenever the rod passes the axes (4 candidates in 10 s, measured), but G = u^T
    never loses rank there (the SVD check at the chord point rejects them and the partition is
    re-chosen); the squeezer and the robot give no candidates at all."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", tb.SingularPassageWarning)
        r = tb.simulate("pendulum", t_end=10.0)
        assert r.stats["singular_configurations"] == [] and r.stats["singular_candidates"] >= 4
        for scene in ("squeezer-testset", "robot"):
            r = tb.simulate(scene)
            assert r.stats["singular_configurations"] == [] and r.stats["singular_candidates"] == 0


def test_flat_four_bar_is_singular_not_redundant():
    """A 3-loop chain stretched flat (vertical links along the ground line): G loses N = 3 ranks
    there but not nearby, so dof reports a singular configuration and no redundant rows."""
    cs = compile_scene(builders.four_bar_chain(3))
    q = cs.q0.copy()
    for b, name in enumerate(cs.body_names):
        iq = cs.body_layout[b][0]
        k = int(name[1:])
        q[iq:iq + 3] = [k + 0.5, 0.0, 0.0] if name[0] == "V" else [k + 1.5, 0.0, 0.0]
    rep = dof.analyse(cs, q=q)
    assert (rep.grubler, rep.rank, rep.mobility) == (1, 20 - 3, 4)
    assert rep.redundant_rows == [] and len(rep.singular_rows) == 3 and rep.generic_rank == 20


# ---- Bricard -----------------------------------------------------------------------------------


def test_bricard_degrees_of_freedom(capsys):
    """Grubler 5 x 6 - 6 x 5 = 0, rank 29 (SVD: the 30th singular value 2.8e-17 of 1.96), true
    mobility 1, one redundant row: the last row of the loop-closing joint j6."""
    rep = dof.analyse("bricard")
    assert (rep.grubler, rep.rank, rep.mobility) == (0, 29, 1)
    assert rep.row_names == ["joint 'j6' row 4"] and not rep.singular
    assert cli.main(["check", "bricard"]) == 0
    out = capsys.readouterr().out
    assert "Grubler count      0" in out and "true mobility      1" in out and "joint 'j6' row 4" in out


@pytest.fixture(scope="module")
def bricard_run():
    return tb.simulate("bricard", rtol=1e-9, output_times=np.linspace(0, 10, 1001))


def _p3(res):
    """World position of the point (1, -1, 0): rod2's end."""
    from twinbody.model import quat_to_matrix

    b = res.body("rod2")
    R = np.array([quat_to_matrix(e) for e in b.orientation])
    return b.position + R @ np.array([0.0, -0.5, 0.0])


def test_bricard_runs_with_its_redundant_row_removed_and_conserves_energy(bricard_run):
    """10 s from rest; the Result names the removed row and says the reactions are not unique;
    energy conserved to 2e-6 J (measured 5e-7 J at rtol 1e-9; potential-energy scale 29 J), joints
    closed to 1e-8 m; the mechanism does move (P3 travels more than 0.5 m)."""
    r = bricard_run
    assert r.meta["redundant_rows"] == ["joint 'j6' row 4"] and "not unique" in r.meta["redundant_note"]
    E = r.energy.total
    assert np.ptp(E) < 2e-6
    assert r.constraint_violation.max() < 1e-8
    p = _p3(r)
    np.testing.assert_allclose(p[0], [1.0, -1.0, 0.0], atol=1e-12)
    assert np.ptp(p, axis=0).max() > 0.5
    with pytest.raises(tb.SolverError, match="redundant constraints.*j6"):
        tb.simulate("bricard", redundant="error", t_end=0.1)


def test_bricard_motion_does_not_depend_on_which_row_is_removed(bricard_run):
    """Listing the joints in another order makes the analysis remove a row of another joint; the
    motion of P3 = (1, -1, 0) is the same to 1e-6 m (two independent integrations at rtol 1e-9)."""
    s = tb.load_scene("bricard")
    s.joints = s.joints[-1:] + s.joints[:-1]
    r = tb.simulate(s, rtol=1e-9, output_times=np.linspace(0, 10, 1001))
    assert r.meta["redundant_rows"] and r.meta["redundant_rows"] != bricard_run.meta["redundant_rows"]
    np.testing.assert_allclose(_p3(r), _p3(bricard_run), atol=1e-6)


# ---- stiffness, chains, sparse -----------------------------------------------------------------


def test_stiff_squeezer_costs_the_mbd_path_little():
    """BDF does not resolve the spring's fast mode: with the spring 1000 times stiffer (same
    preload) the MBD CPU time at rtol 1e-6 does not grow (measured ratio 0.18: the stiffer spring
    also slows the mechanism). Asserted within wide bounds: ratio < 2. (With the free length kept
    instead, the preload grows 1000-fold, the mechanism spins far faster and the cost grows with
    the motion: benchmarks/hard_cases.py.)"""
    cpu = {}
    for f in (1.0, 1000.0):
        cpu[f] = min(tb.simulate(registry.stiff_squeezer(f), rtol=1e-6).stats["cpu_time"] for _ in range(2))
    assert cpu[1000.0] / cpu[1.0] < 2.0


def test_chain_n_names_resolve_through_the_builder(tmp_path):
    s = tb.load_scene("chain-100")
    assert len(s.bodies) == 100 and s.name == "chain-100"
    assert "chain-N" in tb.builtin_scenes()
    assert cli.main(["run", "chain-3", "-q", "--t-end", "0.05", "-o", str(tmp_path / "c.csv")]) == 0
    with pytest.raises(tb.SceneError, match="unknown scene"):
        tb.load_scene("chain-0")


def test_auto_linear_solver_switches_at_the_measured_crossover():
    assert ida.choose_linear_solver("auto", ida.SPARSE_CROSSOVER - 1) == "dense"
    assert ida.choose_linear_solver("auto", ida.SPARSE_CROSSOVER) == "sparse"
    assert ida.choose_linear_solver("dense", 10 ** 6) == "dense"
    small = tb.simulate("squeezer-testset", rtol=1e-6)
    assert small.meta["linear_solver"] == "dense" and small.meta["linear_solver_option"] == "auto"


def test_four_bar_chain_file_is_what_the_builder_writes():
    """python/twinbody/scenes/four-bar-chain.toml = tools/derive_four_bar_chain.py's output (the
    script's --check also verifies that every joint closes in position and velocity)."""
    import subprocess
    import sys
    from pathlib import Path

    tool = Path(__file__).resolve().parents[1] / "tools" / "derive_four_bar_chain.py"
    r = subprocess.run([sys.executable, str(tool), "--check"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr


def test_bricard_file_joints_close():
    """Each joint's two points coincide at t = 0 and the axes are y, z, x, y, z, x (the issue's
    geometry); rods are 1 m, 1 kg."""
    cs = compile_scene(tb.load_scene("bricard"))
    sys_ = _core.DaeSystem(cs.model)
    np.testing.assert_allclose(sys_.constraints(cs.q0), 0.0, atol=1e-15)
    s = tb.load_scene("bricard")
    assert [j.axis for j in s.joints] == [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]] * 2
    assert [b.name for b in s.bodies] == [f"rod{k}" for k in range(1, 6)] and all(b.mass == 1.0 for b in s.bodies)
