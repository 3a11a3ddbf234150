"""What the FE path checks and how it reports: the message of a run the stepper stopped
(failure_message: the reason by the stepper's status, the critical step, what to try) and the
a-posteriori accuracy check of every run (accuracy_check: joint deflections and penalty energy,
from the maxima kept along the run by :class:`Deflections` and :class:`EnergyMaxima`)."""
from __future__ import annotations

import math
import warnings

import numpy as np

from .. import _core
from ..model import CompiledScene
from ..result import Result
from .constraints import length_scale
from .penalty import PenaltyPlan

_STATUS = {1: "a joint's penalty deflection exceeded max_separation", 2: "the energy balance grew without bound",
           3: "the state is no longer finite (NaN or inf)",
           4: "the penalty dampers absorbed more than max_dissipation of the energy (the joints jammed the motion)",
           5: "the dampers fed energy into the motion (negative dissipation: the step is above a damper's stability limit)"}


def failure_message(cs: CompiledScene, sys, plan: PenaltyPlan, res: Result, *, dt, kp, sep: float,
                    max_dissipation, t_last: float, output=None) -> str:
    """The SolverError message of a stepper that stopped (sys.status != 0); notes the failure in
    res.meta (the partial Result)."""
    t_fail = float(sys.time)
    h = plan.dt
    j = sys.fail_joint
    jname = cs.joint_names[j] if 0 <= j < len(cs.joint_names) else "-"
    what = _STATUS.get(sys.status, "unstable")
    worst = f"joint {jname!r} has the largest penalty deflection" if jname != "-" else "the scene has no joints"
    if sys.status == 2:
        detail = f"the energy balance moved by {sys.fail_value:.3g} J; {worst}"
    elif sys.status == 5:
        detail = f"{-sys.fail_value:.3g} J fed in by the dampers; {worst}"
    elif sys.status == 4:
        detail = (f"{sys.fail_value:.3g} J dissipated by the penalty dampers, the largest penalty deflection at "
                  f"joint {jname!r} (max_dissipation={max_dissipation:g} of the energy; a smaller dt, or "
                  f"max_dissipation=None to go on)")
    elif jname == "-":
        detail = worst
    else:
        detail = f"{worst}, {sys.fail_value:.3g} m (limit {sep:.3g} m)"
    res.meta["error"] = what
    res.meta.update(fail_time=t_fail, fail_joint=jname, fail_step=int(sys.steps))
    return (f"the FE run of scene {cs.scene.name!r} {'stopped' if sys.status == 4 else 'went unstable'} at "
            f"t = {t_fail:.6g} s (step {sys.steps}, "
            f"dt = {h:.4g} s): {what}; {detail}. The critical step estimated at t0 is {plan.critical_dt:.4g} s "
            f"({plan.limit_text}). {_advice(dt, kp, plan)}{_law_springs_text(cs, plan)}; results up to "
            f"t = {t_last:.6g} s are in .partial" + (f" and in {output}" if output is not None else "") + ".")


def _law_springs_text(cs: CompiledScene, plan: PenaltyPlan) -> str:
    """For a failed run: the springs whose tension laws entered the plan by their stiffness at t0."""
    laws = [i for i, sp in enumerate(cs.model.springs) if sp.law >= 0]
    if not laws:
        return ""
    return ("; the step was planned with the tension laws' stiffness at t0 ("
            + ", ".join(f"spring {cs.spring_names[i]!r}: {plan.spring_k[i]:.4g} N/m on {plan.spring_m_eff[i]:.4g} kg"
                        for i in laws)
            + "): a law that stiffens as it deflects needs dt below 2 sqrt(m / k) at its stiffest state")


# The a-posteriori accuracy check of every FE run (accuracy="raise"): where the penalties are too
# soft for the motion (kp planned from a coarse dt), the joints open, the penalty springs hold a
# share of the energy, and the run is a compliant mechanism, not the rigid one. Two measures: the
# largest joint deflection over the scene's length scale L (rotational rows: rad), and the largest
# penalty energy over the energy scale max K + max|V - V0| + max|W| + max D + L x the largest joint
# reaction (the work the joint loads do over the scene's size, so that the reactions a short run
# builds up do not look like a large share; then V_pen ~ 1/2 load x deflection: about half the
# deflection ratio). Measured on the squeezer over 0.05 s (crank angle error against MBD at rtol
# 1e-9; deflection ratio; energy share): dt = 4e-6: 0.0077 rad, 3.7e-5, 2.4e-5; 1e-5: 0.050 rad,
# 2.3e-4, 1.5e-4; 2e-5: 0.21 rad, 9.9e-4, 6.5e-4; 3e-5: 0.53 rad, 2.3e-3, 1.5e-3; 1e-4 (the issue's
# 22.7 rad against 33.8): 1.9e-2, 1.3e-2; the pendulum at dt 1e-2: 0.034 m, 2.0e-3. The built-in
# scenes at their usual steps: below 2.1e-4 (Bricard at 1e-4), robot 9e-7, four-bar chain 2.7e-7.
DEFLECTION_WARN = 1e-3   # largest joint deflection / length scale (rotational rows: rad): an AccuracyWarning
DEFLECTION_RAISE = 1e-2  # ... a SolverError: the joints no longer hold the geometry to 1 %
PENALTY_WARN = 1e-3      # largest penalty energy / energy scale: an AccuracyWarning
PENALTY_RAISE = 1e-2     # ... a SolverError


def accuracy_check(res: Result, cs: CompiledScene, defl: "Deflections", energies: "EnergyMaxima", mode: str,
                   dt: float) -> str:
    """stats["max_deflection_ratio"] (the largest penalty deflection of any joint over the run over
    the scene's length scale; rotational rows: their deflection in rad), stats["penalty_energy_share"]
    (the largest penalty energy over the energy scale max K + max|V - V0| + max|W| + max D +
    L x the largest joint reaction); an AccuracyWarning above DEFLECTION_WARN / PENALTY_WARN, the message of a SolverError
    above DEFLECTION_RAISE / PENALTY_RAISE (mode "raise"). ``defl``, ``energies``: the maxima over
    the run (Deflections, EnergyMaxima: the stepper's own energies and reactions at every output
    row, kept as the rows are recorded, so the check derives no column)."""
    L = length_scale(cs)
    d_max, j, k = max(defl.d_max, 0.0), defl.joint, defl.row
    E = energies
    scale = E.kinetic + E.potential + E.work + E.dissipated + L * E.reaction
    share = float(E.penalty / scale) if scale > 0 else 0.0
    res.stats.update(max_deflection_ratio=d_max, penalty_energy_share=share)
    if mode == "off" or (d_max <= DEFLECTION_WARN and share <= PENALTY_WARN):
        return ""
    what = []
    if d_max > DEFLECTION_WARN:
        what.append(f"joint {cs.joint_names[j]!r} opened by {d_max:.3g} of the scene's length scale ({L:.3g} m; "
                    f"rotational rows: rad) at t = {res.t[k]:.6g} s (limits {DEFLECTION_WARN:g} for a warning, "
                    f"{DEFLECTION_RAISE:g} for an error)")
    if share > PENALTY_WARN:
        what.append(f"the penalties held {share:.3g} of the energy scale ({scale:.3g} J) at "
                    f"t = {res.t[E.penalty_row]:.6g} s (limits {PENALTY_WARN:g}, {PENALTY_RAISE:g})")
    msg = (f"the FE run of scene {cs.scene.name!r} (dt = {dt:.4g} s) did not hold its joints: " + "; ".join(what)
           + ", so the positions are not better than that: the penalties are too soft for this motion. Use a "
           "smaller dt (kp follows from it) or a larger kp")
    if mode == "raise" and (d_max > DEFLECTION_RAISE or share > PENALTY_RAISE):
        return msg + ". The results are in .partial; accuracy='warn' returns them."
    from ..errors import AccuracyWarning

    warnings.warn(msg + ".", AccuracyWarning, stacklevel=4)  # < recorder.finish < solve < simulate
    return ""


class EnergyMaxima:
    """The energy scale's maxima over a run, row block by row block (accuracy_check), from the
    stepper's totals rows (explicit_run.hpp: work, dissipated, penalty energy, kinetic, potential,
    the largest joint reaction |F|): max |K|, max |V - V0| (V0: the first row's), max |W|, max |D|,
    the largest reaction, the largest penalty energy and its (first) row. NaN propagates, as np.max
    over the run. state() / restore(): as numbers, for the FE checkpoints."""

    def __init__(self):
        self.kinetic = self.potential = self.work = self.dissipated = self.reaction = 0.0
        self.penalty, self.penalty_row, self.rows, self.v0 = -math.inf, 0, 0, math.nan

    def update(self, tot: np.ndarray) -> None:
        n = len(tot)
        if n == 0:
            return
        if self.rows == 0:
            self.v0 = float(tot[0, 4])
        # (in C++, one pass: numpy's strided maxima cost ~0.1 us a robot row)
        w, d, k, v, r, pen, i = _core.energy_maxima(tot, self.v0)
        top = lambda old, new: float(np.maximum(old, new))  # noqa: E731  (np.maximum: NaN propagates)
        self.work, self.dissipated = top(self.work, w), top(self.dissipated, d)
        self.kinetic, self.potential = top(self.kinetic, k), top(self.potential, v)
        self.reaction = top(self.reaction, r)
        if pen > self.penalty or (pen != pen and self.penalty == self.penalty):  # the first largest (or NaN)
            self.penalty, self.penalty_row = float(pen), self.rows + i
        self.rows += n

    _FIELDS = ("kinetic", "potential", "work", "dissipated", "reaction", "penalty", "penalty_row", "rows", "v0")
    size = len(_FIELDS)

    def state(self) -> np.ndarray:
        return np.array([getattr(self, f) for f in self._FIELDS], float)

    def restore(self, x: np.ndarray) -> None:
        for f, v in zip(self._FIELDS, x):
            setattr(self, f, int(v) if f in ("penalty_row", "rows") else float(v))


class Deflections:
    """The penalty deflections' maxima over a run, row block by row block (accuracy_check): the
    largest of (a joint's translational deflection / the length scale, its rotational deflection in
    rad) with where it is (the first such joint and row), and the largest rotational deflection per
    joint. state() / restore(): as numbers, for the FE checkpoints."""

    def __init__(self, cs: CompiledScene, groups, length: float):
        self.cs, self.length = cs, length
        self.rot = [j for j, (_, nr) in enumerate(groups[:len(cs.joint_names)]) if nr]  # (motions: drives)
        # their rotational rows in e: the first of each, and how many
        self._first = [cs.joint_rows[j][0] + groups[j][0] for j in self.rot]
        self._count = [groups[j][1] for j in self.rot]
        self.d_max, self.joint, self.row, self.rows = -math.inf, 0, 0, 0
        self.angles = np.zeros(len(cs.joint_names))

    @property
    def size(self) -> int:
        return 4 + len(self.angles)

    def update(self, sep: np.ndarray, e: np.ndarray) -> None:
        """Rows of the deflections sep (rows x joints) and e (rows x constraint rows): in C++
        (_core.deflection_maxima, one pass: numpy's column gathers and maxima cost ~0.27 us a robot
        row), with np.argmax's first largest and np.maximum's NaN."""
        n, nj = sep.shape
        if n == 0:
            return
        m, i = _core.deflection_maxima(sep, e, self.length, self.rot, self._first, self._count, self.angles)
        if i >= 0 and (m > self.d_max or (m != m and self.d_max == self.d_max)):  # the first largest (or NaN)
            self.d_max, self.row, self.joint = float(m), self.rows + i // nj, i % nj
        self.rows += n

    def state(self) -> np.ndarray:
        return np.concatenate([[self.d_max, self.joint, self.row, self.rows], self.angles])

    def restore(self, x: np.ndarray) -> None:
        self.d_max, self.joint, self.row, self.rows = float(x[0]), int(x[1]), int(x[2]), int(x[3])
        self.angles = np.array(x[4:], float)

    def angle_maxima(self) -> dict:
        return {self.cs.joint_names[j]: float(self.angles[j]) for j in self.rot}


def _advice(dt, kp, plan: PenaltyPlan) -> str:
    if not plan.joint_names:
        return f"Use dt <= {plan.safety * plan.critical_dt:.4g} s (the safety factor {plan.safety:g} of the critical step)"
    if kp is not None and dt is not None:
        return (f"Use dt <= {plan.safety * plan.critical_dt:.4g} s (the safety factor {plan.safety:g} of the "
                f"critical step) or a smaller kp")
    if kp is not None:
        return f"Try a smaller safety factor (now {plan.safety:g}) or a smaller kp"
    return (f"Try a smaller safety factor (now {plan.safety:g}; kp follows from dt and it) or a smaller dt; "
            f"if the configuration changes a lot during the run, the critical step at t0 may not hold later")
