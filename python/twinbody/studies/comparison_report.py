"""The report of a comparison (compare.py): the timing, work, Handbook, reaction, drive, energy and
difference tables, the line and reaction figures (the paper's Figs. 5-8), and the report that
holds them with the scene's view (:func:`comparison_report`)."""
from __future__ import annotations

import time

import numpy as np

from .. import analysis as an
from ..scenes.elements import MOTION_COORDINATES
from ..timelaw import eval_law
from .compare import Comparison
from .profiles import PAPER_MACHINE, channel, values_at
from .report import COLORS, Figure, Panel, Report, Section, Series, Table, machine_info, machine_table
from ..view import report_view


# ------------------------------------------------------------------------------------ tables
def timing_table(cmp: Comparison) -> Table:
    """Time step and CPU time per run, with the paper's numbers beside ours where it has them
    (the solver's work per run is in work_table)."""
    p = cmp.profile
    paper_ok = p.paper_timing_of is not None and abs(cmp.t_end - p.paper_timing_of) < 1e-12
    cols = ["path", "run", "time step [s]", "steps", "CPU median [s]", "CPU min [s]", "CPU max [s]", "status"]
    if p.paper_timing:
        cols += ["paper time step [s]", "paper CPU [s]", "paper tolerance"]
    rows = []
    for r in cmp.runs.values():
        o, res = r.spec.options, r.result
        paper = None
        if paper_ok:
            key = "mbd" if r.spec.method == "mbd" else ("fe", o.get("dt"))
            if r.spec.method == "mbd" or not any(k in o for k in ("smoothing", "equilibrium_start", "kp")):
                paper = p.paper_timing.get(key)
        extra = list(paper or (None, None, None)) if p.paper_timing else []
        if res is None:
            rows.append([r.spec.method.upper(), r.label, None, None, None, None, None, f"failed: {r.error}", *extra])
            continue
        st = res.stats
        step = cmp.t_end / max(st["steps"], 1) if r.spec.method == "mbd" else st["dt"]
        rows.append([r.spec.method.upper(), r.label, step, st["steps"], r.cpu_median, min(r.cpu), max(r.cpu), "ok",
                     *extra])
    n = max((len(r.cpu) for r in cmp.runs.values()), default=0)
    cap = (f"CPU: process CPU time of the solve alone, median (min, max) of {n} repeats; MBD time step: the mean "
           f"step t_end/steps of IDA's variable step. Scene load and compile: {1e3 * cmp.build_cpu:.3g} ms CPU.")
    if p.paper_timing:
        cap += (f" The paper's columns: its runs on a {PAPER_MACHINE}, " + ("same scenario." if paper_ok else
                f"given only for the paper's {p.paper_timing_of} s scenario."))
    return Table(p.timing_key + "-timing", p.timing_title, cols, rows, caption=cap)


def work_table(cmp: Comparison) -> Table:
    """What each run's solver did: tolerance or penalty, evaluations, the FE stepping loop's share
    of the CPU time, repeats and the wall time of all of them."""
    cols = ["run", "tolerance or penalty", "steps", "function evaluations", "Jacobian evaluations",
            "FE stepping CPU median [s]", "repeats", "wall, all repeats [s]"]
    rows = []
    for r in cmp.runs.values():
        o, res = r.spec.options, r.result
        st = res.stats if res is not None else {}
        if r.spec.method == "mbd":
            tol = f"rtol {o['rtol']:g}" + (f", atol {o['atol']:g} m" if o.get("atol") else "")
        else:
            if "kp" in o:
                tol = f"kp {o['kp']:g} N/m"
            elif "kp_scale" in st:
                tol = f"kp from dt (x{st['kp_scale']:.3g} of each joint's solo maximum)"
            else:
                tol = "kp from dt"
            tol += f", damping ratio {st.get('damping_ratio', o.get('damping_ratio', 0.1)):g}"
        if res is None:
            rows.append([r.label, tol, None, None, None, None, len(r.cpu), r.wall])
        elif r.spec.method == "mbd":
            rows.append([r.label, tol, st["steps"], st["residual_evals"], st["jacobian_evals"], None, len(r.cpu), r.wall])
        else:
            rows.append([r.label, tol, st["steps"], st["steps"], None, st.get("cpu_time_stepping_median"), len(r.cpu),
                         r.wall])
    return Table("solver-work", "Solver work per run", cols, rows,
                 caption="FE function evaluations: one force evaluation per step. FE stepping CPU: the part of the CPU "
                         "median spent in the C++ stepping loop (the rest: penalty planning, outputs). Wall time: "
                         "every repeat plus, on the FE path, the densely sampled run that feeds the figures.")


def handbook_table(cmp: Comparison) -> Table | None:
    hb = cmp.profile.handbook
    if hb is None:
        return None
    runs = [r for r in cmp.runs.values() if r.ok and not any(k in r.spec.options for k in ("smoothing", "equilibrium_start"))]
    cols = ["t [s]", "Handbook beta [rad]"]
    for r in runs:
        cols += [f"{r.label} [rad]", f"{r.label} diff [%]"]
    cols += ["paper MBD [rad]", "paper FE dt 4e-6 [rad]", "paper MBD diff [%]", "paper FE diff [%]"]
    rows = []
    for i, t in enumerate(hb.times):
        if t > cmp.t_end + 1e-12:
            continue
        h = hb.values[i]
        row = [t, h]
        for r in runs:
            v = float(values_at(r.result, hb.channel, [t])[0])
            row += [v, 100.0 * (v - h) / h]
        row += [hb.paper_mbd[i], hb.paper_fe[i], 100 * (hb.paper_mbd[i] - h) / h, 100 * (hb.paper_fe[i] - h) / h]
        rows.append(row)
    return Table("table2-crank-angle", "Crank angle beta (K1) against the Handbook (paper, Table 2)", cols, rows,
                 digits=6, caption="Difference = 100 (value - Handbook) / Handbook. The Handbook (Kane's method) "
                 "started from beta0 = -0.061994 rad, the scene from the consistent -0.0617139 rad, so a few "
                 "tenths of a percent at 5 ms come from the start alone. FE values at the exact times (the "
                 "nearest step moved by its rate when dt does not divide the time).")


def _averaged(t, f, w):
    return an.moving_average(t, f, w) if len(t) > 2 else f


def reaction_table(cmp: Comparison) -> Table | None:
    rs = cmp.profile.reaction
    mbd = cmp.run("mbd")
    if rs is None or mbd is None:
        return None
    w = cmp.profile.window
    dim = mbd.dense_f.shape[1]
    comps = "xyz"[:dim]
    osc = cmp.profile.osc
    if osc is not None:
        osc = (osc[0], min(osc[1], cmp.t_end - w))
        if not osc[1] > osc[0] + 2 * w:
            osc = None
    tm, fm = mbd.dense_t, mbd.dense_f
    am = _averaged(tm, fm, w)
    sel = (tm >= 0.5 * w) & (tm <= cmp.t_end - 0.5 * w)
    cols = ["run", "RMS |time-averaged FE - MBD| [N]", "RMS |MBD| [N]"]
    cols += [f"oscillation amplitude F{c} [N]" for c in comps] + ["dominant frequency [Hz]"]
    rows = []
    for r in cmp.runs.values():
        if not r.ok or r.dense_t is None:
            continue
        row = [r.label]
        if r.role == "mbd":
            row += [0.0, float(np.sqrt(np.mean(np.sum(fm[sel] ** 2, axis=1))))]
        else:
            a = np.column_stack([np.interp(tm, r.dense_t, _averaged(r.dense_t, r.dense_f, w)[:, k]) for k in range(dim)])
            row += [float(np.sqrt(np.mean(np.sum((a - am)[sel] ** 2, axis=1)))),
                    float(np.sqrt(np.mean(np.sum(fm[sel] ** 2, axis=1))))]
        if osc is not None:
            amp = an.oscillation_amplitude(r.dense_t, r.dense_f, w, *osc)
            row += [float(x) for x in amp]
            kbig = int(np.argmax(amp))
            row.append(None if r.role == "mbd" else an.dominant_frequency(r.dense_t, r.dense_f[:, kbig], w, *osc))
        else:
            row += [None] * (dim + 1)
        rows.append(row)
    oc = f" over {osc[0]:g}-{osc[1]:g} s" if osc else ""
    return Table(f"reaction-{rs.joint}", f"{rs.what.capitalize()} at joint {rs.joint}: FE against MBD", cols, rows,
                 caption=f"Time averages: centred moving averages over {1e3 * w:g} ms of every recorded sample, "
                         f"the MBD curve averaged the same way, compared where the window fits. Oscillation "
                         f"amplitude: sqrt(2) x RMS of the deviation from that average{oc} (on the MBD row: the "
                         f"measure's floor, the reaction's own curvature); frequency: the spectrum's peak of "
                         f"the largest component.")


def energy_table(cmp: Comparison) -> Table:
    tf = cmp.profile.energy_from
    if tf is not None and not tf < cmp.t_end:
        tf = None
    cols = ["run", "total at t0 [J]", "total at end [J]", "drive work [J]", "dissipated by dampers [J]",
            "balance drift (relative)"]
    if tf is not None:
        cols.append(f"total-energy drift after {tf:g} s (relative)")
    rows = []
    for r in cmp.runs.values():
        if not r.ok:
            continue
        res = r.result
        e = res.energy
        bal = e.total - e.work + e.dissipated
        scale = np.max(np.abs(e.total)) + np.max(np.abs(e.work))
        row = [r.label, e.total[0], e.total[-1], e.work[-1], e.dissipated[-1],
               float(np.max(np.abs(bal - bal[0])) / scale) if scale > 0 else 0.0]
        if tf is not None:
            row.append(an.energy_drift(res.t, e.total, tf))
        rows.append(row)
    cap = ("Total = kinetic + potential (+ penalty energy on the FE path). Balance = total - work + dissipated "
           "(constant in an exact solution), its largest change over the run relative to max |total| + max |work|.")
    if tf is not None:
        cap += f" After {tf:g} s nothing works on the mechanism: the total energy must stay constant (paper, Fig. 10)."
    return Table("energy", "Energy balance of each run", cols, rows, caption=cap)


def difference_table(cmp: Comparison) -> Table | None:
    mbd = cmp.run("mbd")
    if mbd is None:
        return None
    chans = [(ch, comp, lab) for ps in cmp.profile.plots for ch, comp, lab in ps.panels if ch[0] != "energy"]
    cols = ["run"] + [f"max |FE - MBD| {lab}" for _, _, lab in chans]
    rows = []
    for r in cmp.runs.values():
        if r.role == "mbd" or not r.ok:
            continue
        row = [r.label]
        for ch, comp, _ in chans:
            d = np.abs(values_at(r.result, ch, mbd.result.t) - channel(mbd.result, ch))
            row.append(float(np.max(d if comp is None else d[:, comp])))
        rows.append(row)
    return Table("differences", "Largest differences between the paths", cols, rows,
                 caption="Over the report grid; FE values moved to the exact output times with their rates.")


MAX_DRIVE_PANELS = 8  # the drive figure shows the first ones (the table lists every drive)


def _drives(cmp: Comparison) -> list[tuple[str, str, object]]:
    """(name, unit, reference law or None) of the scene's drives with one value each, in the Result's
    order: torques (N m), actuators (N or N m), motions (N or N m, what the motion takes)."""
    s = cmp.scene
    jtype = {j.name: j.type for j in s.joints}
    out = [(t.name, "N m", t.reference) for t in s.torques]
    out += [(a.name, "N" if a.kind == "force" else "N m", a.reference) for a in s.actuators]
    for m in s.motions:  # its coordinate as compilation picks it (model.py): given, else the joint's first
        coordinate = m.coordinate or MOTION_COORDINATES[s.dimension][jtype[m.joint]][0]
        out.append((m.name, "N" if coordinate == "translation" else "N m", m.reference))
    return out


def drive_table(cmp: Comparison) -> Table | None:
    """Per run and drive: the drive's largest value, its RMS difference from the MBD run's on the MBD
    output times, and where the scene gives a ``reference`` law, its RMS and largest difference from
    that law at the run's own output times."""
    drives = _drives(cmp)
    if not drives:
        return None
    mbd = cmp.run("mbd")
    cols = ["run", "drive", "max |value|", "RMS |value - MBD|", "RMS |value - reference|", "max |value - reference|"]
    rows = []
    for r in cmp.runs.values():
        if not r.ok:
            continue
        res = r.result
        for name, unit, ref in drives:
            f = res.drive(name)
            vs_mbd = None
            if mbd is not None and r.role != "mbd":
                fm = mbd.result.drive(name)
                vs_mbd = float(np.sqrt(np.mean((np.interp(mbd.result.t, res.t, f) - fm) ** 2)))
            d = None if ref is None else f - eval_law(ref, res.t)
            rows.append([r.label, f"{name} [{unit}]", float(np.max(np.abs(f))), vs_mbd,
                         None if d is None else float(np.sqrt(np.mean(d ** 2))),
                         None if d is None else float(np.max(np.abs(d)))])
    return Table("drives", "Drive forces and torques of each run", cols, rows,
                 caption="The value a drive applies (a torque or actuator: its law at the run's state) or takes "
                         "(a motion: its multiplier on the MBD path, its penalty row's force on the FE path), at the "
                         "recorded outputs. Reference: the drive's `reference` law where the scene gives one "
                         "(e.g. the published force a servo replaces), never applied.")


def drive_figure(cmp: Comparison) -> Figure | None:
    """One panel per drive (the first MAX_DRIVE_PANELS): each run's value, the reference law dotted."""
    drives = _drives(cmp)
    if not drives:
        return None
    panels = []
    for k, (name, unit, ref) in enumerate(drives[:MAX_DRIVE_PANELS]):
        series = []
        for ro, r in cmp.runs.items():
            if not r.ok:
                continue
            is_mbd = ro == "mbd"
            series.append(Series(r.label, r.result.t, r.result.drive(name), color=_color(ro),
                                 lw=1.6 if is_mbd else 1.0, ls="--" if is_mbd else "-", z=3 if is_mbd else 2))
        if ref is not None and series:
            t = series[0].x
            series.append(Series("reference", t, eval_law(ref, t), color="black", lw=1.0, ls=":", z=4))
        panels.append([Panel(f"{name} [{unit}]", series, legend=k == 0,
                             message=None if series else "no successful run to show")])
    more = len(drives) - MAX_DRIVE_PANELS
    cap = "Each drive's value over the run on both paths" + (", its reference law dotted" if any(
        d[2] is not None for d in drives) else "") + "." + (f" {more} more drives in the table." if more > 0 else "")
    return Figure("drives", "Drive forces and torques", cap + _failures_note(cmp, list(cmp.runs)), panels)


# ------------------------------------------------------------------------------------ figures
def _color(role: str) -> str | None:
    return COLORS.get(role)


def line_figures(cmp: Comparison) -> list[Figure]:
    """One figure per PlotSpec: each channel's whole run (and its end), and the difference of each
    FE run from MBD at the MBD outputs (curves that lie on top of each other differ there)."""
    figs = []
    mbd = cmp.run("mbd")
    for ps in cmp.profile.plots:
        roles = [ro for ro in ps.roles if ro in cmp.runs]
        panels = []
        lz = cmp.profile.line_zoom
        xls = (None, ((1 - lz) * cmp.t_end, cmp.t_end)) if lz else (None,)
        for i, (ch, comp, lab) in enumerate(ps.panels):
            series, diffs = [], []
            for ro in roles:
                r = cmp.runs[ro]
                if not r.ok:
                    continue
                y = channel(r.result, ch)
                if comp is not None:
                    y = y[:, comp]
                is_mbd = ro == "mbd"
                series.append(Series(r.label, r.result.t, y, color=_color(ro), lw=1.6 if is_mbd else 1.0,
                                     ls="--" if is_mbd else "-", z=3 if is_mbd else 2))
                if mbd is not None and not is_mbd:
                    d = values_at(r.result, ch, mbd.result.t) - channel(mbd.result, ch)
                    diffs.append(Series(r.label, mbd.result.t, d if comp is None else d[:, comp], color=_color(ro),
                                        lw=1.0))
            msg = None if series else "no successful run to show"
            row = [Panel(lab, series, xlim=xl, message=msg,
                         title=(None if i else ("end of the run" if xl else "whole run")) if lz else None)
                   for xl in xls]
            if mbd is not None and len(roles) > 1:
                row.append(Panel(f"FE - MBD, {lab}", diffs, title=None if i else "FE - MBD", legend=i == 0,
                                 message=None if diffs else "no FE run to compare"))
            panels.append(row)
        cap = ps.caption + _failures_note(cmp, roles)
        figs.append(Figure(ps.key, ps.title, cap, panels))
    return figs


def _failures_note(cmp: Comparison, roles) -> str:
    bad = [cmp.runs[ro] for ro in roles if ro in cmp.runs and not cmp.runs[ro].ok]
    return "".join(f" Not shown: {r.label} failed ({(r.error or '').split('.')[0]})." for r in bad)


def reaction_figures(cmp: Comparison) -> list[Figure]:
    rs = cmp.profile.reaction
    if rs is None:
        return []
    mbd = cmp.run("mbd")
    w = cmp.profile.window
    figs = []
    any_run = mbd or next((r for r in cmp.runs.values() if r.ok), None)
    if any_run is None:
        return []
    dim = any_run.dense_f.shape[1]
    zoom = cmp.profile.zoom
    if zoom is not None and zoom[0] >= cmp.t_end:
        zoom = None
    if zoom is not None:
        zoom = (zoom[0], min(zoom[1], cmp.t_end))
    for key, title, roles, caption in rs.figures:
        present = [ro for ro in roles if ro in cmp.runs]
        if not present:
            continue
        rows = []
        for k in range(dim):
            comp = "xyz"[k]
            cols = []
            for xl in (None, zoom) if zoom else (None,):
                series = []
                for ro in present:
                    r = cmp.runs[ro]
                    if not r.ok:
                        continue
                    c = _color(ro)
                    te, ye = _envelope(r.dense_t, r.dense_f[:, k], 1500, xl)
                    series.append(Series(f"{r.label}, raw", te, ye, color=c, lw=0.5, alpha=0.35, z=1))
                    avg = _averaged(r.dense_t, r.dense_f[:, k], w)
                    ts, ys = _thin(r.dense_t, avg, 20000, xl)
                    series.append(Series(f"{r.label}, averaged over {1e3 * w:g} ms", ts, ys, color=c, lw=1.3, z=2))
                if mbd is not None:
                    series.append(Series(mbd.label, mbd.dense_t, mbd.dense_f[:, k], color="black", lw=1.0, ls="--", z=3))
                ylabel = f"F{comp} [N]"
                cols.append(Panel(ylabel, series, xlim=xl, title=("zoom" if xl else "whole run") if k == 0 else None,
                                  message=None if series else "no successful run to show"))
            rows.append(cols)
        figs.append(Figure(key, title, caption + _failures_note(cmp, present), rows))
    return figs


def _envelope(t, y, bins, xlim):
    """A dense oscillating signal as it looks at figure resolution: its minimum and maximum in each
    of ``bins`` time bins, alternately (all samples when there are not many more than that)."""
    if xlim is not None:
        sel = (t >= xlim[0]) & (t <= xlim[1])
        t, y = t[sel], y[sel]
    if len(t) <= 4 * bins:
        return t, y
    edges = np.linspace(t[0], t[-1], bins + 1)
    idx = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, bins - 1)
    starts = np.searchsorted(idx, np.arange(bins))
    starts = starts[starts < len(t)]
    lo, hi = np.minimum.reduceat(y, starts), np.maximum.reduceat(y, starts)
    tc = 0.5 * (edges[idx[starts]] + edges[idx[starts] + 1])
    out_t = np.repeat(tc, 2)
    out_y = np.empty(2 * len(starts))
    out_y[0::2], out_y[1::2] = lo, hi
    return out_t, out_y


def _thin(t, y, n, xlim):
    """At most about n points of a smooth curve (inside xlim when given)."""
    if xlim is not None:
        sel = (t >= xlim[0]) & (t <= xlim[1])
        t, y = t[sel], y[sel]
    step = max(1, len(t) // n)
    return t[::step], y[::step]


# ------------------------------------------------------------------------------------ report
def comparison_report(cmp: Comparison, *, command: str | None = None) -> Report:
    s = cmp.scene
    lines = [f"Scene {s.name!r} ({s.description or 'no description'}), simulated 0-{cmp.t_end:g} s on both "
             f"paths. Runs: " + "; ".join(r.label for r in cmp.runs.values()) + "."]
    lines.append("MBD path: joints as algebraic constraints with multipliers, integrated by SUNDIALS IDA "
                 "(variable-order BDF). FE path: the same joints as penalty spring-dampers, explicit central "
                 "differences, penalties the largest stable ones for the time step.")
    if cmp.profile.generic:
        lines.append("This scene is not one of the paper's benchmarks: generic figures (first bodies or joint "
                     "coordinates, the first joint's reaction, the energies).")
        if cmp.profile.plan is not None:
            lines.append("Planned from the scene and the MBD run (docs/report.md): " + cmp.profile.plan.describe() + ".")
    tables = [timing_table(cmp), work_table(cmp)]
    info = machine_info()
    tables.append(machine_table(info, {"scene load + compile CPU [s]": cmp.build_cpu,
                                       "wall time of all runs [s]": cmp.wall}))
    sections = [Section("Runs and CPU time", "\n\n".join(lines), [], tables)]
    lf = {f.key: f for f in line_figures(cmp)}
    motion_keys = [k for k in lf if "energy" not in k]
    energy_keys = [k for k in lf if "energy" in k]
    mt = [t for t in (handbook_table(cmp), difference_table(cmp)) if t is not None]
    sections.append(Section("Body motion", "", [lf[k] for k in motion_keys], mt))
    rf = reaction_figures(cmp)
    rt = reaction_table(cmp)
    if rf or rt:
        sections.append(Section("Joint reaction forces",
                                "The FE path's reactions are the penalty forces; they oscillate at the penalty "
                                "frequencies about the MBD reactions, and their time average is what compares.",
                                rf, [rt] if rt else []))
    dt_, df = drive_table(cmp), drive_figure(cmp)
    if dt_ is not None:
        sections.append(Section("Drive forces", "What each drive applies or takes on both paths, beside the scene's "
                                "reference laws where it gives them.", [df], [dt_]))
    sections.append(Section("Energy conservation", "", [lf[k] for k in energy_keys], [energy_table(cmp)]))
    notes = [f"Failed: {r.label}: {r.error}" for r in cmp.failed]
    results = {r.role: r.result for r in cmp.runs.values() if r.ok}
    meta = dict(kind="compare", scene=s.name, scene_hash=s.content_hash(), t_end=cmp.t_end, command=command,
                written=time.strftime("%Y-%m-%d %H:%M:%S"), machine=info, options=cmp.options,
                build_cpu=cmp.build_cpu, wall=cmp.wall,
                runs={r.role: dict(label=r.label, method=r.spec.method, options=r.spec.options, ok=r.ok,
                                   error=r.error, cpu=r.cpu, cpu_median=r.cpu_median, wall=r.wall)
                      for r in cmp.runs.values()})
    head, files = report_view(s, results, {r.role: r.label for r in cmp.runs.values()})
    return Report(f"twinbody: {s.name}, MBD against FE", sections, results, meta, notes, head, files)
