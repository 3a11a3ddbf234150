"""Hard cases (issue "hard cases"): long runs, singular and redundant mechanisms, stiffness, scale.

MBD side (this script, now): the pendulum against its exact solution at several tolerances over
2000 s; the N-four-bar chain through its singular passages against the 1-DOF oracle; Bricard's
redundant loop; the stiff squeezer's CPU ratio; chain-N scaling with the dense and the sparse
linear solver, the fitted exponent of CPU time against the number of coordinates and the
sparse/dense crossover (which sets twinbody.solvers.ida.SPARSE_CROSSOVER).

FE side: the same scenes on the FE path (penalty joints, central differences): the pendulum's
bounded energy error, Bricard's motion; the other sections' FE columns are marked "FE hook" where
they are still to come.

    python benchmarks/hard_cases.py [--quick] [--out benchmarks/hard_cases.md] [--figures DIR]

CPU times are process times of the solve alone (Result.stats["cpu_time"]), minimum of --repeats
runs. --quick shortens the pendulum to 100 s and the scaling study to N <= 300.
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
from twinbody.solvers import ida  # noqa: E402
from oracles import four_bar, pendulum  # noqa: E402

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


def four_bar_section(repeats: int):
    out("## four-bar-chain (N = 40): 20 s through the horizontal (singular) position, B0 vs the 1-DOF oracle")
    out("")
    out("| method | formulation | rtol | outcome | max B0 error (m) | B0 error at 20 s (m) | branch spread (rad) | "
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
            outcome = "20 s" + (f", {npass} stalls crossed at rtol {ida.SINGULAR_RTOL:g}" if npass else "")
        except tb.SolverError as e:
            r = e.partial
            outcome = f"stalled at t = {e.time:.4g} s (reported: singular configuration)" \
                if "singular" in str(e) else f"failed at t = {e.time:.4g} s"
        v0 = r.body("V0")
        P = v0.position + 0.5 * np.column_stack([np.cos(v0.angle), np.sin(v0.angle)])
        err = np.linalg.norm(P - B0[:len(P)], axis=1)
        spread = max(np.max(np.abs(np.unwrap(r.body(f"V{k}").angle) - np.unwrap(v0.angle))) for k in range(41))
        E = r.energy.total
        traj[(form, rtol)] = (r.t, P)
        out(f"| mbd | {form} | {rtol:g} | {outcome} | {err.max():.3g} | {err[-1]:.3g} | {spread:.2g} | "
            f"{np.abs(E - E[0]).max():.3g} | {r.stats['cpu_time']:.2f} |")
    out("| fe | | | FE hook: run four-bar-chain on the FE path, compare B0 and the branch spread | | | | | |")
    out("")
    out(f"Oracle: {int(np.sum(np.diff(np.floor(th / np.pi)) != 0))} passages of the horizontal position in 20 s; "
        "branch spread = largest difference between the angles of the 41 vertical links (0 on the physical branch).")
    out("")
    return ts, B0, traj


def bricard_section(repeats: int):
    out("## bricard: redundant loop (Grubler 0, mobility 1), 10 s from rest")
    out("")
    from twinbody import dof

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


def stiff_section(repeats: int):
    out("## stiff squeezer: spring 1000 times stiffer")
    out("")
    out("| variant | rtol | CPU k (s) | CPU 1000 k (s) | ratio | steps k | steps 1000 k | crank angle at 0.5 s, k / 1000 k (rad) |")
    out("|---|---|---|---|---|---|---|---|")
    L_init, L0 = 0.052672516, 0.07785

    def scene(f, keep_preload):
        s = tb.load_scene("squeezer")
        sp, = s.springs
        sp.stiffness *= f
        if keep_preload:
            sp.free_length = L_init + (L0 - L_init) / f
        return s

    for keep in (True, False):
        for rtol in (1e-6,):
            c1, r1 = cpu_of(lambda: tb.simulate(scene(1.0, keep), rtol=rtol), repeats)
            c2, r2 = cpu_of(lambda: tb.simulate(scene(1000.0, keep), rtol=rtol), repeats)
            name = "same preload (free length moved)" if keep else "same free length (preload x1000)"
            out(f"| mbd, {name} | {rtol:g} | {c1:.3f} | {c2:.3f} | {c2 / c1:.2f} | {r1.stats['steps']} | "
                f"{r2.stats['steps']} | {r1.body('K1').angle[-1]:.4g} / {r2.body('K1').angle[-1]:.4g} |")
    out("| fe | | | | FE hook: critical step ratio (expect about 1/sqrt(1000) where the spring sets it) and CPU ratio | | | |")
    out("")


def scaling_section(Ns, repeats: int, t_end: float, dense_max: int):
    out(f"## chain-N scaling: planar chain of N rods (0.1 m, 0.1 kg) falling from the horizontal, {t_end:g} s, "
        "rtol 1e-6, GGL")
    out("")
    out("| N | coordinates | DAE unknowns | dense CPU/s (s) | sparse CPU/s (s) | steps | Jacobians | FE CPU/s |")
    out("|---|---|---|---|---|---|---|---|")
    data = {"dense": {}, "sparse": {}}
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
        out(f"| {n} | {3 * n} | {10 * n} | {cells[0]} | {cells[1]} | {steps} | {jacs} | FE hook |")
    out("")
    for ls in ("dense", "sparse"):
        ns = sorted(data[ls])
        big = [n for n in ns if n >= 30] or ns
        if len(big) >= 2:
            x, y = np.log([3 * n for n in big]), np.log([data[ls][n] for n in big])
            p = np.polyfit(x, y, 1)
            out(f"- {ls}: CPU per simulated second ~ nq^{p[0]:.2f} (least-squares fit over N = {big})")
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
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fdir.mkdir(parents=True, exist_ok=True)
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
    ts, B0, traj = fb
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(ts, B0[:, 0], "k-", lw=2, label="1-DOF oracle")
    for (form, rtol), (t, P) in traj.items():
        ax.plot(t, P[:, 0], label=f"{form} {rtol:g}")
    ax.set(xlabel="t (s)", ylabel="x of B0 (m)", title="four-bar-chain: B0")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(fdir / "four_bar_B0.png", dpi=100)
    fig, ax = plt.subplots(figsize=(6, 4))
    for ls, d in scaling.items():
        ns = sorted(d)
        ax.loglog([3 * n for n in ns], [d[n] for n in ns], "o-", label=f"MBD {ls}")
    ax.set(xlabel="coordinates", ylabel="CPU s per simulated s", title="chain-N scaling")
    ax.legend()
    fig.tight_layout()
    fig.savefig(fdir / "scaling.png", dpi=100)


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
        fb = four_bar_section(args.repeats)
    if "bricard" in args.sections:
        bricard_section(args.repeats)
    if "stiff" in args.sections:
        stiff_section(args.repeats)
    if "scaling" in args.sections:
        Ns = [10, 30, 100, 300] if args.quick else [10, 30, 100, 300, 1000]
        scal = scaling_section(Ns, 1 if not args.quick else args.repeats, 1.0, dense_max=300)
    if "crossover" in args.sections:
        crossover_section(args.repeats)
    if args.figures and pend and fb and scal:
        figures(args.figures, pend, fb, scal)
    if args.out:
        args.out.write_text("\n".join(LINES) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
