"""From a Scene to the numbers the C++ core holds (its Model), plus names and the initial state.

Names are resolved to indices here, points to body-frame coordinates, drive laws to compiled
programs; the result is plain data (dicts, lists, arrays), so it pickles and crosses processes.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import _core
from .errors import SceneError
from .scene import GROUND, Scene
from .timelaw import CompiledLaw, compile_law

FORMULATIONS = {"ggl": 0, "index1": 1, "index3": 2}


@dataclass
class CompiledScene:
    scene: Scene
    model: dict                      # the dict _core.DaeSystem / the explicit stepper take
    laws: list[CompiledLaw]
    q0: np.ndarray
    v0: np.ndarray
    body_names: list[str]
    joint_names: list[str]
    joint_rows: list[tuple[int, int]]  # (first row, number of rows) per joint
    spring_names: list[str]
    drive_names: list[str]
    breakpoints: list[tuple[float, bool]] = field(default_factory=list)  # (time, is_jump), sorted

    @property
    def nq(self) -> int:
        return len(self.q0)

    def coordinate_name(self, i: int) -> str:
        b, k = divmod(i, 3)
        return f"body {self.body_names[b]!r} {('x', 'y', 'angle')[k]}"

    def row_name(self, row: int) -> str:
        for name, (r0, n) in zip(self.joint_names, self.joint_rows):
            if r0 <= row < r0 + n:
                return f"joint {name!r} row {row - r0}"
        return f"row {row}"


def _pt(p) -> list[float]:
    p = [float(x) for x in p]
    return p + [0.0] * (3 - len(p))


def compile_scene(scene: Scene, *, startup_ramp: float | None = None,
                  spring_ramp: float | None = None, ramp_shape: str = "linear") -> CompiledScene:
    """Resolve a validated scene to core numbers.

    ``startup_ramp``: multiply every drive law by clamp(t / startup_ramp, 0, 1).
    ``spring_ramp``: springs' free length goes linearly from the initial length (no load) to the
    scene's free length over that time.
    ``ramp_shape="cosine"``: both ramps follow (1 - cos(pi s)) / 2 of the linear fraction s instead
    (zero slope at both ends).
    """
    scene.validate()
    if ramp_shape not in ("linear", "cosine"):
        raise SceneError(f"ramp_shape must be 'linear' or 'cosine', got {ramp_shape!r}")
    bidx = {b.name: i for i, b in enumerate(scene.bodies)}
    bidx[GROUND] = -1
    laws: list[CompiledLaw] = []

    def law(spec, path: str) -> int:
        c = compile_law(spec, path=path)
        if startup_ramp:
            c = c.with_startup_ramp(startup_ramp, shape=ramp_shape)
        laws.append(c)
        return len(laws) - 1

    q0 = np.array([c for b in scene.bodies for c in (*b.position, b.angle)], float)
    v0 = np.array([c for b in scene.bodies for c in (*b.velocity, b.angular_velocity)], float)

    joints = []
    for j in scene.joints:
        key = f"{j.type}/{scene.dimension}"
        if key not in _core.joint_types:
            raise SceneError(f"joint type {j.type!r} is not available in {scene.dimension}-D scenes",
                             path=f"joint {j.name!r}.type")
        type_id, _rows = _core.joint_types[key]
        joints.append({"name": j.name, "type": type_id, "body": [bidx[j.body1], bidx[j.body2]],
                       "s": [_pt(scene.point(j.body1, j.point1)), _pt(scene.point(j.body2, j.point2))],
                       "par": []})
    springs = []
    for i, s in enumerate(scene.springs):
        s0, s1 = _pt(scene.point(s.body1, s.point1)), _pt(scene.point(s.body2, s.point2))
        L_init = float(np.linalg.norm(_world(scene, s.body2, s1) - _world(scene, s.body1, s0)))
        L0 = L_init if s.free_length is None else float(s.free_length)
        length_law = -1
        if spring_ramp:
            T1 = float(spring_ramp)
            spec = ({"ramp": {"t0": 0.0, "t1": T1, "from": L_init, "to": L0}} if ramp_shape == "linear" else
                    {"piecewise": [[0.0, f"{L_init!r} + ({L0 - L_init!r})*(1 - cos({np.pi / T1!r}*t))*0.5"],
                                   [T1, L0]]})
            laws.append(compile_law(spec, path=f"spring[{i}].free_length"))
            length_law = len(laws) - 1
        springs.append({"name": s.name, "body": [bidx[s.body1], bidx[s.body2]], "s": [s0, s1],
                        "k": float(s.stiffness), "c": float(s.damping), "L0": L0, "length_law": length_law})
    torques = [{"name": t.name, "body": bidx[t.body],
                "reaction": bidx[t.reaction_body] if t.reaction_body else -1,
                "law": law(t.value, f"torque[{i}].value")} for i, t in enumerate(scene.torques)]
    forces = [{"name": f.name, "body": bidx[f.body], "s": _pt(scene.point(f.body, f.point)),
               "law": [law(v, f"force[{i}].value[{k}]") for k, v in enumerate(f.value)]}
              for i, f in enumerate(scene.forces)]
    model = {"dim": scene.dimension, "gravity": _pt(scene.gravity),
             "laws": [c.to_arrays() for c in laws],
             "bodies": [{"name": b.name, "mass": float(b.mass), "inertia": float(b.inertia)} for b in scene.bodies],
             "joints": joints, "springs": springs, "torques": torques, "forces": forces}
    rows, r = [], 0
    for j in joints:
        n = _core.joint_types[f"{scene.joints[len(rows)].type}/{scene.dimension}"][1]
        rows.append((r, n))
        r += n
    bps: dict[float, bool] = {}
    for c in laws:
        for bp in c.breakpoints:
            bps[bp.t] = bps.get(bp.t, False) or bp.is_jump
    return CompiledScene(scene, model, laws, q0, v0, [b.name for b in scene.bodies],
                         [j.name for j in scene.joints], rows, [s.name for s in scene.springs],
                         [t.name for t in scene.torques], sorted(bps.items()))


def _world(scene: Scene, body: str, s: list[float]) -> np.ndarray:
    if body == GROUND:
        return np.array(s[:2])
    b = scene.body(body)
    c, sn = np.cos(b.angle), np.sin(b.angle)
    return np.array(b.position, float) + np.array([c * s[0] - sn * s[1], sn * s[0] + c * s[1]])
