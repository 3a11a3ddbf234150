"""`twinbody compare`: the side-by-side report of both paths, run from the CLI on short settings.

What is checked: the report folder's files exist; the HTML page embeds its images (no external
file, style sheet or script); the CSV tables hold the numbers the saved Results hold; the paper's
Table 2 is reproduced (crank angle at the Handbook's times with the percentage difference); a
rendered figure holds drawn data (a blank plot fails); failures are recorded and give exit code 1;
a failed write leaves the previous report in place.
"""
from __future__ import annotations

import csv
import json
import re
import statistics
from pathlib import Path

import numpy as np
import pytest

import twinbody as tb
from twinbody import cli
from twinbody.studies import report
from twinbody.studies.profiles import Handbook

SHORT = ["--repeats", "2", "-q"]


def read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def num(s: str) -> float:
    return float(s) if s != "" else float("nan")


def _refuse_sksundae(*a, **k):
    raise AssertionError("the scikit-sundae path was used")


@pytest.fixture(scope="module")
def testset_report(tmp_path_factory):
    """The report's MBD runs go through the native IDA driver: the scikit-sundae integrator is
    made unusable while it is written."""
    from twinbody.solvers import ida_backends

    out = tmp_path_factory.mktemp("rep") / "squeezer-testset"
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(ida_backends.SksundaeIntegrator, "__init__", _refuse_sksundae)
        code = cli.main(["compare", "squeezer-testset", "--t-end", "0.016", "--out", str(out), *SHORT])
    return code, out


@pytest.fixture(scope="module")
def squeezer_report(tmp_path_factory):
    """The paper's scene (0.5 s, drive switched off at 0.1 s) cut to 0.02 s, with both Fig. 8 runs."""
    out = tmp_path_factory.mktemp("rep") / "squeezer"
    code = cli.main(["compare", "squeezer", "--t-end", "0.02", "--smoothing", "5e-4", "--equilibrium-start",
                     "--out", str(out), *SHORT])
    return code, out


SQUEEZER_FIGURES = ["fig03-angles", "fig04-angular-velocities", "fig05-spring-force", "fig06-reaction-B",
                    "fig07-reaction-B-two-dt", "fig08-reaction-B-smoothed", "fig09-potential-energy",
                    "fig10-total-energy", "energy-balance", "drives"]
SQUEEZER_TABLES = ["table1-timing", "solver-work", "table2-crank-angle", "reaction-B", "energy", "differences",
                   "drives", "machine"]


@pytest.mark.parametrize("which", ["testset_report", "squeezer_report"])
def test_report_files_exist(which, request):
    code, out = request.getfixturevalue(which)
    assert code == 0
    for f in SQUEEZER_FIGURES:
        assert (out / "figures" / f"{f}.png").stat().st_size > 10_000, f
    for t in SQUEEZER_TABLES:
        assert (out / "tables" / f"{t}.csv").exists() and (out / "tables" / f"{t}.md").exists(), t
    for r in ("mbd", "fe", "fe2", "fe-smooth"):
        assert (out / "results" / f"{r}.h5").exists(), r
    assert (out / "index.html").exists() and (out / "report.md").exists() and (out / "report.json").exists()
    # nothing left over from the atomic write
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".")]


def test_html_is_self_contained(testset_report):
    _, out = testset_report
    page = (out / "index.html").read_text()
    srcs = re.findall(r"""src\s*=\s*['"]([^'"]*)['"]""", page)
    assert len(srcs) == len(SQUEEZER_FIGURES) + 1  # and the still of the scene at t0 (twinbody.view)
    assert all(s.startswith("data:image/png;base64,") for s in srcs)
    assert "<link" not in page and "url(" not in page and "@import" not in page
    # its scripts are the mechanism view's, inline (no src: checked above): data, viewer, mount
    assert page.count("<script") == 3 and page.index("id='mechanism'") < page.index("id='s0'")
    data = json.loads(re.search(r"id='tbv-report-data'>(.*?)</script>", page, re.S).group(1))
    assert [(r["label"].split(" ")[0], r["visible"]) for r in data["results"]] == \
        [("MBD", True), ("FE", True), ("FE", False), ("FE", False)]
    assert (out / "view.html").stat().st_size > 10_000 and (out / "figures" / "scene-t0.png").exists()
    assert not re.search(r"""href\s*=\s*['"]https?:""", page)
    # every table is on the page
    for t in SQUEEZER_TABLES:
        assert f"id='{t}'" in page


def test_timing_table_holds_the_results_numbers(testset_report):
    _, out = testset_report
    rows = {r["run"]: r for r in read_csv(out / "tables" / "table1-timing.csv")}
    work = {r["run"]: r for r in read_csv(out / "tables" / "solver-work.csv")}
    assert list(rows) == list(work) and len(next(iter(rows.values()))) <= 11  # fits the page (was 17 columns)
    for stem in ("mbd", "fe", "fe2", "fe-smooth"):
        res = tb.Result.load(out / "results" / f"{stem}.h5")
        label, row = next((k, r) for k, r in rows.items() if num(r["steps"]) == res.stats["steps"]
                          and num(r["CPU median [s]"]) == statistics.median(res.stats["cpu_time_repeats"]))
        assert row["status"] == "ok"
        assert int(work[label]["repeats"]) == len(res.stats["cpu_time_repeats"]) == 2
        assert num(row["CPU min [s]"]) == min(res.stats["cpu_time_repeats"])
        if stem != "mbd":  # the stepping loop's CPU is part of the same timed runs' CPU
            assert 0 < num(work[label]["FE stepping CPU median [s]"]) <= num(row["CPU max [s]"])
        if stem == "mbd":
            assert num(work[label]["function evaluations"]) == res.stats["residual_evals"]
            assert num(row["time step [s]"]) == pytest.approx(0.016 / res.stats["steps"], rel=1e-12)
        else:
            assert num(row["time step [s]"]) == res.stats["dt"]


def test_table2_holds_the_results_numbers(testset_report):
    _, out = testset_report
    rows = read_csv(out / "tables" / "table2-crank-angle.csv")
    mbd = tb.Result.load(out / "results" / "mbd.h5")
    fe = tb.Result.load(out / "results" / "fe.h5")
    mcol = next(c for c in rows[0] if c.startswith("MBD") and c.endswith("[rad]"))
    fcol = next(c for c in rows[0] if c.startswith("FE dt 4e-06") and c.endswith("[rad]"))
    for r in rows:
        t = float(r["t [s]"])
        for res, col in ((mbd, mcol), (fe, fcol)):
            k = res.at(t)
            assert res.t[k] == pytest.approx(t, abs=1e-12)          # 4e-6 divides the Handbook's times
            assert float(r[col]) == res.body("K1").angle[k]        # the same number, to the last bit


def test_table2_reproduces_the_paper(testset_report):
    """Paper, Table 2: beta at 0, 5, 10, 15 ms next to the Handbook (Kane's method) with the
    percentage difference. Ours from the consistent start (beta0 = -0.0617139 against the Handbook's
    -0.061994: -0.45 % at t = 0 and most of the +0.09 % at 5 ms); measured, MBD rtol 1e-6: +0.093,
    -0.013, -0.0024 %; FE dt 4e-6: -0.016, -0.075, -0.020 %. The paper's own columns are reproduced
    with its rounding: MBD -1.98, -0.92, -0.17 %, FE -0.32, -0.03, 0.05 %."""
    _, out = testset_report
    rows = read_csv(out / "tables" / "table2-crank-angle.csv")
    hb = Handbook()
    assert [float(r["t [s]"]) for r in rows] == list(hb.times)
    assert [float(r["Handbook beta [rad]"]) for r in rows] == list(hb.values)
    cols = list(rows[0])
    for c in [c for c in cols if c.endswith("[rad]") and c not in ("Handbook beta [rad]",) and not c.startswith("paper")]:
        d = c[:-len(" [rad]")] + " diff [%]"
        for r in rows:
            h = float(r["Handbook beta [rad]"])
            assert float(r[d]) == pytest.approx(100 * (float(r[c]) - h) / h, rel=1e-12)
        diffs = [float(r[d]) for r in rows]
        assert abs(diffs[0] + 0.452) < 0.01                       # the start value, not the solution
        assert abs(diffs[1]) < 0.15 and abs(diffs[2]) < 0.1 and abs(diffs[3]) < 0.03, (c, diffs)
    assert [round(float(r["paper MBD diff [%]"]), 2) for r in rows[1:]] == [-1.98, -0.92, -0.17]
    assert [round(float(r["paper FE diff [%]"]), 2) for r in rows[1:]] == [-0.32, -0.03, 0.05]


def drawn_fraction(png: Path) -> tuple[float, float]:
    """(pixel variance, fraction of coloured pixels): axes, text and grid are grey or black, the
    FE curves are coloured."""
    import matplotlib.image as mpimg

    img = mpimg.imread(png)[..., :3]
    sat = img.max(axis=2) - img.min(axis=2)
    return float(img.var()), float(np.mean(sat > 0.25))


def test_figures_contain_drawn_data(testset_report, tmp_path):
    _, out = testset_report
    for f in ("fig06-reaction-B", "fig03-angles"):
        var, coloured = drawn_fraction(out / "figures" / f"{f}.png")
        assert var > 1e-3 and coloured > 0.001, (f, var, coloured)
    # the same measure on a plot with axes but no data: it must fail
    blank = report.Figure("blank", "blank", "", [[report.Panel("F [N]", [])]])
    p = tmp_path / "blank.png"
    p.write_bytes(report.render(blank))
    assert drawn_fraction(p)[1] < 1e-4


def test_reaction_and_energy_tables(squeezer_report):
    """Joint B (paper, Figs. 6-8): the FE time average is close to MBD, the oscillation is smaller
    at dt = 1e-6 than at 4e-6, and smaller still with the equilibrium start (measured over 0.75-9.5
    ms: (7.7, 14.9) N, (2.0, 3.8) N, equilibrium start (0.04, 0.15) N)."""
    code, out = squeezer_report
    rows = {r["run"]: r for r in read_csv(out / "tables" / "reaction-B.csv")}
    amp = {k: np.array([num(r["oscillation amplitude Fx [N]"]), num(r["oscillation amplitude Fy [N]"])])
           for k, r in rows.items()}
    fe4 = next(k for k in rows if k == "FE dt 4e-06 s")
    fe1 = next(k for k in rows if k == "FE dt 1e-06 s")
    eq = next(k for k in rows if "equilibrium" in k)
    assert np.all(amp[fe1] < amp[fe4] / 3) and np.all(amp[eq] < amp[fe4] / 10)
    assert num(rows[fe4]["RMS |time-averaged FE - MBD| [N]"]) < 0.05 * num(rows[fe4]["RMS |MBD| [N]"])
    assert num(rows[fe1]["dominant frequency [Hz]"]) > 3.5 * num(rows[fe4]["dominant frequency [Hz]"])
    en = read_csv(out / "tables" / "energy.csv")
    assert all(num(r["balance drift (relative)"]) < 1e-4 for r in en)


def test_failed_runs_are_recorded_and_exit_1(tmp_path):
    """An FE run with dt above the critical step of the given kp fails: the other runs go on, the
    report is written with the failure, the exit code is 1."""
    out = tmp_path / "r"
    code = cli.main(["compare", "squeezer-testset", "--t-end", "0.004", "--kp", "1e9", "--dt", "1e-4",
                     "--smoothing", "0", "--out", str(out), "--repeats", "1", "-q"])
    assert code == 1
    rows = read_csv(out / "tables" / "table1-timing.csv")
    assert rows[0]["status"] == "ok" and rows[1]["status"].startswith("failed: dt = 0.0001 s is above the critical")
    assert "Failed: FE kp 1e+09 N/m, dt 0.0001 s" in (out / "index.html").read_text()
    assert (out / "results" / "mbd.h5").exists() and not (out / "results" / "fe.h5").exists()


def test_a_failed_write_keeps_the_old_report(tmp_path, monkeypatch):
    out = tmp_path / "r"
    assert cli.main(["compare", "squeezer-testset", "--t-end", "0.002", "--out", str(out), "--repeats", "1",
                     "--smoothing", "0", "--dt", "4e-6", "-q"]) == 0
    before = (out / "index.html").read_bytes()

    def boom(*a, **k):
        raise RuntimeError("disk full (simulated)")
    monkeypatch.setattr(report, "render", boom)
    with pytest.raises(RuntimeError):
        cli.main(["compare", "squeezer-testset", "--t-end", "0.003", "--out", str(out), "--repeats", "1", "-q"])
    assert (out / "index.html").read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]


def test_robot(tmp_path):
    """The robot (spatial): the paper's figures 13-19 and Table 3 from both paths."""
    out = tmp_path / "robot"
    code = cli.main(["compare", "robot", "--t-end", "0.6", "--out", str(out), "--repeats", "1", "-q"])
    assert code == 0
    rows = read_csv(out / "tables" / "table3-timing.csv")
    assert [r["path"] for r in rows[:2]] == ["MBD", "FE"] and rows[0]["status"] == rows[1]["status"] == "ok"
    for f in ("fig13-15-joint-coordinates", "fig16-18-joint-rates", "fig19-base-reaction"):
        assert drawn_fraction(out / "figures" / f"{f}.png")[0] > 1e-3
    mbd = tb.Result.load(out / "results" / "mbd.h5")
    assert mbd.joint("base").coordinates[-1, 0] > 2.25       # Z1 rises


def test_generic_report_of_a_particle_scene(tmp_path):
    """Scenes outside the paper get the generic profile; a particle has no angle, so the pendulum's
    report shows its position and velocity components, each its own column of the differences
    table (measured over 5 s, FE dt 1e-3 against MBD rtol 1e-6: |dx| 4.6e-5 m, |dy| 5.0e-5 m)."""
    out = tmp_path / "pendulum"
    assert cli.main(["compare", "pendulum", "--t-end", "5", "--dt", "1e-3", "--out", str(out), "--repeats", "1",
                     "-q"]) == 0
    for f in ("positions", "velocities", "reaction-rod", "energy-total"):
        assert drawn_fraction(out / "figures" / f"{f}.png")[0] > 1e-3
    row, = read_csv(out / "tables" / "differences.csv")
    dx, dy = num(row["max |FE - MBD| P1 x [m]"]), num(row["max |FE - MBD| P1 y [m]"])
    assert 0 < dx < 1e-4 and 0 < dy < 1e-4 and dx != dy


def test_both_paths_name_the_joint_types():
    """Result.joint(name).coordinates picks a joint's coordinates by its type; without the types a
    Result takes every joint for revolute (a cylindrical joint would lose its translation)."""
    m = tb.simulate("squeezer-testset", method="mbd", t_end=1e-3)
    f = tb.simulate("squeezer-testset", method="fe", dt=4e-6, t_end=1e-3)
    assert f.names["joint_types"] == m.names["joint_types"] == ["revolute"] * 10


def _double_pendulum(t_end: float) -> tb.Scene:
    """Issue 18's scene: two 1 m bars (1 kg), pinned at the origin and at the first bar's tip."""
    s = tb.Scene("dp", gravity=[0.0, -9.81], t_end=t_end)
    s.add_ground_point("O", [0.0, 0.0])
    s.add_body("bar", mass=1.0, inertia=1 / 12, position=[0.5, 0.0], points={"a": [-0.5, 0.0], "b": [0.5, 0.0]})
    s.add_body("bar2", mass=1.0, inertia=1 / 12, position=[1.5, 0.0], points={"a": [-0.5, 0.0]})
    s.add_revolute("j1", "ground", "O", "bar", "a")
    s.add_revolute("j2", "bar", "b", "bar2", "a")
    return s


def test_generic_fe_step_and_window_follow_the_scene():
    """Issue 18: compare took dt = t_end/2e5 (1e-5 s here: 100,000 steps) whatever the scene. Now
    the generic profile plans it from the MBD run (profiles.plan_fe): 1.2e-4 s, set by the reactions'
    time scale (20 penalty periods within 0.15 of it), with the joints held to 8e-6 of the size,
    below DEFLECTION_TARGET. The plan's predicted deflection is what the FE run measures (the
    penalty law: |lambda| / kp; measured 7.7e-6 against 8.0e-6 predicted), and the time-averaged FE
    reaction follows MBD's within what the window was planned for: a centred average of width
    w <= DISTORTION T_r moves a smooth curve by about (w / T_r)^2 / 24 = 9.4e-4 of itself (the
    profiles module's argument); measured 9e-5 (portable build) to 1.0e-4 (FMA)."""
    from twinbody.studies import profiles
    from twinbody.studies.compare import compare
    from twinbody.studies.comparison_report import reaction_table
    from twinbody.model import compile_scene
    from twinbody.solvers import constraints

    cmp = compare(_double_pendulum(2.0), repeats=1)
    plan, fe = cmp.profile.plan, cmp.runs["fe"].result
    assert fe.stats["dt"] == plan.dt == cmp.profile.fe_dts[0] and fe.stats["steps"] < 20000
    assert plan.dt_reason == "the reactions' time scale" and plan.deflection < profiles.DEFLECTION_TARGET
    measured = fe.joint_violation.max() / constraints.length_scale(compile_scene(cmp.scene))
    assert measured == pytest.approx(plan.deflection, rel=0.2)
    omega = fe.stats["safety"] * 2 * (np.sqrt(1 + fe.stats["damping_ratio"] ** 2) - fe.stats["damping_ratio"]) / plan.dt
    assert profiles.PENALTY_PERIODS * 2 * np.pi / omega <= plan.window * (1 + 1e-9)
    assert plan.window == pytest.approx(profiles.DISTORTION * min(plan.reaction_time, plan.motion_time), rel=1e-12)
    row = dict(zip(*[reaction_table(cmp).columns, reaction_table(cmp).rows[1]]))
    assert row["RMS |time-averaged FE - MBD| [N]"] < profiles.DISTORTION**2 / 24 * row["RMS |MBD| [N]"]


def test_a_short_run_of_a_long_scene_gets_its_statistics(recwarn):
    """Issue 18: a scene of t_end = 100 s compared over 0.2 s got the window t_end/200 = 0.5 s,
    longer than the run: every reaction statistic '-' and numpy's 'Mean of empty slice'. Planned from
    the run, the window fits (at most a tenth of it), every statistic is a number, nothing warns."""
    import warnings

    from twinbody.studies.compare import compare
    from twinbody.studies.comparison_report import energy_table, reaction_table

    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        cmp = compare(_double_pendulum(100.0), t_end=0.2, repeats=1)
        rt, et = reaction_table(cmp), energy_table(cmp)
    assert cmp.profile.window <= 0.02 and cmp.profile.osc == pytest.approx((0.02, 0.18))
    for row in rt.rows + et.rows:
        assert all(x is not None and (not isinstance(x, float) or np.isfinite(x)) for x in row[1:5]), row


def test_generic_report_of_a_spatial_scene_with_spherical_joints():
    """Issue 18: a spatial scene whose joints are all spherical had an empty 'Body motion' section
    and a differences table with only its 'run' column; generic scenes were titled '(paper, Table 1)'
    with three empty paper columns; 'Energy conservation' was both a section and its table; curves on
    top of each other had no difference plot, and the energy balance was not shown. Now: the bodies'
    centres are plotted and compared, the timing table has no paper columns, every figure row ends in
    an 'FE - MBD' panel that holds FE minus MBD at the MBD outputs, the energy balance is a figure."""
    from twinbody.studies.compare import compare
    from twinbody.studies.comparison_report import comparison_report
    from twinbody.studies.profiles import channel, values_at

    s = tb.Scene("spherical-pendulum", dimension=3, gravity=[0.0, 0.0, -9.81], t_end=0.2)
    s.add_ground_point("O", [0.0, 0.0, 0.0])
    s.add_body("L1", mass=1.0, inertia=[0.08, 0.08, 0.01], position=[0.3, 0.0, -0.4], velocity=[0.0, 0.6, 0.0],
               orientation=[0.9486833, 0.0, 0.3162278, 0.0], points={"a": [0.0, 0.0, 0.25], "b": [0.0, 0.0, -0.25]})
    s.bodies[0].orientation = list(np.array(s.bodies[0].orientation) / np.linalg.norm(s.bodies[0].orientation))
    from twinbody.solvers.assembly import assembled_scene

    s.add_joint("top", "spherical", "ground", "L1", point1="O", point2="a")
    s = assembled_scene(s)
    cmp = compare(s, repeats=1)
    rep = comparison_report(cmp)
    sections = {sec.title: sec for sec in rep.sections}
    motion = sections["Body motion"]
    assert [f.key for f in motion.figures] == ["body-positions"]
    diff = next(t for t in motion.tables if t.key == "differences")
    assert diff.columns[1:] == [f"max |FE - MBD| L1 {a} [m]" for a in "xyz"] and all(0 < x < 1e-3 for x in diff.rows[0][1:])
    timing = sections["Runs and CPU time"].tables[0]
    assert timing.title == "Time step and CPU time per path" and not any(c.startswith("paper") for c in timing.columns)
    titles = [sec.title for sec in rep.sections]
    assert not {t.title for sec in rep.sections for t in sec.tables} & set(titles)
    fig = motion.figures[0]
    mbd, fe = cmp.runs["mbd"].result, cmp.runs["fe"].result
    for k, row in enumerate(fig.rows):
        panel = row[-1]
        assert panel.title == ("FE - MBD" if k == 0 else None) and len(panel.series) == 1
        expect = (values_at(fe, ("body", "L1", "position"), mbd.t) - channel(mbd, ("body", "L1", "position")))[:, k]
        np.testing.assert_array_equal(panel.series[0].y, expect)
    energy = [f.key for f in sections["Energy conservation"].figures]
    assert "energy-balance" in energy


# ------------------------------------------------------------------------------- drive forces
M_ROD, L_ROD, W_ROD, G = 2.0, 0.4, 3.0, 9.81


def _driven_rod(reference) -> tb.Scene:
    """A rod (2 kg, centre 0.4 m from its pivot, horizontal at t = 0) turned at a constant 3 rad/s by
    a motion on its revolute joint to the ground, gravity -y: no angular acceleration, so the torque
    the motion takes is the gravity moment's opposite, m g l cos(3 t) (closed form)."""
    s = tb.Scene("driven-rod", dimension=2, gravity=[0.0, -G], t_end=1.0)
    s.add_ground_point("O", [0.0, 0.0])
    s.add_body("rod", mass=M_ROD, inertia=0.03, position=[L_ROD, 0.0], velocity=[0.0, W_ROD * L_ROD],
               angular_velocity=W_ROD, points={"pivot": [-L_ROD, 0.0]})
    s.add_revolute("hinge", "ground", "O", "rod", "pivot")
    s.add_motion("turn", "hinge", f"{W_ROD!r}*t", reference=reference)
    return s


def test_drive_forces_beside_their_reference_in_the_compare_report():
    """Issue 19: the compare report shows each drive's force or torque on both paths beside the
    scene's reference law. The motion's torque on MBD (its multiplier) against the closed form
    m g l cos(w t), at rtol 1e-10: IDA's error test does not cover the multipliers, which converge
    with rtol more slowly than the state (2.3e-4 of m g l at compare's default rtol 1e-6, 4.6e-5 at
    1e-8, 5e-7 at 1e-10, on this scene); held to 1e-4 of m g l, which leaves rtol 1e-10 two orders
    of margin on any build. The table's numbers are the Results' own, recomputed here from
    res.drive and the law; the reference is drawn in the figure."""
    from twinbody.studies.compare import compare
    from twinbody.studies.comparison_report import comparison_report, drive_table
    from twinbody.timelaw import eval_law

    law = f"{M_ROD * G * L_ROD!r}*cos({W_ROD!r}*t)"
    cmp = compare(_driven_rod(law), repeats=1, t_end=0.5, rtol=1e-10)
    table = drive_table(cmp)
    assert table.columns[:2] == ["run", "drive"]
    by_run = {row[0]: dict(zip(table.columns, row)) for row in table.rows}
    scale = M_ROD * G * L_ROD
    for run in cmp.runs.values():
        row, res = by_run[run.label], run.result
        d = res.drive("turn") - eval_law(law, res.t)
        assert row["drive"] == "turn [N m]"
        assert row["RMS |value - reference|"] == pytest.approx(np.sqrt(np.mean(d ** 2)), rel=1e-12)
        assert row["max |value - reference|"] == pytest.approx(np.max(np.abs(d)), rel=1e-12)
        assert row["max |value|"] == pytest.approx(np.max(np.abs(res.drive("turn"))), rel=1e-12)
    mbd = by_run[cmp.run("mbd").label]
    assert mbd["max |value - reference|"] < 1e-4 * scale
    assert mbd["RMS |value - MBD|"] is None
    rep = comparison_report(cmp)
    sec = next(s for s in rep.sections if s.title == "Drive forces")
    fig = sec.figures[0]
    labels = [se.label for se in fig.rows[0][0].series]
    assert "reference" in labels and len(labels) == len(cmp.runs) + 1


def test_drive_reference_is_a_time_law_of_its_drive():
    """A reference is written with the scene (TOML round trip) and validated as a time law: one
    that reads the state, or does not parse, is refused by its key path."""
    s = _driven_rod("1 + t")
    back = tb.Scene.from_dict(__import__("tomllib").loads(s.to_toml()))
    assert back.motions[0].reference == "1 + t" and back.to_toml() == s.to_toml()
    for bad, says in (("q('hinge')", "motion[0].reference"), ("1 +* t", "motion[0].reference")):
        with pytest.raises(tb.SceneError, match=re.escape(says)):
            _driven_rod(bad).validate()


def test_robot_servo_references_are_the_published_laws():
    """robot-servo's actuators carry the force laws of robot.toml (the paper's) as their references
    (tools/derive_robot_servo.py), so its compare report puts the servo forces beside them."""
    servo, robot = tb.load_scene("robot-servo"), tb.load_scene("robot")
    assert [a.name for a in servo.actuators] == [a.name for a in robot.actuators]
    for a, b in zip(servo.actuators, robot.actuators):
        assert a.reference == b.value and a.value != b.value
