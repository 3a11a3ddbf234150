"""State-dependent laws: the state a drive or force law may read, and its resolution.

A law may read, besides the time ``t``::

    q('joint')  qd('joint')          a joint's coordinate and its rate (m or rad), when the joint has one;
    q('joint', k)  qd('joint', k)    coordinate k of a joint with several (spatial cylindrical: 0 the
                                     translation, 1 the rotation), the columns of res.joint(name).coordinates
    x('body') y('body') z('body')    a body's centre of mass (world frame, m; z in 3-D scenes only)
    vx('body') vy('body') vz('body') its velocity (m/s)
    angle('body') omega('body')      a planar rigid body's angle and angular velocity (rad, rad/s)

The parser (timelaw.py) turns each distinct reference of a law into a slot, read by the opcode
VAR with the slot number; :class:`StateRef` is what a slot refers to. compile_scene resolves the
names to the C++ core's probes (model.py, :func:`resolve`): one probe per distinct reference in
the scene, evaluated once per force evaluation (cpp/include/twinbody/timefn.hpp, "State laws").
"""
from __future__ import annotations

import math
from typing import NamedTuple

from .errors import SceneError

# name -> (kind, what it reads); kinds: "joint" (a joint name, optional coordinate index), "body"
STATE_FUNCTIONS: dict[str, tuple[str, str]] = {
    "q": ("joint", "coordinate"), "qd": ("joint", "rate"),
    "x": ("body", "x"), "y": ("body", "y"), "z": ("body", "z"),
    "vx": ("body", "vx"), "vy": ("body", "vy"), "vz": ("body", "vz"),
    "angle": ("body", "angle"), "omega": ("body", "omega"),
}
MAX_SLOTS = 8  # distinct state references per law (kLawMaxVars in timefn.hpp)

ALLOWED_STATE = ("state: q('joint') qd('joint') (q('joint', k) for coordinate k of a joint with several), "
                 "x('body') y('body') z('body') vx('body') vy('body') vz('body') angle('body') omega('body')")


class StateRef(NamedTuple):
    """One state quantity a law reads: ``func`` a key of STATE_FUNCTIONS or "input", ``name`` the
    joint or body (None for an input), ``index`` the coordinate index (joint functions; None: the
    joint's only one)."""
    func: str
    name: str | None = None
    index: int | None = None

    def text(self) -> str:
        if self.name is None:
            return self.func
        return f"{self.func}({self.name!r}" + (f", {self.index}" if self.index is not None else "") + ")"


# a spring's tension law reads its own deflection d = L - free_length and rate v = dL/dt through
# these slots (probe indices -1, -2: cpp/include/twinbody/forces/spring.hpp)
DEFLECTION, RATE = StateRef("d"), StateRef("v")
OWN_PROBES = {DEFLECTION: -1, RATE: -2}


def spring_names(stiffness, damping) -> dict:
    """The names a spring's tension law reads besides t and the state functions: d (m) and v
    (m/s), its deflection and rate, and its ``stiffness`` and ``damping`` keys as constants."""
    return {"d": DEFLECTION, "v": RATE, "stiffness": float(stiffness or 0.0), "damping": float(damping or 0.0)}


# probe kinds: mirror of the C++ ProbeKind (timefn.hpp)
PROBE_KINDS = {"body_q": 0, "body_v": 1, "joint_q": 2, "joint_qd": 3, "input": 4}
INPUT = StateRef("input")  # the reference of an input law: the drive's own input


def input_law(spec: dict, path: str | None):
    """``{input = VALUE}``: the drive is an input of a Simulation (Simulation.set_input(name, value)),
    VALUE its value until the first set; one VAR slot that reads it."""
    from .timelaw import VAR, CompiledLaw, _number

    _number(spec["input"], f"{path}.input" if path else "input", "the input's initial value")
    return CompiledLaw(spec, (-math.inf,), (((VAR, 0.0),),), path, refs=(INPUT,))


def input_value(spec) -> float | None:
    """The initial value of an input law as written, or None when the law is not one."""
    return float(spec["input"]) if isinstance(spec, dict) and set(spec) == {"input"} else None


def resolve(ref: StateRef, scene, *, path: str) -> tuple[int, int, int]:
    """(probe kind, index, component) of one reference in a validated scene; a SceneError naming
    the law's key path and what is wrong otherwise."""
    from .result import COORDINATE_LABELS, JOINT_COORDINATES

    where = f"{ref.text()}"
    if ref.func == "input":
        if not (path or "").startswith(("torque[", "actuator[")):
            raise SceneError("an input ({input = value}) drives a torque or an actuator only", path=path)
        return PROBE_KINDS["input"], -1, 0  # compile_scene numbers the inputs
    kind, what = STATE_FUNCTIONS[ref.func]
    dim = scene.dimension
    if kind == "joint":
        j = _named(where, path, "joint", ref.name, [j.name for j in scene.joints])
        joint = scene.joints[j]
        coords = JOINT_COORDINATES.get(joint.type, ())
        if dim == 2 and joint.type == "revolute":
            by_name = {b.name: b for b in scene.bodies}
            if any(b in by_name and by_name[b].is_particle for b in (joint.body1, joint.body2)):
                coords = ()  # on a particle a planar revolute joint is a point coincidence: no angle
        if not coords:
            raise SceneError(f"{where}: joint {ref.name!r} ({joint.type}) has no coordinate to read", path=path)
        if ref.index is None:
            if len(coords) > 1:
                raise SceneError(f"{where}: joint {ref.name!r} ({joint.type}) has {len(coords)} coordinates: write "
                                 + " or ".join(f"{ref.func}({ref.name!r}, {k})" for k in range(len(coords)))
                                 + " (" + ", ".join(f"{k} the {label.split(' [')[0]}" for k, label
                                                    in enumerate(COORDINATE_LABELS[joint.type])) + ")", path=path)
            comp = coords[0]
        else:
            if not 0 <= ref.index < len(coords):
                raise SceneError(f"{where}: joint {ref.name!r} ({joint.type}) has coordinate"
                                 f"{'s 0 .. ' + str(len(coords) - 1) if len(coords) > 1 else ' 0 only'}",
                                 path=path)
            comp = coords[ref.index]
        return PROBE_KINDS["joint_q" if what == "coordinate" else "joint_qd"], j, comp
    b = _named(where, path, "body", ref.name, [b.name for b in scene.bodies])
    body = scene.bodies[b]
    if what in ("angle", "omega"):
        if dim != 2 or body.is_particle:
            raise SceneError(f"{where}: {ref.func}() reads a planar rigid body's angle or rate; body {ref.name!r} "
                             f"is {'a particle' if body.is_particle else 'spatial'}", path=path)
        return PROBE_KINDS["body_q" if what == "angle" else "body_v"], b, 2
    comp = "xyz".index(what[-1])
    if comp >= dim:
        raise SceneError(f"{where}: a {dim}-D scene has no z coordinate", path=path)
    return PROBE_KINDS["body_q" if what in ("x", "y", "z") else "body_v"], b, comp


def _named(where: str, path: str, kind: str, name: str, names: list[str]) -> int:
    """The index of the joint or body ``name``, or a SceneError listing the ones there are."""
    if name not in names:
        plural = {"joint": "joints", "body": "bodies"}[kind]
        raise SceneError(f"{where}: no {kind} is named {name!r} ({plural}: {', '.join(map(repr, names)) or 'none'})",
                         path=path)
    return names.index(name)
