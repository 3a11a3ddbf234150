"""From a Scene to the numbers the C++ core holds (its Model), plus names and the initial state.

Names are resolved to indices here, points to body-frame coordinates, drive laws to compiled
programs, and the core's Model is built through its builder (cpp/include/twinbody/model.hpp, one
call per element: the model's one description); the systems of both paths copy it.
"""
from __future__ import annotations

import functools
import pickle
from collections import Counter, OrderedDict
from dataclasses import dataclass, field

import numpy as np

from . import _core
from .errors import SceneError
from .scenes.elements import AXIS_JOINTS, BODY_SIZES, CENTRE, GROUND, JOINT_FIELDS, MOTION_COORDINATES, inertia_matrix
from .scenes.scene import Scene
from .statelaw import INPUT, OWN_PROBES, PROBE_KINDS, input_value, resolve, spring_names
from .timelaw import CompiledLaw, compile_law, derivative

FORMULATIONS = {"ggl": 0, "index1": 1, "index3": 2}


@dataclass
class CompiledScene:
    scene: Scene
    model: _core.Model               # the core's model (model.hpp), what _core.DaeSystem / ExplicitSystem copy
    laws: list[CompiledLaw]
    q0: np.ndarray
    v0: np.ndarray
    body_names: list[str]
    joint_names: list[str]
    joint_rows: list[tuple[int, int]]  # (first row, number of rows) per joint
    spring_names: list[str]
    drive_names: list[str]          # torques, then actuators, then motions
    breakpoints: list[tuple[float, bool]] = field(default_factory=list)  # (time, is_jump), sorted
    body_kinds: list[str] = field(default_factory=list)  # "rigid" or "particle", per body
    # (iq, nq, iv, nv) per body: where its coordinates sit in q and its velocities in v (read from
    # the core's Model: Model::finalize() computes the layout, model.hpp body_size the sizes)
    body_layout: list[tuple[int, int, int, int]] = field(default_factory=list)
    # (name, constraint row) per [[motion]]: its one row follows the joints' rows
    motion_rows: list[tuple[str, int]] = field(default_factory=list)
    inputs: list[str] = field(default_factory=list)  # the drives declared as inputs ({input = v}), in index order
    # what the solvers derive from the scene alone, computed once per compiled scene (the assembled
    # start, the penalty plan, ...): keys name the derivation and its options (solvers/*.py)
    memo: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def dim(self) -> int:
        return self.scene.dimension

    @functools.cached_property
    def scene_toml(self) -> str:
        """The scene as a file (what a Result records), made once per compiled scene."""
        return self.scene.to_toml()

    @functools.cached_property
    def scene_hash(self) -> str:
        """Scene.content_hash() of the compiled scene, from scene_toml."""
        import hashlib

        return hashlib.sha256(self.scene_toml.encode()).hexdigest()[:16]

    def check_laws(self, t0: float, t_end: float) -> None:
        """Scene.check_laws over [t0, t_end], once per interval."""
        key = ("laws", float(t0), float(t_end))
        if key not in self.memo:
            self.scene.check_laws(t0, t_end)
            self.memo[key] = True

    @property
    def nq(self) -> int:
        return len(self.q0)

    def body_slices(self, b: int) -> tuple[slice, slice]:
        """(coordinates, velocities) slices of body b in q and v."""
        iq, nq, iv, nv = self.body_layout[b]
        return slice(iq, iq + nq), slice(iv, iv + nv)

    def coordinate_name(self, i: int, velocity: bool = False) -> str:
        for b, (iq, nq, iv, nv) in enumerate(self.body_layout):
            start, n = (iv, nv) if velocity else (iq, nq)
            if start <= i < start + n:
                k = i - start
                break
        else:
            return f"{'velocity' if velocity else 'coordinate'} {i}"
        kind = "particle" if self.body_kinds[b] == "particle" else "rigid"
        names = {(2, False, "rigid"): ("x", "y", "angle"), (2, True, "rigid"): ("vx", "vy", "omega"),
                 (3, False, "rigid"): ("x", "y", "z", "e0", "e1", "e2", "e3"),
                 (3, True, "rigid"): ("vx", "vy", "vz", "wx", "wy", "wz"),
                 (2, False, "particle"): ("x", "y"), (2, True, "particle"): ("vx", "vy"),
                 (3, False, "particle"): ("x", "y", "z"), (3, True, "particle"): ("vx", "vy", "vz")}
        return f"body {self.body_names[b]!r} {names[(self.dim, velocity, kind)][k]}"

    @property
    def element_names(self) -> list[str]:
        """The constraint elements in row order: the joints, then the motions (one row each)."""
        return self.joint_names + [name for name, _ in self.motion_rows]

    @property
    def element_rows(self) -> list[tuple[int, int]]:
        """(first row, number of rows) of each of element_names."""
        return self.joint_rows + [(r, 1) for _, r in self.motion_rows]

    def element_label(self, j: int) -> str:
        """'joint NAME' or 'motion NAME' of element j."""
        kind = "joint" if j < len(self.joint_names) else "motion"
        return f"{kind} {self.element_names[j]!r}"

    def row_name(self, row: int) -> str:
        for name, (r0, n) in zip(self.joint_names, self.joint_rows):
            if r0 <= row < r0 + n:
                return f"joint {name!r} row {row - r0}"
        for name, r0 in self.motion_rows:
            if row == r0:
                return f"motion {name!r}"
        return f"row {row}"


def _pt(p) -> list[float]:
    p = [float(x) for x in p]
    return p + [0.0] * (3 - len(p))


_NO_INERTIA = (0.0,) * 9  # Model.add_body's inertia3 of a planar body or a particle
COMPILED_CACHE = 32  # compiled scenes kept (least recently used first out)
# Scenes with more bodies than this are refused before they are compiled (issue 17, hostile
# sizes): compiling and checking costs about 0.1 ms and 5 kB a body (measured: chain-20000 in
# 2.1 s of CPU and 95 MB), the MBD run's state about 70 bytes a body per output (t, y and the
# accelerations of a planar chain), so a 100,000-body scene takes 10 s and 0.5 GB before its first
# step and ~5.5 GB for its default 501 outputs in memory. Raise it to run such a scene (with
# output='run.h5', keep='file' or fewer output times).
MAX_BODIES = 20_000
_compiled: "OrderedDict[tuple, tuple[bytes, CompiledScene]]" = OrderedDict()


def compile_scene(scene: Scene | CompiledScene, *, startup_ramp: float | None = None,
                  spring_ramp: float | None = None, ramp_shape: str = "linear") -> CompiledScene:
    """Resolve a validated scene to core numbers.

    ``startup_ramp``: multiply every drive law by clamp(t / startup_ramp, 0, 1).
    ``spring_ramp``: springs' free length goes linearly from the initial length (no load) to the
    scene's free length over that time.
    ``ramp_shape="cosine"``: both ramps follow (1 - cos(pi s)) / 2 of the linear fraction s instead
    (zero slope at both ends).

    A scene compiled before (the same content: its pickled state, byte for byte, and the same
    options) gives the same CompiledScene object back, with what the solvers derived from it
    (``memo``: the assembled start, the penalty plan): a second run of a scene pays only for its
    integration (benchmarks/overhead.py). The CompiledScene holds a private copy of the scene, so
    editing the Scene afterwards changes what the next call compiles, never a compiled one. A
    CompiledScene given is returned as it is.
    """
    if isinstance(scene, CompiledScene):  # compiled already: itself (its own options stay)
        if startup_ramp is not None or spring_ramp is not None or ramp_shape != "linear":
            raise TypeError("compile_scene: this scene is compiled already; its ramps are fixed: compile the Scene "
                            "(compiled.scene) with the ramp options instead")
        return scene
    check_scene_size(scene)
    blob = pickle.dumps(scene, protocol=pickle.HIGHEST_PROTOCOL)
    key = (hash(blob), len(blob), startup_ramp, spring_ramp, ramp_shape)
    hit = _compiled.get(key)
    if hit is not None and hit[0] == blob:
        _compiled.move_to_end(key)
        return hit[1]
    cs = _compile(pickle.loads(blob), startup_ramp=startup_ramp, spring_ramp=spring_ramp, ramp_shape=ramp_shape)
    _compiled[key] = (blob, cs)
    while len(_compiled) > COMPILED_CACHE:
        _compiled.popitem(last=False)
    return cs


def check_scene_size(scene: Scene) -> None:
    """Refuse a scene of more than MAX_BODIES bodies before anything is built for it, with what
    it would cost (from its counts alone) and the override."""
    n = len(scene.bodies)
    if n <= MAX_BODIES:
        return
    dim = scene.dimension
    sizes = [BODY_SIZES["particle" if b.kind == "particle" else "rigid", dim] for b in scene.bodies]
    nq, nv = sum(n for n, _ in sizes), sum(n for _, n in sizes)
    types = Counter(j.type for j in scene.joints)
    nc = sum(_core.joint_types.get(f"{t}/{dim}", (0, 0))[1] * k for t, k in types.items())
    row = 8 * (1 + 2 * (nq + nv + 2 * nc + 2))  # an MBD output in memory: t, y, y' (GGL: 2 multipliers a row)
    raise SceneError(
        f"{n:,} bodies and {len(scene.joints):,} joints ({nq:,} coordinates, {nc:,} constraint rows), more than "
        f"twinbody.model.MAX_BODIES = {MAX_BODIES:,}: compiling and checking the scene would take about "
        f"{1e-4 * n:.2g} s and {5e3 * n / 1e6:.3g} MB before the first step (0.1 ms and 5 kB a body), and each "
        f"output of an MBD run {row / 1e6:.3g} MB in memory. Split the model, or raise that limit to run it "
        f"(with output='run.h5', keep='file' or few output times)", file=scene.source or f"scene {scene.name!r}")


def _compile(scene: Scene, *, startup_ramp: float | None, spring_ramp: float | None,
             ramp_shape: str) -> CompiledScene:
    """compile_scene() without the cache."""
    scene.validate()
    if ramp_shape not in ("linear", "cosine"):
        raise SceneError(f"ramp_shape must be 'linear' or 'cosine', got {ramp_shape!r}")
    source, scene = scene, composite_bodies(scene)
    bidx = {b.name: i for i, b in enumerate(scene.bodies)}
    bidx[GROUND] = -1
    laws: list[CompiledLaw] = []
    probes: list[tuple[int, int, int]] = []  # (kind, index, component): the state the laws read
    law_vars: list[list[int]] = []           # per law: the probe of each VAR slot
    inputs: dict[str, float] = {}            # drive name -> initial value, in input order
    # an imported model's joint coordinates are its file's: twinbody's plus the file's value at
    # twinbody's zero (importers.tree.JointSpace.coordinate_meta), in laws that read them and motions
    file_offsets = source.joint_space.coordinate_meta() if source.joint_space is not None else {}

    def file_offset(joint: str, comp: int) -> float:
        return float(file_offsets.get(joint, {}).get("offset", (0.0, 0.0))[comp])

    def law(spec, path: str, name: str | None = None, names: dict | None = None) -> int:
        c = compile_law(spec, path=path, state=True, names=names)
        if startup_ramp and names is None:  # (a spring's tension law is not a drive: it is not ramped)
            c = c.with_startup_ramp(startup_ramp, shape=ramp_shape)
        ids, shifts = [], {}
        for k, ref in enumerate(c.refs):
            if ref in OWN_PROBES:  # a spring law's deflection or rate
                ids.append(OWN_PROBES[ref])
                continue
            p = resolve(ref, scene, path=path)
            if p[0] == PROBE_KINDS["joint_q"]:
                shifts[k] = file_offset(scene.joints[p[1]].name, p[2])
            if ref == INPUT:
                inputs[name] = input_value(spec)
                p = (p[0], list(inputs).index(name), 0)
            if p not in probes:
                probes.append(p)
            ids.append(probes.index(p))
        laws.append(c.shifted(slots=shifts) if any(shifts.values()) else c)
        law_vars.append(ids)
        return len(laws) - 1

    spatial = scene.dimension == 3
    core = _core.Model(scene.dimension, _pt(scene.gravity))
    for b in scene.bodies:
        J = _NO_INERTIA if b.is_particle or not spatial else [x for row in inertia_matrix(b.inertia) for x in row]
        core.add_body(b.name, b.is_particle, float(b.mass), 0.0 if b.is_particle or spatial else float(b.inertia), J)
    axes = {}  # joint -> its axis frames (the motions on it take them too)
    for j in scene.joints:
        key = f"{j.type}/{scene.dimension}"
        if key not in _core.joint_types:
            raise SceneError(f"joint type {j.type!r} is not available in {scene.dimension}-D scenes",
                             path=f"joint {j.name!r}.type")
        s0, s1 = _pt(scene.point(j.body1, j.point1)), _pt(scene.point(j.body2, j.point2))
        par = []
        if "length" in JOINT_FIELDS[scene.dimension][j.type]["optional"]:  # par[0]: default the initial distance
            L_init = float(np.linalg.norm(_world(scene, j.body2, s1) - _world(scene, j.body1, s0)))
            length = L_init if j.length is None else float(j.length)
            if not length > 0:
                raise SceneError(f"the two points of {j.type} joint {j.name!r} coincide at t = 0: give a "
                                 "positive length (a rod of zero length has no direction)",
                                 path=f"joint {j.name!r}.length")
            par = [length]
        k = core.add_joint(j.name, _core.joint_types[key][0], bidx[j.body1], bidx[j.body2], s0, s1, par)
        if spatial or j.type in AXIS_JOINTS[2]:
            axes[j.name] = _axis_frames(scene, j)
            core.set_joint_axes(k, *axes[j.name])
    jidx = {j.name: i for i, j in enumerate(scene.joints)}
    for i, mo in enumerate(scene.motions):  # one row each, after the joints' (joints/motion.hpp)
        j = scene.joints[jidx[mo.joint]]
        coordinate = mo.coordinate or MOTION_COORDINATES[scene.dimension][j.type][0]
        path = f"motion[{i}].value"
        L = compile_law(mo.value, path=path)  # never under the startup ramp: a ramp would make its rate jump
        off = file_offset(mo.joint, 0 if coordinate == "translation" else 1)
        L = L.shifted(by=-off) if off else L
        rate = derivative(L)
        laws.extend([L, rate, derivative(rate)])
        law_vars.extend([[], [], []])  # a motion's law is a function of t alone
        k = core.add_joint(mo.name, _core.joint_types[f"motion-{coordinate}/{scene.dimension}"][0], bidx[j.body1],
                           bidx[j.body2], _pt(scene.point(j.body1, j.point1)), _pt(scene.point(j.body2, j.point2)),
                           [len(laws) - 3, len(laws) - 2, len(laws) - 1])
        if j.name in axes:
            core.set_joint_axes(k, *axes[j.name])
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
            law_vars.append([])
            length_law = len(laws) - 1
        k, c = float(s.stiffness or 0.0), float(s.damping)
        core.add_spring(s.name, bidx[s.body1], bidx[s.body2], s0, s1, k, c, L0, length_law,
                        -1 if s.law is None else law(s.law, f"spring[{i}].law", names=spring_names(k, c)))
    for i, t in enumerate(scene.torques):
        core.add_torque(t.name, bidx[t.body], bidx[t.reaction_body] if t.reaction_body else -1,
                        law(t.value, f"torque[{i}].value", name=t.name), _pt(t.axis or [0.0, 0.0, 1.0]))
    for i, a in enumerate(scene.actuators):
        core.add_actuator(a.name, jidx[a.joint], 0 if a.kind == "force" else 1,
                          law(a.value, f"actuator[{i}].value", name=a.name))
    for i, f in enumerate(scene.forces):
        core.add_force(f.name, bidx[f.body], _pt(scene.point(f.body, f.point)),
                       [law(v, f"force[{i}].value[{k}]") for k, v in enumerate(f.value)])
    for value in inputs.values():
        core.add_input(value)
    for p in probes:  # the probes before the laws that read them (model.hpp)
        core.add_probe(*p)
    for c, ids in zip(laws, law_vars, strict=True):
        core.add_law(*c.to_lists(), ids)
    core.finalize()
    # the layout is the core's (Model::finalize): each body's offsets, each joint's rows
    layout = [tuple(r) for r in core.body_layout()]
    q0l, v0l = [0.0] * core.nq, [0.0] * core.nv
    for b, (iq, nq, iv, nv) in zip(scene.bodies, layout, strict=True):
        if b.is_particle:
            q, v = list(b.position), list(b.velocity)
        elif spatial:
            q, v = [*b.position, *_unit(b.orientation)], [*b.velocity, *b.angular_velocity]
        else:
            q, v = [*b.position, b.angle], [*b.velocity, b.angular_velocity]
        q0l[iq:iq + nq], v0l[iv:iv + nv] = q, v
    q0, v0 = np.array(q0l, float), np.array(v0l, float)
    elements = core.joint_rows()  # the joints', then the motions'
    rows = [tuple(r) for r in elements[:len(scene.joints)]]
    motion_rows = [(mo.name, r) for mo, (r, _) in zip(scene.motions, elements[len(scene.joints):], strict=True)]
    bps: dict[float, bool] = {}
    for c in laws:
        for bp in c.breakpoints:
            bps[bp.t] = bps.get(bp.t, False) or bp.is_jump
    return CompiledScene(source, core, laws, q0, v0, [b.name for b in scene.bodies],
                         [j.name for j in scene.joints], rows, [s.name for s in scene.springs],
                         [t.name for t in scene.torques] + [a.name for a in scene.actuators]
                         + [mo.name for mo in scene.motions], sorted(bps.items()),
                         [b.kind for b in scene.bodies], layout, motion_rows, list(inputs))


def composite_bodies(scene: Scene) -> Scene:
    """The scene as the core sees it: every body with point masses merged into one rigid body (mass
    m + sum m_i, centre of mass c = sum m_i s_i / (m + sum m_i) in its frame, inertia about c by the
    parallel-axis rule: J + sum m_i (|s_i|^2 E - s_i s_i^T) - M (|c|^2 E - c c^T); planar
    I + sum m_i |s_i|^2 - M |c|^2), its position and velocity moved to c (v + w x R c), its points
    kept where they are on the body (so shifted by -c in the new frame; "centre" stays at the
    given position), and spatial angular velocities given in the world frame taken to the body
    frame (R^T w). The scene itself when there is nothing to do."""
    if not any(b.point_masses or b.angular_velocity_frame == "world" for b in scene.bodies):
        return scene
    out = scene.copy()
    spatial = scene.dimension == 3
    shift = {}  # body -> c (its frame): points given as coordinates move with the named ones
    for b in out.bodies:
        R = body_rotation(scene, b.name)
        if b.angular_velocity_frame == "world":
            b.angular_velocity = list(R.T @ np.asarray(b.angular_velocity, float))
            b.angular_velocity_frame = "body"
        if not b.point_masses:
            continue
        m = np.array([float(pm["mass"]) for pm in b.point_masses])
        S = np.array([_pt(scene.point(b.name, pm["point"])) for pm in b.point_masses])
        M = float(b.mass) + float(m.sum())
        c = (m[:, None] * S).sum(axis=0) / M
        E = np.eye(3)
        if spatial:
            J = np.asarray(inertia_matrix(b.inertia), float)
            J = J + sum(mi * (si @ si * E - np.outer(si, si)) for mi, si in zip(m, S)) - M * (c @ c * E - np.outer(c, c))
            b.inertia = (0.5 * (J + J.T)).tolist()
            w = R @ np.asarray(b.angular_velocity, float)
        else:
            b.inertia = float(b.inertia) + float(sum(mi * (si @ si) for mi, si in zip(m, S))) - M * float(c @ c)
            w = np.array([0.0, 0.0, float(b.angular_velocity)])
        Rc = R @ c
        d = scene.dimension
        b.position = list(np.asarray(_pt(b.position))[:d] + Rc[:d])
        b.velocity = list(np.asarray(_pt(b.velocity))[:d] + np.cross(w, Rc)[:d])
        pts = {CENTRE: [0.0] * d} if CENTRE not in b.points else {}
        pts.update(b.points)
        b.points = {k: list(np.asarray(_pt(v))[:d] - c[:d]) for k, v in pts.items()}
        b.mass = M
        b.point_masses = []
        shift[b.name] = c[:d]

    def moved(body, point):
        return list(np.asarray(point, float) - shift[body]) if body in shift and not isinstance(point, str) else point

    for e in out.joints + out.springs:
        e.point1, e.point2 = moved(e.body1, e.point1), moved(e.body2, e.point2)
    for f in out.forces:
        f.point = moved(f.body, f.point)
    return out


def _unit(e) -> list[float]:
    e = np.asarray(e, float)
    return list(e / np.linalg.norm(e))


def quat_to_matrix(e) -> np.ndarray:
    """Rotation matrix (body to world) of a unit quaternion [e0, e1, e2, e3], e0 the scalar part."""
    e0, e1, e2, e3 = _unit(e)
    eps = np.array([e1, e2, e3])
    S = np.array([[0, -e3, e2], [e3, 0, -e1], [-e2, e1, 0]])
    return (e0 * e0 - eps @ eps) * np.eye(3) + 2 * np.outer(eps, eps) + 2 * e0 * S


def body_rotation(scene: Scene, body: str) -> np.ndarray:
    """Initial rotation matrix of a body (identity for the ground); planar bodies about z."""
    if body == GROUND:
        return np.eye(3)
    b = scene.body(body)
    if b.is_particle:
        return np.eye(3)
    if scene.dimension == 3:
        return quat_to_matrix(b.orientation)
    c, s = np.cos(b.angle), np.sin(b.angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _world(scene: Scene, body: str, s: list[float]) -> np.ndarray:
    s = np.asarray(_pt(s))
    if body == GROUND:
        return s[:scene.dimension]
    b = scene.body(body)
    return (np.asarray(_pt(b.position)) + body_rotation(scene, body) @ s)[:scene.dimension]


def _perpendicular(u: np.ndarray) -> np.ndarray:
    """The body axis least aligned with u (first of x, y, z on a tie), made perpendicular to u. A tie
    is within 1e-9: an axis rotated into a body frame carries rounding noise (1e-17 instead of 0),
    and both bodies of a joint must pick the same axis for its rotation to start at 0."""
    a = np.abs(u)
    k = int(np.flatnonzero(a <= a.min() + 1e-9)[0])
    e = np.eye(3)[k]
    n = e - (e @ u) * u
    return n / np.linalg.norm(n)


def _axis_frames(scene: Scene, j) -> tuple[np.ndarray, ...]:
    """(u0, u1, n0, n1, m1): axis u_k and reference vectors n_k in each body frame, and body-1's m1 (see spatial_joints.hpp;
    planar joints: prismatic2d.hpp). The reference n is the joint's axis2 where it has one (a second
    axis, world frame at t = 0), else the body axis least aligned with u."""
    R0, R1 = body_rotation(scene, j.body1), body_rotation(scene, j.body2)
    if getattr(j, "axis", None) is not None:
        uw = np.asarray(_pt(j.axis), float)
    elif getattr(j, "axis1", None) is not None:
        uw = R0 @ np.asarray(_pt(j.axis1), float)
    else:
        uw = np.array([0.0, 0.0, 1.0])
    uw = uw / np.linalg.norm(uw)
    u0, u1 = R0.T @ uw, R1.T @ uw
    if scene.dimension == 2:  # planar (prismatic2d.hpp): m1 along the in-plane normal z x u at t = 0
        z = np.array([0.0, 0.0, 1.0])
        return u0, u1, z, z, R1.T @ (R0 @ np.cross(z, u0))
    if getattr(j, "axis2", None) is not None:
        nw = np.asarray(_pt(j.axis2), float)
        if abs(nw @ uw) > 1e-9 * np.linalg.norm(nw):
            raise SceneError(f"axis2 {list(j.axis2)!r} of joint {j.name!r} is not perpendicular to its axis "
                             f"{uw.tolist()!r} at t = 0 (their dot product is {nw @ uw:.3g}): give a direction "
                             "perpendicular to it", path=f"joint {j.name!r}.axis2")
        nw = nw / np.linalg.norm(nw)
        n0, n1 = R0.T @ nw, R1.T @ nw
    else:
        n0, n1 = _perpendicular(u0), _perpendicular(u1)
    m1 = R1.T @ (R0 @ np.cross(u0, n0))
    return u0, u1, n0, n1, m1
