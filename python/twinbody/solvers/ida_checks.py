"""What the MBD path checks and how it reports: the a-posteriori energy balance of every run
(energy_check) and the SolverError of an integration IDA gave up on (raise_failure), which names
the time, the step size, the worst residual components and joint, and a singular configuration
there (singular.diagnosis); both carry the partial Result."""
from __future__ import annotations

import math
import time
import warnings

import numpy as np

from ..errors import SolverError
from ..model import CompiledScene
from ..result import Result
from .constraints import length_scale, worst_joint
from .ida_backends import pack
from .singular import diagnosis


# The a-posteriori check of every MBD run: the energy balance K + V - W + D (drive work W and
# damper dissipation D integrated with the DAE) is constant in an exact solution, whatever the
# scene. Measured (largest drift / energy scale): GGL 2.4e-6 .. 4e-4 at rtol 1e-6 on the built-in
# scenes (the four-bar chain 2.7e-4), 0.14 on the squeezer at the paper's 1e-3 (63 rad of phase
# error over 0.5 s); index-3 0.1-0.34 on the squeezer at rtol 1e-6 (its velocities are not
# error-controlled through scikit-sundae), index-1 and index-3 0.084 on the four-bar chain at 1e-6
# (B0 2 m off, the oracle's chain moves 20 m), index-1 0.94 on the pendulum at 1e-3.
ENERGY_WARN = 0.01    # an AccuracyWarning above this share of the energy scale
ENERGY_RAISE = 0.05   # a SolverError above this one (energy="raise", the default)


def energy_check(res: Result, cs: CompiledScene, formulation: str, rtol: float, atol: float | None,
                 mode: str, velocity_scale: float = 1.0) -> str:
    """stats["energy_balance_error"] (largest |balance - balance(t0)| / energy scale, the scale being
    max|K| + max|V - V0| + max|W| + max|D|) and its time; a warning or the message of a SolverError.
    A drift within 10 x what the tolerances allow is not reported: the position tolerance times the
    forces (atol x (sum m |g| + the springs' largest forces): a short run whose motion is below the
    tolerance) plus the kinetic energy the velocity tolerance cannot resolve (sum m x atol_v^2: a
    scene at rest without gravity or springs, whose balance is all rounding)."""
    E = res.derived("energy", "springs").energy
    bal, V = E.balance, E.potential
    b0, V0 = bal[0], V[0]
    bmax, k = -math.inf, 0
    names = res.names["springs"]
    peaks = []  # per block: max |K|, |V - V0|, |W|, |D| and each spring's max |tension|
    for lo, hi in res.row_blocks():  # maxima block by block (NaN propagates, as np.max over the run)
        b = np.abs(bal[lo:hi] - b0)
        i = int(b.argmax())
        if b[i] > bmax or (b[i] != b[i] and bmax == bmax):  # the first largest (or NaN), as np.argmax
            bmax, k = float(b[i]), lo + i
        cols = [E.kinetic[lo:hi], V[lo:hi] - V0, E.work[lo:hi], E.dissipated[lo:hi]]
        # (the array methods: np.max's wrapper costs ~5 us a call, this check's fixed cost)
        peaks.append(np.abs(np.stack(cols + [res.spring(n).force[lo:hi] for n in names])).max(axis=1))
    peak = (peaks[0] if len(peaks) == 1 else np.max(peaks, axis=0)).tolist()
    scale = sum(peak[:4])
    share = float(bmax / scale) if scale > 0 and len(res) else 0.0
    a_pos = rtol * length_scale(cs) if atol is None else float(atol)
    key = "energy-check-constants"
    if key not in cs.memo:  # sum m |g| and sum m of the scene
        mass = sum(bd.mass for bd in cs.model.bodies)
        cs.memo[key] = (float(np.linalg.norm(cs.model.gravity)) * mass, mass)
    weight, mass = cs.memo[key]
    forces = weight + sum(peak[4:])
    e_tol = a_pos * forces + mass * (a_pos * velocity_scale) ** 2
    res.stats.update(energy_balance_error=share, energy_balance_worst_time=float(res.t[k]) if len(res) else 0.0,
                     energy_balance_tolerance=e_tol)
    if share <= ENERGY_WARN or max(bmax, 0.0) <= 10.0 * e_tol:
        return ""
    hint = {"index3": "index-3 does not control the velocities' error (IDA cannot: with them in its error test it "
                      "fails at the first step): use formulation 'ggl'",
            "index1": "index-1 drifts off the position constraints: use formulation 'ggl' (or Baumgarte terms)"}.get(
        formulation, "tighten rtol")
    msg = (f"the MBD run of scene {cs.scene.name!r} (formulation {formulation!r}, rtol {rtol:g}) does not keep its "
           f"energy balance: K + V - W + D moved by {bmax:.3g} J = {share:.1%} of the energy scale "
           f"({scale:.3g} J), the most at t = {res.t[k]:.6g} s, so the integration did not meet its tolerance; "
           f"{hint}")
    if mode == "raise" and share > ENERGY_RAISE:
        return msg + ". The results are in .partial; energy='warn' returns them."
    from ..errors import AccuracyWarning

    warnings.warn(msg + ".", AccuracyWarning, stacklevel=5)  # energy_check < recorder.finish < solve < simulate
    return ""


def raise_failure(sys, cs: CompiledScene, r, rec, rtol, formulation, cpu0, wall0, meta, monitor):
    """IDA gave up: raise a SolverError with the time, step size, flag and the worst components,
    carrying the Result up to the last good output (with the singular passages seen before it:
    after one, the branch the run failed on is not guaranteed to be the physical one)."""
    counts = sys.counts
    t_fail = float(r.t)
    y = np.asarray(r.y, float)
    L = sys.layout
    h = sys.last_attempt_step
    # The y' IDA hands back after a failure is not consistent with y (its kinematics rows fail):
    # rebuild it from the state, and evaluate the residual where IDA was trying to step to, t + h.
    q, v = y[L["iq"]:L["iq"] + sys.nq], y[L["iv"]:L["iv"] + sys.nv]
    try:
        a, _ = sys.accelerations(t_fail, q, v)
        _, yp = pack(sys, t_fail, q, v, a, y[L["il"]:L["il"] + sys.nc], energy=y)
    except (np.linalg.LinAlgError, ValueError):
        yp = np.asarray(r.yp, float)
    res = np.zeros(sys.n)
    sys.residual(t_fail + h, y, yp, res)
    worst = np.argsort(-np.abs(np.nan_to_num(res, nan=np.inf)))[:3]
    names = ", ".join(f"{component_name(sys, cs, int(i))} ({res[i]:.3g})" for i in worst)
    C = sys.constraints(y[L["iq"]:L["iq"] + sys.nq], t_fail)
    jname, jval = worst_joint(cs, C)
    singular = diagnosis(sys, y[L["iq"]:L["iq"] + sys.nq])
    t_last = float(rec.last("T"))
    partial = rec.result(dict(counts, cpu_time=time.process_time() - cpu0, wall_time=time.perf_counter() - wall0,
                           singular_configurations=[list(p) for p in monitor.passages],
                           singular_candidates=monitor.candidates),
                      dict(meta, method="mbd", formulation=formulation, rtol=rtol, status="failed", error=r.message,
                           **({"singular_passage": t_fail} if singular else {}),
                           **({"singular_note": monitor.message(cs.scene.name, formulation)} if monitor.passages
                              else {})))
    before = ""
    if monitor.passages:
        ts = ", ".join(f"{p[0]:.4g}" for p in monitor.passages[:5]) + (", ..." if len(monitor.passages) > 5 else "")
        before = (f" The run had passed {len(monitor.passages)} singular configuration(s) before (t = {ts} s): the "
                  "branch it failed on is not guaranteed to be the physical one.")
    if singular:
        raise SolverError(
            f"IDA stalled at t = {t_fail:.6g} s (step size {h:.3g} s, flag {r.status}) in a singular configuration "
            f"of scene {cs.scene.name!r}: {singular}. There the multipliers are not unique and the mechanism may "
            f"change branch; formulation {formulation!r}, rtol {rtol:g}. Results up to t = {t_last:.6g} s are in "
            ".partial; a looser rtol (larger steps) may step across the passage, the FE path passes it by design."
            + before, time=t_fail, partial=partial)
    raise SolverError(
        f"IDA failed at t = {t_fail:.6g} s (step size {h:.3g} s, flag {r.status}: {r.message}) with "
        f"formulation {formulation!r}, rtol {rtol:g}. Largest residual components at t + h: {names}; largest "
        f"constraint violation: joint {jname!r} ({jval:.3g} m). Try a looser rtol, another formulation, "
        f"or check the scene near t = {t_fail:.6g} s (results up to t = {t_last:.6g} s are in .partial)." + before,
        time=t_fail, partial=partial)


def component_name(sys, cs: CompiledScene, i: int) -> str:
    """The name of DAE component i (a residual row) of system sys."""
    L = sys.layout
    if i < L["iv"]:
        return "kinematics of " + cs.coordinate_name(i - L["iq"])
    if i < L["il"]:
        return "dynamics of " + cs.coordinate_name(i - L["iv"], velocity=True)
    if i < L["il"] + sys.nc:
        return "constraint " + cs.row_name(i - L["il"])
    if L["im"] >= 0 and L["im"] <= i < L["im"] + sys.nc:
        return "velocity constraint " + cs.row_name(i - L["im"])
    if L["in"] >= 0 and L["in"] <= i < L["in"] + sys.nnorm:
        rigid = [n for n, k in zip(cs.body_names, cs.body_kinds) if k != "particle"]
        return f"quaternion normalization of body {rigid[i - L['in']]!r}"
    return "energy integral"
