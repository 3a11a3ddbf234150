"""Hard cases (issue "hard cases"): long runs, singular and redundant mechanisms, stiffness, scale.

MBD side (this script, now): the pendulum against its exact solution at several tolerances over
2000 s; the N-four-bar chain through its singular passages against the 1-DOF oracle; Bricard's
redundant loop; the stiff squeezer's CPU ratio; chain-N scaling with the dense and the sparse
linear solver, the fitted exponent of CPU time against the number of coordinates and the
sparse/dense crossover (which sets twinbody.solvers.ida.SPARSE_CROSSOVER).

FE side: the pendulum (particles, a distance joint) at three step sizes, undamped and with the
default penalty damping: its bounded energy error; the four-bar chain at four step sizes (kp
planned from dt) against the oracle and MBD, with its deflections and branch spread at the
singular passages and the energy its penalty dampers take; Bricard's motion; the stiff squeezer's
FE critical step and CPU ratios (kp from dt, and a sweep of given kp showing where the spring, not
the penalties, sets the step); the FE column of the chain-N study (kp = CHAIN_KP at every N,
dt = 0.9 x critical), its exponents and the FE/MBD crossover.

    python benchmarks/hard_cases.py [--quick] [--out benchmarks/hard_cases.md] [--figures DIR]

CPU times are process times of the solve alone (Result.stats["cpu_time"]), minimum of --repeats
runs; the FE path's CPU per simulated second is that of its stepping loop (stats["cpu_time_stepping"]),
its setup (planning the penalties) is listed apart. --quick shortens the pendulum to 100 s, the
scaling study to N <= 300 and the four-bar chain's FE runs to two step sizes.
"""
from __future__ import annotations

import argparse
import math
import platform
import sys
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
warnings.filterwarnings("ignore")

import twinbody as tb  # noqa: E402
from twinbody.scenes import registry  # noqa: E402
from twinbody.solvers import explicit, ida, penalty  # noqa: E402
from oracles import chain, four_bar, pendulum  # noqa: E402

LINES: list[str] = []


def out(line: str = "") -> None:
    print(line, flush=True)
    LINES.append(line)


def cpu_of(fn, repeats: int):
    best, res = math.inf, None
    for _ in range(repeats):
        res = fn()
        best = min(best, res.stats["cpu_time"])
    return best, res


def pendulum_section(t_end: float):
    out(f"## pendulum: point mass on a 1 m rod, released horizontal, {t_end:g} s (exact: Jacobi elliptic functions)")
    out("")
    out("| method | rtol | error at 10 s (m) | error at t_end (m) | max error (m) | energy drift at t_end (J) | "
        "max energy error (J) | CPU (s) | steps |")
    out("|---|---|---|---|---|---|---|---|---|")
    times = np.linspace(0.0, t_end, int(round(t_end / 0.5)) + 1)
    rows = []
    for rtol in (1e-6, 1e-8, 1e-10, 1e-11, 1e-12):
        r = tb.simulate("pendulum", rtol=rtol, t_end=t_end, output_times=times)
        _, _, p, _ = pendulum.solve(r.t)
        err = np.linalg.norm(r.body("P1").position - p, axis=1)
        E = r.energy.total
        rows.append((rtol, err, E))
        out(f"| mbd (ggl) | {rtol:g} | {err[r.at(10.0)]:.2e} | {err[-1]:.2e} | {err.max():.2e} | {E[-1] - E[0]:.2e} | "
            f"{np.abs(E - E[0]).max():.2e} | {r.stats['cpu_time']:.2f} | {r.stats['steps']} |")
    fe_rows = []
    for dt in (1e-3, 5e-4, 2.5e-4):
        for zeta in (0.0, 0.1):
            r = tb.simulate("pendulum", method="fe", dt=dt, damping_ratio=zeta, t_end=t_end, output_times=times)
            _, _, p, _ = pendulum.solve(r.t)
            err = np.linalg.norm(r.body("P1").position - p, axis=1)
            B = r.energy.balance  # K + V + V_pen - W + D (D: taken by the penalty dampers)
            if zeta == 0.0:
                fe_rows.append((dt, err, B))
            out(f"| fe, penalty damping {zeta:g} | dt {dt:g} | {err[r.at(10.0)]:.2e} | {err[-1]:.2e} | {err.max():.2e} | "
                f"{B[-1] - B[0]:.2e} | {np.abs(B - B[0]).max():.2e} | {r.stats['cpu_time']:.2f} | {r.stats['steps']} |")
    out("")
    out("FE energy columns: the balance K + V + V_pen - W + D. Undamped, central differences are symplectic: "
        "the energy error is bounded (the same largest deviation at the start and at the end) and O(dt^2). "
        "With penalty damping the dampers see the half-step velocity before, so the damper work booked differs "
        "from what the penalty mode loses by O((omega dt)^2) and the balance moves slowly.")
    out("")
    return times, rows, fe_rows


FB_FE_DTS = (1e-4, 5e-5, 2.5e-5, 1.25e-5)  # s: FE steps of the four-bar chain (kp planned from each)


def four_bar_section(repeats: int, fe_dts=FB_FE_DTS):
    out("## four-bar-chain (N = 40): 20 s through the horizontal (singular) position, B0 vs the 1-DOF oracle")
    out("")
    out("| method | formulation | rtol / dt | outcome | max B0 error (m) | B0 error at 20 s (m) | branch spread (rad) | "
        "max energy error (J) | CPU (s) |")
    out("|---|---|---|---|---|---|---|---|---|")
    ts = np.linspace(0.0, 20.0, 2001)
    th, _, B0 = four_bar.solve(ts)
    traj = {}
    for form, rtol in (("ggl", 1e-6), ("ggl", 1e-7), ("ggl", 1e-8), ("ggl", 1e-9), ("index1", 1e-6),
                       ("index3", 1e-6)):
        try:
            r = tb.simulate("four-bar-chain", rtol=rtol, formulation=form, output_times=ts)
            npass = len(r.stats.get("singular_passages", []))
            outcome = (f"20 s, {len(r.stats['singular_configurations'])} passages reported"
                       + (f", {npass} stalls crossed at rtol {ida.SINGULAR_RTOL:g}" if npass else ""))
        except tb.SolverError as e:
            r = e.partial
            if "energy balance" in str(e):
                outcome = (f"20 s, refused by the energy check ({r.stats['energy_balance_error']:.1%} of the energy "
                           f"scale), {len(r.stats['singular_configurations'])} passages reported")
            elif "singular" in str(e):
                outcome = f"stalled at t = {e.time:.4g} s (reported: singular configuration)"
            else:
                outcome = f"failed at t = {e.time:.4g} s"
        P = four_bar.b0_of(r)
        err = np.linalg.norm(P - B0[:len(P)], axis=1)
        E = r.energy.total
        traj[(form, rtol)] = (r.t, P)
        out(f"| mbd | {form} | {rtol:g} | {outcome} | {err.max():.3g} | {err[-1]:.3g} | "
            f"{four_bar.branch_spread(r).max():.2g} | {np.abs(E - E[0]).max():.3g} | {r.stats['cpu_time']:.2f} |")
    fe = {}
    for dt in fe_dts:  # kp from dt (the planner's largest stable penalties at 0.9 of the critical step)
        cpu, r = cpu_of(lambda: tb.simulate("four-bar-chain", method="fe", dt=dt, output_times=ts), repeats)
        fe[dt] = r
        P = four_bar.b0_of(r)
        err = np.linalg.norm(P - B0, axis=1)
        Eb = r.energy.balance
        traj[("fe", dt)] = (r.t, P)
        out(f"| fe | penalty, kp from dt | dt {dt:g} | 20 s, {four_bar.passages(r.body('V0').angle)} passages | "
            f"{err.max():.3g} | {err[-1]:.3g} | {four_bar.branch_spread(r).max():.2g} | {np.abs(Eb - Eb[0]).max():.3g} "
            f"(balance) | {cpu:.2f} |")
    out("")
    out(f"Oracle: {four_bar.passages(th)} passages of the horizontal position in 20 s; "
        "branch spread = largest difference between the angles of the 41 vertical links (0 on the physical branch). "
        "FE energy error: of the balance K + V + V_pen - W + D (the penalty dampers' dissipation D counted).")
    out("")
    ref_t, ref_P = traj[("ggl", 1e-8)]
    sing = four_bar.near_singular(th)
    out(f"FE path in detail (MBD reference: GGL at rtol 1e-8; singular passages: the output times where the oracle's "
        f"|sin th| < {four_bar.SINGULAR_SIN:g}, {int(sing.sum())} of {len(ts)}):")
    out("")
    out("| dt (s) | critical dt (s) | kp O / L,R (N/m) | max B0 vs oracle (m) | order | max B0 vs MBD (m) | "
        "max deflection (m) | at passages (m) | spread at passages (rad) | dissipated D at 20 s (J) | "
        "balance error (J) | steps | us/step |")
    out("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    prev = None
    for dt, r in fe.items():
        P = four_bar.b0_of(r)
        err = np.linalg.norm(P - B0, axis=1).max()
        vs_mbd = np.linalg.norm(P[:len(ref_P)] - ref_P, axis=1).max()
        order = f"{math.log(prev[1] / err) / math.log(prev[0] / dt):.2f}" if prev else ""
        prev = (dt, err)
        d = r.constraint_violation
        spread = four_bar.branch_spread(r)
        Eb = r.energy.balance
        st = r.stats
        out(f"| {dt:g} | {st['critical_dt']:.3g} | {st['kp']['O0']:.3g} / {st['kp']['L0']:.3g} | {err:.3g} | {order} | "
            f"{vs_mbd:.3g} | {d.max():.2g} | {d[sing].max():.2g} | {spread[sing].max():.2g} | "
            f"{r.energy.dissipated[-1]:.3g} | {np.abs(Eb - Eb[0]).max():.2g} | {st['steps']} | {st['us_per_step']:.3g} |")
    out("")
    out("Order: log(error ratio) / log(dt ratio) of the max B0 error against the oracle between successive steps.")
    out("")
    for zeta in (0.3, 0.0):  # where the dissipated energy comes from: the penalty damping ratio (default 0.1)
        r = tb.simulate("four-bar-chain", method="fe", dt=fe_dts[0], damping_ratio=zeta, safety=0.5, output_times=ts)
        err = np.linalg.norm(four_bar.b0_of(r) - B0, axis=1)
        pen = r.energy.penalty
        grow = [f"{r.t[np.argmax(pen > x)]:.3g} s" if (pen > x).any() else "-" for x in (1e-2, 1e-1, 1.0, 10.0)]
        out(f"- dt {fe_dts[0]:g}, safety 0.5, damping ratio {zeta:g}: max B0 error {err.max():.3g} m, dissipated "
            f"{r.energy.dissipated[-1]:.3g} J, penalty energy at 20 s {pen[-1]:.3g} J (max {pen.max():.3g} J; first "
            f"above 0.01 / 0.1 / 1 / 10 J at {' / '.join(grow)}), branch spread {four_bar.branch_spread(r).max():.2g} rad")
    out("")
    return ts, B0, traj


def bricard_section(repeats: int):
    out("## bricard: redundant loop (Grubler 0, mobility 1), 10 s from rest")
    out("")
    from twinbody.solvers import dof

    rep = dof.analyse("bricard")
    out("```")
    out(rep.describe())
    out("```")
    out("")
    out("| method | rtol | removed rows | P3 = (1, -1, 0) at 10 s (m) | max energy error (J) | max violation (m) | CPU (s) |")
    out("|---|---|---|---|---|---|---|")
    from twinbody.model import quat_to_matrix

    for rtol in (1e-6, 1e-8, 1e-10):
        cpu, r = cpu_of(lambda: tb.simulate("bricard", rtol=rtol), repeats)
        b = r.body("rod2")
        R = quat_to_matrix(b.orientation[-1])
        p = b.position[-1] + R @ np.array([0.0, -0.5, 0.0])
        E = r.energy.total
        out(f"| mbd | {rtol:g} | {', '.join(r.meta['redundant_rows'])} | ({p[0]:.6f}, {p[1]:.6f}, {p[2]:.6f}) | "
            f"{np.abs(E - E[0]).max():.2e} | {r.constraint_violation.max():.1e} | {cpu:.3f} |")
    for dt in (1e-4, 5e-5):  # penalties: the redundant row is just one more spring (no rank to lose)
        cpu, r = cpu_of(lambda: tb.simulate("bricard", method="fe", dt=dt), repeats)
        b = r.body("rod2")
        R = quat_to_matrix(b.orientation[-1])
        p = b.position[-1] + R @ np.array([0.0, -0.5, 0.0])
        E = r.energy
        out(f"| fe | dt {dt:g} | (penalties: none) | ({p[0]:.6f}, {p[1]:.6f}, {p[2]:.6f}) | "
            f"{np.abs(E.balance - E.balance[0]).max():.2e} (balance) | {r.constraint_violation.max():.1e} | {cpu:.3f} |")
    out("")


STIFF_FE_DT = 4e-6           # s: the squeezer's FE step (tests/test_fe_squeezer.py); kp planned from it
STIFF_KP_SWEEP = (1e9, 1e8, 1e7, 1e6, 1e5, 1e4, 1e3, 1e2)  # N/m: given penalties, every joint


def stiff_section(repeats: int):
    out("## stiff squeezer: spring 1000 times stiffer")
    out("")
    out("| variant | rtol / dt | CPU k (s) | CPU 1000 k (s) | ratio | steps k | steps 1000 k | crank angle at 0.5 s, k / 1000 k (rad) |")
    out("|---|---|---|---|---|---|---|---|")
    scene = registry.stiff_squeezer
    fe = {}
    for method in ("mbd", "fe"):
        for keep in (True, False):
            opts = dict(rtol=1e-6) if method == "mbd" else dict(method="fe", dt=STIFF_FE_DT)
            name = "same preload (free length moved)" if keep else "same free length (preload x1000)"
            step = f"{opts['rtol']:g}" if method == "mbd" else f"dt {STIFF_FE_DT:g}, kp from dt"
            c1, r1 = cpu_of(lambda: tb.simulate(scene(1.0, keep_preload=keep), **opts), repeats)
            try:
                c2, r2 = cpu_of(lambda: tb.simulate(scene(1000.0, keep_preload=keep), **opts), repeats)
            except tb.SolverError as e:  # the FE path stops where its penalties jam the preloaded mechanism
                out(f"| {method}, {name} | {step} | {c1:.3f} | stopped at t = {e.time:.3g} s: "
                    f"{str(e).split(': ', 1)[1].split(';')[0]} | | {r1.stats['steps']} | | |")
                continue
            fe[keep] = (r1, r2)
            out(f"| {method}, {name} | {step} | {c1:.3f} | {c2:.3f} | {c2 / c1:.2f} | {r1.stats['steps']} | "
                f"{r2.stats['steps']} | {r1.body('K1').angle[-1]:.4g} / {r2.body('K1').angle[-1]:.4g} |")
    out("")
    m = tb.simulate(scene(1000.0, keep_preload=False), rtol=1e-8, t_end=0.05, output_times=[0.0, 0.01, 0.05])
    cells = []
    for dt in (4e-6, 1e-6, 2.5e-7, 1e-7):
        r = tb.simulate(scene(1000.0, keep_preload=False), method="fe", dt=dt, t_end=0.05,
                        output_times=[0.0, 0.01, 0.05], max_dissipation=None)  # to see the jam, not stop at it
        cells.append(f"dt {dt:g}: {r.body('K1').angle[-1]:.4g} rad, {r.energy.dissipated[-1]:.3g} J dissipated")
    out(f"Same free length (1000 k, preload x1000, {m.energy.total[0]:.4g} J of spring energy): crank angle at 0.05 s, "
        f"MBD rtol 1e-8: {m.body('K1').angle[-1]:.4g} rad; FE (kp from dt, max_dissipation off): " + "; ".join(cells)
        + ". With the default max_dissipation = 0.1 the FE runs that jam stop with a SolverError.")
    out("")
    r1, r2 = fe[True]
    s1, s2 = r1.stats, r2.stats
    out(f"FE critical step (same preload, kp planned from dt = {STIFF_FE_DT:g} s): {s1['critical_dt']:.4g} s with k, "
        f"{s2['critical_dt']:.4g} s with 1000 k (ratio {s2['critical_dt'] / s1['critical_dt']:.4f}), limited by "
        f"{s1['limiting']} / {s2['limiting']}; the spring's own stable step 2 / sqrt(k / m_eff) (m_eff "
        f"{s1['spring_m_eff']['spring']:.4g} kg along the spring): {s1['spring_dt']['spring']:.4g} s -> "
        f"{s2['spring_dt']['spring']:.4g} s (ratio {s2['spring_dt']['spring'] / s1['spring_dt']['spring']:.4f}; "
        f"1/sqrt(1000) = {1 / math.sqrt(1000):.4f}). The penalties that hold the joints are stiffer than even the "
        "1000 k spring, so the spring does not set the FE step and the FE cost does not change.")
    out("")
    out("Given kp (same at every joint, same preload): the model's critical step with k and with 1000 k, and the "
        "joints' largest penalty deflection over the first 0.03 s with 1000 k at 0.9 of the critical step:")
    out("")
    out("| kp (N/m) | critical dt k (s) | limited by | critical dt 1000 k (s) | limited by (share) | ratio | "
        "max deflection 1000 k (m) |")
    out("|---|---|---|---|---|---|---|")
    for kp in STIFF_KP_SWEEP:
        p1, p2 = explicit.plan(scene(1.0), kp=kp), explicit.plan(scene(1000.0), kp=kp)
        try:
            dev = f"{tb.simulate(scene(1000.0), method='fe', kp=kp, t_end=0.03).constraint_violation.max():.2g}"
        except tb.SolverError as e:
            dev = f"stopped at t = {e.time:.3g} s ({e.partial.meta.get('error', '')})"
        out(f"| {kp:g} | {p1.critical_dt:.3g} | {p1.limiting} | {p2.critical_dt:.3g} | {p2.limiting} "
            f"({p2.limiting_share:.2f}) | {p2.critical_dt / p1.critical_dt:.4f} | {dev} |")
    out("")
    out("The sqrt(1000) shrink of the critical step (and the cost growing by 31.6) appears only where the spring "
        "sets the step in both models, i.e. with penalties too soft to hold the joints (kp <= 1e2 N/m here).")
    out("")
    out("Accuracy at a given cost (same preload): largest error of the crank angle K1 over 0.5 s (101 outputs) "
        "against MBD at rtol 1e-10:")
    out("")
    out("| run | error k (rad) | CPU k (s) | error 1000 k (rad) | CPU 1000 k (s) |")
    out("|---|---|---|---|---|")
    ts = np.linspace(0.0, 0.5, 101)
    ref = {f: tb.simulate(scene(f), rtol=1e-10, output_times=ts).body("K1").angle for f in (1.0, 1000.0)}
    for name, opts in [(f"mbd rtol {rt:g}", dict(rtol=rt)) for rt in (1e-6, 1e-8)] + \
                      [(f"fe dt {dt:g}", dict(method="fe", dt=dt)) for dt in (4e-6, 1e-6, 2.5e-7)]:
        cells = []
        for f in (1.0, 1000.0):
            cpu, r = cpu_of(lambda: tb.simulate(scene(f), output_times=ts, **opts), repeats)
            cells.append(f"{np.abs(r.body('K1').angle - ref[f]).max():.2g} | {cpu:.3f}")
        out(f"| {name} | {' | '.join(cells)} |")
    out("")
    out(f"K1's range over the 0.5 s: {np.ptp(ref[1.0]):.4g} rad with k (the crank spins), {np.ptp(ref[1000.0]):.3g} "
        "rad with 1000 k (the crank rocks): with 1000 k the FE error at dt 4e-6 is as large as the motion; the penalties' compliance "
        "(kp 1e8..4e9 N/m against the spring's 4.5e6 N/m) is no longer negligible.")
    out("")


CHAIN_KP = chain.FE_KP  # N/m at every joint and every N (tests/oracles/chain.py says why)


def fit_exponent(data: dict, nmin: int = 30):
    """Least-squares exponent p of data[N] ~ nq^p, nq = 3 N, over N >= nmin; (p, the Ns used) or None."""
    ns = sorted(data)
    big = [n for n in ns if n >= nmin] or ns
    if len(big) < 2:
        return None
    return np.polyfit(np.log([3 * n for n in big]), np.log([data[n] for n in big]), 1)[0], big


def chain_fe(n: int, t_end: float, repeats: int, **kw):
    """The FE path on chain-n with kp = CHAIN_KP: (CPU per simulated second of the stepping, Result of
    the fastest run)."""
    best, res = math.inf, None
    for _ in range(repeats):
        r = tb.simulate(f"chain-{n}", method="fe", kp=CHAIN_KP, t_end=t_end, **kw)
        if r.stats["cpu_time_stepping"] < best:
            best, res = r.stats["cpu_time_stepping"], r
    return best / t_end, res


def scaling_section(Ns, repeats: int, t_end: float, dense_max: int, accuracy_ns=(10, 100)):
    out(f"## chain-N scaling: planar chain of N rods (0.1 m, 0.1 kg) falling from the horizontal, {t_end:g} s, "
        f"MBD at rtol 1e-6 (GGL), FE with kp = {CHAIN_KP:g} N/m at 0.9 x its critical step")
    out("")
    out("| N | coordinates | DAE unknowns | dense CPU/s (s) | sparse CPU/s (s) | steps | Jacobians | FE CPU/s (s) | "
        "FE / best MBD |")
    out("|---|---|---|---|---|---|---|---|---|")
    data = {"dense": {}, "sparse": {}, "fe": {}}
    fe_runs = {}
    for n in Ns:
        cells = []
        steps = jacs = None
        for ls in ("dense", "sparse"):
            if ls == "dense" and n > dense_max:
                cells.append("(not run: dense LU)")
                continue
            cpu, r = cpu_of(lambda: tb.simulate(f"chain-{n}", rtol=1e-6, t_end=t_end, linear_solver=ls), repeats)
            data[ls][n] = cpu / t_end
            steps, jacs = r.stats["steps"], r.stats["jacobian_evals"]
            cells.append(f"{cpu / t_end:.4g}")
        data["fe"][n], fe_runs[n] = chain_fe(n, t_end, repeats)
        best = min(data[ls][n] for ls in ("dense", "sparse") if n in data[ls])
        out(f"| {n} | {3 * n} | {10 * n} | {cells[0]} | {cells[1]} | {steps} | {jacs} | {data['fe'][n]:.4g} | "
            f"{data['fe'][n] / best:.2f} |")
    out("")
    us = {n: r.stats["us_per_step"] for n, r in fe_runs.items()}
    for name, d in (("dense", data["dense"]), ("sparse", data["sparse"]), ("FE", data["fe"]), ("FE per step", us)):
        fit = fit_exponent(d)
        if fit:
            what = "CPU per step" if name == "FE per step" else "CPU per simulated second"
            out(f"- {name.split()[0]}: {what} ~ nq^{fit[0]:.2f} (least-squares fit over N = {fit[1]})")
    out("")
    out("FE path in detail (FE CPU/s: the stepping loop's CPU per simulated second; setup: planning the penalties "
        f"and the critical step (dense quadratic eigenproblem up to {penalty.DENSE_MAX_DOFS} coordinates, Lanczos "
        "above) and building the Result):")
    out("")
    out("| N | critical dt (s) | dt (s) | limited by | steps | us/step | ns per step and link | FE CPU/s (s) | "
        "setup CPU (s) | max deflection (m) |")
    out("|---|---|---|---|---|---|---|---|---|---|")
    for n, r in fe_runs.items():
        st = r.stats
        out(f"| {n} | {st['critical_dt']:.4g} | {st['dt']:.4g} | {st['limiting']} | {st['steps']} | "
            f"{st['us_per_step']:.3g} | {1e3 * st['us_per_step'] / n:.3g} | {data['fe'][n]:.4g} | "
            f"{st['cpu_time'] - st['cpu_time_stepping']:.3g} | {r.constraint_violation.max():.2g} |")
    out("")
    cross = []
    for ls in ("dense", "sparse"):
        ns = sorted(set(data[ls]) & set(data["fe"]))
        below = [n for n in ns if data["fe"][n] < data[ls][n]]
        ratios = ", ".join(f"N = {n}: {data['fe'][n] / data[ls][n]:.2f}" for n in ns)
        where = (f"FE cheaper from N = {below[0]}" if below and all(n in below for n in ns if n >= below[0])
                 else (f"FE cheaper at N = {below}" if below else "MBD cheaper at every N"))
        cross.append(f"- FE / MBD {ls} CPU per simulated second: {ratios} ({where})")
    for line in cross:
        out(line)
    out("")
    if accuracy_ns:
        out("Accuracy of the two paths compared (largest link-centre position error over 1 s against MBD at rtol "
            "1e-10, at the FE output times). The FE error goes like 1/kp (dt^2, dt = 0.9 x critical ~ 1/sqrt(kp)); "
            "'matched' is the kp that brings it to the MBD error, kp x (FE error / MBD error):")
        out("")
        out(f"| N | FE, kp {CHAIN_KP:g} (m) | MBD, rtol 1e-6 (m) | matched kp (N/m) | FE error, matched (m) | "
            "FE CPU/s, matched (s) | MBD sparse CPU/s (s) | FE / MBD sparse, matched |")
        out("|---|---|---|---|---|---|---|---|")
        for n in accuracy_ns:
            e_fe, e_mbd, _ = chain.errors(n, CHAIN_KP)
            kp_m = CHAIN_KP * max(e_fe / e_mbd, 1.0)
            e_m, _, r = chain.errors(n, kp_m)
            cpu = r.stats["cpu_time_stepping"] / r.t[-1]
            sp = data["sparse"].get(n)
            out(f"| {n} | {e_fe:.2g} | {e_mbd:.2g} | {kp_m:.3g} | {e_m:.2g} | {cpu:.4g} | "
                f"{'' if sp is None else f'{sp:.4g}'} | {'' if sp is None else f'{cpu / sp:.2f}'} |")
        out("")
    return data


def crossover_section(repeats: int):
    out("## sparse/dense crossover (chain-N, 1 s, rtol 1e-6)")
    out("")
    out("| N | DAE unknowns | dense CPU (s) | sparse CPU (s) | sparse / dense |")
    out("|---|---|---|---|---|")
    first = None
    for n in (3, 5, 8, 10, 12, 15, 20, 25, 30, 50):
        cd, _ = cpu_of(lambda: tb.simulate(f"chain-{n}", rtol=1e-6, linear_solver="dense"), repeats)
        cs_, _ = cpu_of(lambda: tb.simulate(f"chain-{n}", rtol=1e-6, linear_solver="sparse"), repeats)
        out(f"| {n} | {10 * n} | {cd:.4f} | {cs_:.4f} | {cs_ / cd:.2f} |")
        if first is None and cs_ < cd:
            first = 10 * n
    out("")
    out(f"Sparse first faster at {first} DAE unknowns; twinbody.solvers.ida.SPARSE_CROSSOVER = {ida.SPARSE_CROSSOVER} "
        "(linear_solver='auto' switches there).")
    out("")


def figures(fdir: Path, pend, fb, scaling):
    """PNG figures of the sections that were run (pend, fb, scaling: their return values, or None)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fdir.mkdir(parents=True, exist_ok=True)
    if pend:
        times, rows, fe_rows = pend
        fig, ax = plt.subplots(1, 2, figsize=(10, 4))
        for rtol, err, E in rows:
            ax[0].semilogy(times, np.maximum(err, 1e-16), label=f"MBD rtol {rtol:g}")
            ax[1].semilogy(times, np.maximum(np.abs(E - E[0]), 1e-16), label=f"MBD rtol {rtol:g}")
        for dt, err, E in fe_rows:
            ax[0].semilogy(times, np.maximum(err, 1e-16), "--", label=f"FE dt {dt:g}")
            ax[1].semilogy(times, np.maximum(np.abs(E - E[0]), 1e-16), "--", label=f"FE dt {dt:g}")
        ax[0].set(xlabel="t (s)", ylabel="position error (m)", title="pendulum vs exact")
        ax[1].set(xlabel="t (s)", ylabel="|E - E0| (J)", title="energy error (FE: undamped penalties)")
        ax[0].legend()
        fig.tight_layout()
        fig.savefig(fdir / "pendulum.png", dpi=100)
        plt.close(fig)
    if fb:
        ts, B0, traj = fb
        fig, ax = plt.subplots(1, 2, figsize=(12, 4))
        ax[0].plot(ts, B0[:, 0], "k-", lw=2, label="1-DOF oracle")
        for (form, rtol), (t, P) in traj.items():
            label = f"FE dt {rtol:g}" if form == "fe" else f"MBD {form} {rtol:g}"
            ax[0].plot(t, P[:, 0], "--" if form == "fe" else "-", label=label)
            if form == "fe" or (form, rtol) == ("ggl", 1e-8):
                err = np.linalg.norm(P - B0[:len(P)], axis=1)
                ax[1].semilogy(t, np.maximum(err, 1e-12), label=label)
        ax[0].set(xlabel="t (s)", ylabel="x of B0 (m)", title="four-bar-chain: B0")
        ax[1].set(xlabel="t (s)", ylabel="|B0 - oracle| (m)", title="four-bar-chain: B0 error")
        ax[0].legend(fontsize=7)
        ax[1].legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(fdir / "four_bar_B0.png", dpi=100)
        plt.close(fig)
    if scaling:
        fig, ax = plt.subplots(figsize=(6, 4))
        for key, d in scaling.items():
            ns = sorted(d)
            label = f"FE (kp {CHAIN_KP:g} N/m)" if key == "fe" else f"MBD {key}"
            ax.loglog([3 * n for n in ns], [d[n] for n in ns], "s--" if key == "fe" else "o-", label=label)
        ax.set(xlabel="coordinates", ylabel="CPU s per simulated s", title="chain-N scaling")
        ax.legend()
        fig.tight_layout()
        fig.savefig(fdir / "scaling.png", dpi=100)
        plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", type=Path, default=None, help="write the report (Markdown)")
    ap.add_argument("--figures", type=Path, default=None, help="write PNG figures to this folder (matplotlib)")
    ap.add_argument("--sections", nargs="+", default=["pendulum", "four-bar", "bricard", "stiff", "scaling", "crossover"])
    args = ap.parse_args(argv)
    out(f"# Hard cases: machine {platform.machine()}, python {platform.python_version()}, twinbody {tb.__version__}")
    out("")
    pend = fb = scal = None
    if "pendulum" in args.sections:
        pend = pendulum_section(100.0 if args.quick else 2000.0)
    if "four-bar" in args.sections:
        fb = four_bar_section(args.repeats, FB_FE_DTS[:2] if args.quick else FB_FE_DTS)
    if "bricard" in args.sections:
        bricard_section(args.repeats)
    if "stiff" in args.sections:
        stiff_section(args.repeats)
    if "scaling" in args.sections:
        Ns = [10, 30, 100, 300] if args.quick else [10, 30, 100, 300, 1000]
        scal = scaling_section(Ns, 1 if not args.quick else args.repeats, 1.0, dense_max=300,
                               accuracy_ns=(10, 100) if args.quick else (10, 100, 300))
    if "crossover" in args.sections:
        crossover_section(args.repeats)
    if args.figures:
        figures(args.figures, pend, fb, scal)
    if args.out:
        args.out.write_text("\n".join(LINES) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
