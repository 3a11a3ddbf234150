"""Assembly: the scene's initial state brought onto its joints, and a report of what that moved.

Both paths start from the assembled state: the MBD path always (IDA needs a consistent start),
the FE path when the initial positions or velocities leave a joint open (penalties would
otherwise start with a load nobody asked for).

Positions. Newton's method on C(q) = 0 over the free coordinates, each step the mass-weighted
least change dq = -M^-1 G^T y with (G M^-1 G^T + eps I) y = C, sparse throughout (G from the
core's triplets, a sparse LU of the Schur complement). eps = 1e-12 x its largest diagonal entry
drops the directions a least-squares solve at rcond 1e-12 would drop: redundant rows cost
nothing, since G^T maps the null space of G^T to zero. Bodies declared ``exact = true`` in the
scene (the bodies whose initial poses are right, as in ADAMS' initial-conditions analysis) keep
their positions and velocities: only the others move. Velocities: v <- v - M^-1 G^T y with
(G M^-1 G^T + eps I) y = G v, over the same free coordinates.

What it moved (:class:`AssemblyReport`, ``Result.meta["assembly"]``): per body the translation
of its centre (m), its rotation (rad), the largest displacement of any of its points (centre,
joint, spring and force points; m) and the largest change of a point's velocity (m/s). The
largest point displacement over the scene's length scale (``constraints.length_scale``) is judged:

* above ``WARN_SHARE`` (1e-3) an :class:`~twinbody.errors.AssemblyWarning`: more than rounding the
  scene's numbers to 4 significant digits moves a point (measured: the squeezer 1.9e-4 of its
  size, the robot 6.2e-5, the four-bar chain 5.1e-6; the built-in scenes as written close their
  joints to 1e-12 and nothing moves);
* above ``RAISE_SHARE`` (1e-2) an :class:`~twinbody.errors.AssemblyError` naming the open joints
  and the bodies moved: 1 % of the scene's size is more than any rounding does (3 significant
  digits: at most 1.2e-3, the robot) but what a misplaced part does (a point on the wrong body,
  a sign, a typo), and the mechanism simulated would not be the one written.
  ``assembly="accept"`` runs from the assembled state anyway (with the warning).

A velocity change above ``WARN_SHARE`` of the largest point speed given gets the warning too
(velocities are projected linearly: there is no misplacement to refuse).
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from .. import _core
from ..errors import AssemblyError, AssemblyWarning, SolverError
from ..model import CompiledScene
from .constraints import _regularized, displace, jacobian, length_scale, mass_matrices, worst_joint

WARN_SHARE = 1e-3    # of the length scale: an AssemblyWarning above this (module docstring)
RAISE_SHARE = 1e-2   # ... and an AssemblyError above this, unless assembly="accept"
LIST_SHARE = 1e-10   # bodies moved by less than this share of the length scale are not listed
MODES = ("raise", "accept")


def _free_velocities(cs: CompiledScene, exact: set[str]) -> np.ndarray:
    """Indices of the velocity coordinates of the bodies not held exact."""
    idx = [np.arange(iv, iv + nv) for name, (_, _, iv, nv) in zip(cs.body_names, cs.body_layout) if name not in exact]
    return np.concatenate(idx).astype(int) if idx else np.zeros(0, int)


def exact_bodies(cs: CompiledScene) -> set[str]:
    """The bodies the scene declares ``exact`` (their initial poses and velocities are kept)."""
    return {b.name for b in cs.scene.bodies if getattr(b, "exact", False)}


def project(sys, cs: CompiledScene, t: float, q: np.ndarray, v: np.ndarray, *, exact=(), tol: float = 1e-12,
            max_iter: int = 50) -> tuple[np.ndarray, np.ndarray, int]:
    """Project (q, v) onto the position and velocity constraints, moving only the bodies not in
    ``exact`` (module docstring). Returns q, v and the number of Newton iterations; raises an
    AssemblyError when the positions cannot be closed."""
    exact = set(exact)
    _, Minv = mass_matrices(sys, cs)
    free = _free_velocities(cs, exact)
    Mf = Minv[free][:, free]
    q = displace(cs, np.array(q, float), np.zeros(sys.nv))  # spatial: unit quaternions
    C = sys.constraints(q, t)
    worst0 = worst_joint(cs, C)
    pos = np.concatenate([q[iq:iq + cs.dim] for iq, _, _, _ in cs.body_layout]) if cs.body_layout else np.zeros(0)
    scale = 1.0 + float(np.max(np.abs(pos))) if len(pos) else 1.0
    it = 0
    for it in range(max_iter + 1):
        C = sys.constraints(q, t)
        if not np.all(np.isfinite(C)) or np.max(np.abs(C), initial=0.0) <= tol * scale or it == max_iter:
            break
        Gf = jacobian(sys, q)[:, free]
        with np.errstate(all="ignore"):
            A = Gf @ Mf @ Gf.T
            if not np.all(np.isfinite(A.data)):  # a point or a body out at 1e300 m: overflow, not a configuration
                break
            y = _regularized(A)(C)
        if not np.all(np.isfinite(y)):
            break
        dv = np.zeros(sys.nv)
        dv[free] = -(Mf @ (Gf.T @ y))
        if not np.any(dv):  # the open joints move no free body: nothing to iterate
            break
        q = displace(cs, q, dv)
    if not np.all(np.isfinite(C)) or np.max(np.abs(C), initial=0.0) > max(tol * scale, 1e-9):
        name, val = worst_joint(cs, C if np.all(np.isfinite(C)) else sys.constraints(np.asarray(cs.q0), t))
        held = (f" Bodies held exact: {', '.join(map(repr, sorted(exact)))}; a joint between exact bodies (or an "
                "exact body and the ground) must close as written.") if exact else ""
        raise AssemblyError(
            f"the configuration at t = {t:g} s cannot be assembled: after {it} Newton iterations joint "
            f"{name!r} is still violated by {val:.3g} m (initially the worst was joint {worst0[0]!r}, "
            f"{worst0[1]:.3g} m). Check that joint's points and the initial body positions and angles.{held}")
    v = np.array(v, float)
    if sys.nc:
        G = jacobian(sys, q)
        Gf = G[:, free]
        ok = np.all(np.isfinite(G.data))
        if ok:
            with np.errstate(all="ignore"):
                solve = _regularized(Gf @ Mf @ Gf.T)
                for _ in range(2):  # the second pass takes out what the regularization left (1e-12 of it)
                    v[free] -= Mf @ (Gf.T @ solve(sys.constraint_rates(q, v, t)))  # G v + C_t (motions)
            ok = np.all(np.isfinite(v))
        if not ok:
            raise AssemblyError(f"the initial velocities at t = {t:g} s cannot be projected onto the joints (the "
                                "constraint Jacobian is not finite): check the scene's velocities and points")
    return q, v, it


# ------------------------------------------------------------------------------------ the report
@dataclass
class AssemblyReport:
    """What assembling the initial state moved (module docstring)."""
    scene: str
    length_scale: float                     # m
    open_joints: dict                       # joint -> largest |C| of its rows before assembly (m or rad)
    moved: dict                             # body -> {translation m, rotation rad, displacement m, velocity m/s}
    exact: list = field(default_factory=list)
    iterations: int = 0
    velocity_scale: float = 0.0             # the largest point speed given (m/s)

    @property
    def largest(self) -> tuple[str, float]:
        """The body whose points moved the most, and by how much (m)."""
        if not self.moved:
            return "-", 0.0
        name = max(self.moved, key=lambda b: self.moved[b]["displacement"])
        return name, self.moved[name]["displacement"]

    @property
    def share(self) -> float:
        """The largest point displacement over the scene's length scale."""
        return self.largest[1] / self.length_scale

    @property
    def velocity_share(self) -> float:
        dv = max((m["velocity"] for m in self.moved.values()), default=0.0)
        return dv / self.velocity_scale if self.velocity_scale > 0 else 0.0

    def bodies_text(self, limit: int = 4) -> str:
        order = sorted(self.moved, key=lambda b: -self.moved[b]["displacement"])
        parts = []
        for b in order[:limit]:
            m = self.moved[b]
            parts.append(f"body {b!r} by {m['displacement']:.3g} m (centre {m['translation']:.3g} m, rotation "
                         f"{m['rotation']:.3g} rad)")
        more = len(order) - limit
        return ", ".join(parts) + (f" and {more} more bodies" if more > 0 else "")

    def joints_text(self, limit: int = 4) -> str:
        """The open joints, worst first, each with its largest |C| (m, or rad for rotational rows)."""
        order = sorted(self.open_joints, key=lambda j: -self.open_joints[j])
        text = ", ".join(f"{j!r} (|C| {self.open_joints[j]:.3g})" for j in order[:limit])
        return text + (f" and {len(order) - limit} more" if len(order) > limit else "")

    def describe(self) -> str:
        """One paragraph for ``twinbody check``."""
        if not self.moved:
            return "assembly           the initial state closes every joint (nothing moved)"
        name, d = self.largest
        text = (f"assembly           moved {len(self.moved)} bodies to close joints {self.joints_text()}: "
                f"{self.bodies_text()}; the largest displacement is {self.share:.3g} of the scene's size "
                f"({self.length_scale:.3g} m)")
        if self.exact:
            text += f"; held exact: {', '.join(map(repr, self.exact))}"
        return text

    def as_meta(self) -> dict:
        name, d = self.largest
        return dict(moved=self.moved, open_joints=self.open_joints, exact=list(self.exact),
                    largest_body=name, largest_displacement=d, share=self.share, length_scale=self.length_scale,
                    iterations=self.iterations, warn_share=WARN_SHARE, raise_share=RAISE_SHARE)


def _body_points(cs: CompiledScene) -> list[np.ndarray]:
    """Per body: its centre and every point a joint, spring or force uses, body frame (k x 3)."""
    pts = [[np.zeros(3)] for _ in cs.body_names]
    for el in cs.model.joints + cs.model.springs:
        for b, s in zip(el.body, el.s):
            if b >= 0:
                pts[b].append(np.asarray(s, float))
    for f in cs.model.forces:
        if f.body >= 0:
            pts[f.body].append(np.asarray(f.s, float))
    return [np.unique(np.array(p), axis=0) for p in pts]


def _rotation(cs: CompiledScene, q: np.ndarray, b: int) -> np.ndarray:
    from ..model import quat_to_matrix

    iq, _, _, _ = cs.body_layout[b]
    if cs.body_kinds[b] == "particle":
        return np.eye(3)
    if cs.dim == 3:
        return quat_to_matrix(q[iq + 3:iq + 7])
    c, s = math.cos(q[iq + 2]), math.sin(q[iq + 2])
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _point_velocities(cs: CompiledScene, q: np.ndarray, v: np.ndarray, b: int, P: np.ndarray) -> np.ndarray:
    """World velocities (k x 3) of body-frame points P of body b."""
    _, _, iv, nv = cs.body_layout[b]
    vc = np.zeros(3)
    vc[:cs.dim] = v[iv:iv + cs.dim]
    if cs.body_kinds[b] == "particle":
        return np.tile(vc, (len(P), 1))
    R = _rotation(cs, q, b)
    if cs.dim == 3:
        return vc + np.cross(v[iv + 3:iv + 6], P) @ R.T   # R (w_B x s)
    return vc + np.cross(np.array([0.0, 0.0, v[iv + 2]]), P @ R.T)


def measure(cs: CompiledScene, q0, v0, q, v, *, open_joints: dict, exact, iterations: int) -> AssemblyReport:
    """The report of an assembly from (q0, v0) to (q, v)."""
    ell = length_scale(cs)
    pts = _body_points(cs)
    moved, vscale = {}, 0.0
    for b, name in enumerate(cs.body_names):
        iq, _, _, _ = cs.body_layout[b]
        P = pts[b]
        R0, R1 = _rotation(cs, q0, b), _rotation(cs, q, b)
        r0 = np.zeros(3)
        r1 = np.zeros(3)
        r0[:cs.dim], r1[:cs.dim] = q0[iq:iq + cs.dim], q[iq:iq + cs.dim]
        disp = float(np.max(np.linalg.norm((r1 + P @ R1.T) - (r0 + P @ R0.T), axis=1)))
        w0 = _point_velocities(cs, q0, v0, b, P)
        w1 = _point_velocities(cs, q, v, b, P)
        vscale = max(vscale, float(np.max(np.linalg.norm(w0, axis=1))))
        dvel = float(np.max(np.linalg.norm(w1 - w0, axis=1)))
        if cs.dim == 2 and cs.body_kinds[b] != "particle":
            rot = abs(float(q[iq + 2] - q0[iq + 2]))  # planar: the angle itself (whole turns included)
        else:
            rot = float(math.acos(max(-1.0, min(1.0, 0.5 * (np.trace(R0.T @ R1) - 1.0)))))
        moved[name] = dict(translation=float(np.linalg.norm(r1 - r0)), rotation=rot, displacement=disp,
                           velocity=dvel)
    listed = {k: m for k, m in moved.items()
              if m["displacement"] > LIST_SHARE * ell or m["velocity"] > LIST_SHARE * vscale}
    return AssemblyReport(cs.scene.name, ell, open_joints, listed, sorted(exact), iterations, vscale)


def _open_joints(sys, cs: CompiledScene, t: float, q, v, tol_pos: float) -> dict:
    C, Cd = sys.constraints(q, t), sys.constraint_rates(q, v, t)
    out = {}
    for name, (r0, n) in zip(cs.element_names, cs.element_rows):
        c = float(np.max(np.abs(C[r0:r0 + n]), initial=0.0))
        cd = float(np.max(np.abs(Cd[r0:r0 + n]), initial=0.0))
        if c > tol_pos or cd > tol_pos:
            out[name] = c
    return out


def assemble(sys, cs: CompiledScene, t0: float, *, mode: str = "raise", tol: float = 1e-12):
    """The assembled initial state (q, v) and its :class:`AssemblyReport`: the scene's exact
    bodies kept, the judgement of the module docstring applied (``mode`` "raise" or "accept")."""
    if mode not in MODES:
        raise SolverError(f"unknown assembly={mode!r}: 'raise' (an AssemblyError when assembling the initial state "
                          f"moves a point by more than {RAISE_SHARE:g} of the scene's size) or 'accept'")
    v0 = np.asarray(cs.v0, float)
    exact = exact_bodies(cs)
    q0n = displace(cs, np.array(cs.q0, float), np.zeros(sys.nv))  # spatial: unit quaternions
    tol_pos = tol * length_scale(cs)
    opened = _open_joints(sys, cs, t0, q0n, v0, tol_pos)
    if not opened:
        return q0n, v0.copy(), AssemblyReport(cs.scene.name, length_scale(cs), {}, {}, sorted(exact), 0, 0.0)
    q, v, its = project(sys, cs, t0, q0n, v0, exact=exact, tol=tol)
    rep = measure(cs, q0n, v0, q, v, open_joints=opened, exact=exact, iterations=its)
    judge(rep, mode)
    return q, v, rep


def judge(rep: AssemblyReport, mode: str) -> None:
    """Warn or raise for what an assembly moved (module docstring)."""
    if rep.share > RAISE_SHARE and mode == "raise":
        err = AssemblyError(
            f"the initial positions of scene {rep.scene!r} leave joints {rep.joints_text()} open: assembling them "
            f"moved {rep.bodies_text()}; the largest displacement, {rep.largest[1]:.3g} m, is {rep.share:.3g} of the "
            f"scene's size ({rep.length_scale:.3g} m), more than the {RAISE_SHARE:g} that rounding or a small "
            "misplacement would explain (a point on the wrong body, a sign or a typo?). Fix the initial positions, "
            "declare the bodies whose poses are right with exact = true (they are kept, the others move), or accept "
            "the assembled state with assembly='accept' (CLI: --assembly accept).")
        err.report = rep
        raise err
    msgs = []
    if rep.share > WARN_SHARE:
        msgs.append(f"assembling the initial state of scene {rep.scene!r} moved {rep.bodies_text()} to close joints "
                    f"{rep.joints_text()} (largest displacement {rep.share:.3g} of the scene's size, "
                    f"{rep.length_scale:.3g} m)")
    if rep.velocity_share > WARN_SHARE:
        dv = max(m["velocity"] for m in rep.moved.values())
        msgs.append(f"the initial velocities of scene {rep.scene!r} were projected onto the joints: a point's velocity "
                    f"changed by up to {dv:.3g} m/s ({rep.velocity_share:.3g} of the largest given, "
                    f"{rep.velocity_scale:.3g} m/s)")
    if msgs:
        warnings.warn("; ".join(msgs) + "; Result.meta['assembly'] lists every body moved", AssemblyWarning,
                      stacklevel=4)


def assembled_scene(scene, *, mode: str = "accept"):
    """A copy of ``scene`` whose initial poses and velocities are the assembled ones, the state both
    paths start from (the exact bodies as written): the scene to write back into a file once the
    assembly has been checked. Distance joints and springs without a given length get the
    length they had as written (their default), so that the copy is the same mechanism."""
    from ..model import compile_scene
    from ..scenes.elements import JOINT_FIELDS
    from ..scenes.registry import load_scene

    scene = load_scene(scene)
    cs = compile_scene(scene)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", AssemblyWarning)
        q, v, _ = assemble(_core.DaeSystem(cs.model), cs, 0.0, mode=mode)
    out = scene.copy()
    d = cs.dim
    q0 = displace(cs, np.array(cs.q0, float), np.zeros(len(v)))
    for b, (body, kind, (iq, _, iv, _)) in enumerate(zip(out.bodies, cs.body_kinds, cs.body_layout)):
        # the written position is the body frame's origin; the compiled one its centre of mass (they
        # differ by a body-fixed offset when the model moves the centre): carry that offset along
        R0, R1 = _rotation(cs, q0, b)[:d, :d], _rotation(cs, q, b)[:d, :d]
        offset = R0.T @ (q0[iq:iq + d] - np.asarray(body.position, float))
        body.position, body.velocity = (q[iq:iq + d] - R1 @ offset).tolist(), v[iv:iv + d].tolist()
        if kind == "particle":
            continue
        if d == 3:
            body.orientation, body.angular_velocity = q[iq + 3:iq + 7].tolist(), v[iv + 3:iv + 6].tolist()
        else:
            body.angle, body.angular_velocity = float(q[iq + 2]), float(v[iv + 2])
    for j, jd in zip(out.joints, cs.model.joints):
        if "length" in JOINT_FIELDS[d][j.type]["optional"] and j.length is None:
            j.length = float(jd.par[0])
    for s, sd in zip(out.springs, cs.model.springs):
        if s.free_length is None:
            s.free_length = float(sd.L0)
    return out
