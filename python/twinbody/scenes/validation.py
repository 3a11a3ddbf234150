"""Validating a scene: every problem collected (a _Problems list names each by its key path, and
its TOML line when read from a file) and raised together as one SceneError; the drive laws'
finiteness over a run (check_laws)."""
from __future__ import annotations

import math
from typing import Any

from ..errors import SceneError
from ..expression import run_program
from ..statelaw import OWN_PROBES, resolve, spring_names
from ..timelaw import LAW_GRID, compile_law, derivative, first_nonfinite
from .elements import (_KEY_MEANING, ACTUATOR_KINDS, AXIS_JOINTS, BODY_KINDS, CENTRE, GROUND, JOINT_FIELDS,
                       MOTION_COORDINATES, POINT_JOINTS)
from .toml import _Problems



def validate(scene, p: _Problems) -> None:
    """Every problem of the scene into ``p``, raised together (one SceneError)."""
    dim = scene.dimension
    names: dict[str, str] = {}
    repeated: list[tuple[str, str, str]] = []   # (path, body name, path of the first) of repeated body names
    unresolved: list[tuple[str, str]] = []      # (path, name) of references to no body, with repeated names

    def unique(kind: str, path: str, name: str) -> None:
        if name == GROUND:
            p.add(f"{path}.name", f"{name!r} is reserved for the ground")
        elif (kind, name) in names:
            if kind == "body":  # reported at the end, with the references it leaves unresolved
                repeated.append((path, name, names[(kind, name)]))
            else:
                p.add(f"{path}.name", f"duplicate {kind} name {name!r} (also {names[(kind, name)]})")
        else:
            names[(kind, name)] = path

    bodies = {}
    if not scene.bodies:
        p.add("body", "the scene has no bodies: it needs at least one [[body]] (a rigid body or a particle) to move")
    for i, b in enumerate(scene.bodies):
        path = f"body[{i}]"
        unique("body", path, b.name)
        bodies.setdefault(b.name, b)  # the first of a name, as Scene.body() finds it
        if not _finite(b.mass) or b.mass <= 0:
            p.add(f"{path}.mass", f"{b.mass!r} (body {b.name!r}): must be a positive number of kg")
        if b.kind not in BODY_KINDS:
            p.add(f"{path}.kind", f"{b.kind!r}: must be one of {list(BODY_KINDS)}")
        if not isinstance(b.exact, bool):
            p.add(f"{path}.exact", f"{b.exact!r}: must be true (assembling the initial state keeps this body's "
                  "pose and velocity) or false")
        if b.is_particle:
            if b.points:
                p.add(f"{path}.points", f"particle {b.name!r} has no points besides its centre ({CENTRE!r})")
        elif dim == 2:
            if not _finite(b.inertia) or b.inertia <= 0:
                p.add(f"{path}.inertia", f"{b.inertia!r} (body {b.name!r}): must be a positive number of "
                      "kg m^2 (planar: the moment of inertia about the centre of mass)")
            if not _finite(b.angle):
                p.add(f"{path}.angle", f"{b.angle!r}: must be a finite number of radians")
            if not _finite(b.angular_velocity):
                p.add(f"{path}.angular_velocity", f"{b.angular_velocity!r}: must be a finite number of rad/s")
        else:
            _check_inertia3(p, f"{path}.inertia", b.inertia, b.name)
            if _check_vector(p, f"{path}.orientation", b.orientation, 4):
                nrm = math.sqrt(sum(x * x for x in b.orientation))
                if abs(nrm - 1.0) > 1e-6:
                    p.add(f"{path}.orientation", f"{b.orientation!r}: a unit quaternion [e0, e1, e2, e3] is "
                          f"required (its norm is {nrm:.9g})")
            _check_vector(p, f"{path}.angular_velocity", b.angular_velocity, 3)
        _check_vector(p, f"{path}.position", b.position, dim)
        _check_vector(p, f"{path}.velocity", b.velocity, dim)
        if not isinstance(b.points, dict):
            p.add(f"{path}.points", "must be a table of name = [x, y]")
        else:
            for pn, pv in b.points.items():
                _check_vector(p, f"{path}.points.{pn}", pv, dim)

    def ref_body(path: str, name: Any) -> bool:
        if not isinstance(name, str):
            p.add(path, f"{name!r}: must be a body name (a string); bodies: {sorted(bodies)} or 'ground'")
            return False
        if name == GROUND or name in bodies:
            return name not in {r[1] for r in repeated}  # a repeated name: which body is meant is unknown
        if repeated:  # most likely the body whose name was repeated: said once, with the repetition
            unresolved.append((path, name))
        else:
            p.add(path, f"{name!r}: no such body; bodies: {sorted(bodies)} or 'ground'")
        return False

    def ref_point(path: str, body: str, point: Any) -> None:
        particle = body != GROUND and bodies[body].is_particle
        if isinstance(point, str):
            if body != GROUND and point == CENTRE:
                return
            table = scene.ground_points if body == GROUND else bodies[body].points
            if particle:
                p.add(path, f"{point!r}: particle {body!r} has no extent: its only point is its centre "
                      f"({CENTRE!r} or {[0.0] * dim})")
            elif point not in table:
                p.add(path, f"{point!r}: body {body!r} has no such point; points: {sorted(table)}")
        elif _check_vector(p, path, point, dim) and particle and any(x != 0 for x in point):
            p.add(path, f"{point!r}: particle {body!r} has no extent: its only point is its centre "
                  f"({CENTRE!r} or {[0.0] * dim})")

    def particle(name: Any) -> bool:
        return isinstance(name, str) and name in bodies and bodies[name].is_particle

    for i, b in enumerate(scene.bodies):
        path = f"body[{i}]"
        if b.angular_velocity_frame not in ("body", "world") or (dim == 2 and b.angular_velocity_frame != "body"):
            p.add(f"{path}.angular_velocity_frame", f"{b.angular_velocity_frame!r}: must be 'body' (the default) "
                  "or 'world' (spatial bodies: the frame the angular velocity is given in)")
        if b.point_masses and b.is_particle:
            p.add(f"{path}.point_masses", f"particle {b.name!r} has no extent: add the mass to its own")
            continue
        for k, pm in enumerate(b.point_masses):
            m = pm.get("mass")
            if not _finite(m) or m <= 0:
                p.add(f"{path}.point_masses[{k}].mass", f"{m!r} (body {b.name!r}): must be a positive number of kg")
            if "point" in pm:
                ref_point(f"{path}.point_masses[{k}].point", b.name, pm["point"])

    for i, j in enumerate(scene.joints):
        path = f"joint[{i}]"
        unique("joint", path, j.name)
        if j.type not in JOINT_FIELDS[dim]:
            continue
        spec = JOINT_FIELDS[dim][j.type]
        for k in spec["required"]:
            if k not in ("point1", "point2") and getattr(j, k) is None:
                p.add(f"{path}.{k}", f"joint {j.name!r} ({j.type}) needs {k} ({_KEY_MEANING[k]})")
        if "axis2" in spec["required"] + spec["optional"] and j.axis2 is not None \
                and _check_vector(p, f"{path}.axis2", j.axis2, dim):
            nrm = math.sqrt(sum(x * x for x in j.axis2))
            if abs(nrm - 1.0) > 1e-9:
                p.add(f"{path}.axis2", f"{j.axis2!r}: joint {j.name!r}'s second axis must be a unit vector "
                      f"(norm {nrm:.9g})")
        if j.type in AXIS_JOINTS[dim]:
            given = [k for k in ("axis", "axis1") if getattr(j, k) is not None]
            if len(given) != 1:
                p.add(f"{path}.axis", f"joint {j.name!r} ({j.type}) needs exactly one of axis (world frame at "
                      "t = 0) or axis1 (body1's frame)")
            elif _check_vector(p, f"{path}.{given[0]}", getattr(j, given[0]), dim):
                nrm = math.sqrt(sum(x * x for x in getattr(j, given[0])))
                if abs(nrm - 1.0) > 1e-9:
                    p.add(f"{path}.{given[0]}", f"{getattr(j, given[0])!r}: must be a unit vector (norm {nrm:.9g})")
        ok1 = ref_body(f"{path}.body1", j.body1)
        ok2 = ref_body(f"{path}.body2", j.body2)
        if ok1 and ok2 and j.body1 == j.body2:
            p.add(f"{path}.body2", f"{j.body2!r}: a joint needs two different bodies (joint {j.name!r})")
        if ok1:
            ref_point(f"{path}.point1", j.body1, j.point1)
        if ok2:
            ref_point(f"{path}.point2", j.body2, j.point2)
        for k, bn in (("body1", j.body1), ("body2", j.body2)):
            if particle(bn) and j.type not in POINT_JOINTS[dim]:
                p.add(f"{path}.{k}", f"{bn!r} is a particle (no orientation): a {j.type} joint constrains "
                      f"rotations; particles take {' or '.join(sorted(POINT_JOINTS[dim]))} joints")
        if "length" in spec["optional"] and j.length is not None and (not _finite(j.length) or j.length <= 0):
            p.add(f"{path}.length", f"{j.length!r}: must be a positive number of m (omit it to use the "
                  "initial distance between the two points)")
    for i, s in enumerate(scene.springs):
        path = f"spring[{i}]"
        unique("spring", path, s.name)
        if ref_body(f"{path}.body1", s.body1):
            ref_point(f"{path}.point1", s.body1, s.point1)
        if ref_body(f"{path}.body2", s.body2):
            ref_point(f"{path}.point2", s.body2, s.point2)
        if s.body1 == s.body2 and s.point1 == s.point2:
            p.add(f"{path}.point2", f"{s.point2!r}: spring {s.name!r} joins a point of body {s.body1!r} to "
                  "itself (it has no length and no direction)")
        if s.stiffness is None and s.law is None:
            p.add(f"{path}.stiffness", f"spring {s.name!r} needs a stiffness (N/m) or a tension law")
        elif s.stiffness is not None and (not _finite(s.stiffness) or s.stiffness < 0):
            p.add(f"{path}.stiffness", f"{s.stiffness!r}: must be a number >= 0 N/m")
        if s.law is not None:
            _check_law(p, f"{path}.law", s.law, scene, names=spring_names(s.stiffness, s.damping))
        if not _finite(s.damping) or s.damping < 0:
            p.add(f"{path}.damping", f"{s.damping!r}: must be a number >= 0 N s/m")
        if s.free_length is not None and (not _finite(s.free_length) or s.free_length < 0):
            p.add(f"{path}.free_length", f"{s.free_length!r}: must be a number >= 0 m (omit it to use the "
                  "initial length)")
    for i, t in enumerate(scene.torques):
        path = f"torque[{i}]"
        unique("drive", path, t.name)
        ref_body(f"{path}.body", t.body)
        if t.reaction_body is not None:
            ref_body(f"{path}.reaction_body", t.reaction_body)
        if t.reaction_body is not None and t.reaction_body == t.body:
            p.add(f"{path}.reaction_body", f"{t.reaction_body!r}: must differ from the body the torque acts on "
                  "(omit it for a torque against the ground)")
        for k, bn in (("body", t.body), ("reaction_body", t.reaction_body)):
            if particle(bn):
                p.add(f"{path}.{k}", f"{bn!r} is a particle: a torque needs a body that can rotate")
        if t.axis is not None and _check_vector(p, f"{path}.axis", t.axis, 3):
            if abs(math.sqrt(sum(x * x for x in t.axis)) - 1.0) > 1e-9:
                p.add(f"{path}.axis", f"{t.axis!r}: must be a unit vector")
    joints = {j.name: j for j in scene.joints}
    for i, a in enumerate(scene.actuators):
        path = f"actuator[{i}]"
        unique("drive", path, a.name)
        j = joints.get(a.joint)
        if j is None:
            p.add(f"{path}.joint", f"{a.joint!r}: no such joint; joints: {sorted(joints)}")
        elif particle(j.body1) or particle(j.body2):
            p.add(f"{path}.joint", f"{a.joint!r} attaches a particle: actuators act on rigid bodies only")
        elif a.kind not in ("force", "torque"):
            p.add(f"{path}.kind", f"{a.kind!r}: must be 'force' (along the joint axis) or 'torque' (about it)")
        else:
            allowed = ACTUATOR_KINDS[dim].get(j.type, ())
            if a.kind not in allowed:
                p.add(f"{path}.kind", f"{a.kind!r}: a {j.type} joint ({a.joint!r}) takes "
                      f"{' or '.join(allowed) or 'no'} actuators")
    prescribed: dict[tuple[str, str], str] = {}
    for i, mo in enumerate(scene.motions):
        path = f"motion[{i}]"
        unique("drive", path, mo.name)
        j = joints.get(mo.joint)
        allowed = MOTION_COORDINATES[dim].get(j.type, ()) if j is not None else ()
        if j is None:
            p.add(f"{path}.joint", f"{mo.joint!r} (motion {mo.name!r}): no such joint; joints: {sorted(joints)}")
        elif not allowed:
            kinds = ", ".join(sorted(MOTION_COORDINATES[dim]))
            p.add(f"{path}.joint", f"{mo.joint!r} (motion {mo.name!r}) is a {j.type} joint: motions prescribe the "
                  f"coordinate of a {kinds} joint in a {dim}-D scene")
        elif mo.coordinate is None and len(allowed) > 1:
            p.add(f"{path}.coordinate", f"motion {mo.name!r}: joint {mo.joint!r} ({j.type}) has two coordinates: "
                  f"give coordinate = {' or '.join(map(repr, allowed))}")
        elif mo.coordinate is not None and mo.coordinate not in allowed:
            p.add(f"{path}.coordinate", f"{mo.coordinate!r} (motion {mo.name!r}): joint {mo.joint!r} ({j.type}) "
                  f"has the coordinate{'s' if len(allowed) > 1 else ''} {' or '.join(map(repr, allowed))}")
        elif particle(j.body1) or particle(j.body2):
            p.add(f"{path}.joint", f"{mo.joint!r} (motion {mo.name!r}) attaches a particle, which has no rotation: "
                  "a motion drives a joint between rigid bodies")
        else:
            key = (mo.joint, mo.coordinate or allowed[0])
            if key in prescribed:
                p.add(f"{path}.joint", f"motion {mo.name!r} prescribes the {key[1]} of joint {mo.joint!r}, which "
                      f"{prescribed[key]} prescribes already (one motion per coordinate)")
            prescribed.setdefault(key, f"{path} ({mo.name!r})")
        _check_motion_law(p, f"{path}.value", mo)
    for i, f in enumerate(scene.forces):
        path = f"force[{i}]"
        unique("drive", path, f.name)
        if ref_body(f"{path}.body", f.body) and f.body != GROUND:
            ref_point(f"{path}.point", f.body, f.point)
        if not isinstance(f.value, list) or len(f.value) != dim:
            p.add(f"{path}.value", f"{f.value!r}: must be a list of {dim} time laws (world components)")
    for path, law in scene.laws():
        _check_law(p, path, law, scene)
    for path, law in scene.references():
        _check_law(p, path, law)  # a time law: the report evaluates it on the output times
    for path, name, first in repeated:
        missing = sorted({n for _, n in unresolved})
        also = (f"; the scene refers to {', '.join(map(repr, missing))} ({', '.join(q for q, _ in unresolved)}), "
                f"which no body is named: was {path} meant to be {missing[0]!r}?") if missing else ""
        p.add(f"{path}.name", f"duplicate body name {name!r} (also {first}){also}")
    p.raise_if_any()


def check_laws(scene, t0: float = 0.0, t_end: float | None = None):
    """Every drive law finite over the run's interval [t0, t_end] (default: the scene's t_end),
    by :func:`twinbody.timelaw.first_nonfinite` (t0, t_end, both sides of every breakpoint and
    a grid of 1000 intervals); one SceneError naming each law that is not, by its key path."""
    t1 = float(scene.t_end if t_end is None else t_end)
    p = _Problems(scene.source)
    checked = [(path, law, None) for path, law in scene.laws()]
    for i, mo in enumerate(scene.motions):  # a motion's rate and acceleration enter the run too
        try:
            rate = derivative(mo.value)
            checked += [(f"motion[{i}].value", rate, ("rate", mo)), (f"motion[{i}].value", derivative(rate),
                                                                      ("acceleration", mo))]
        except SceneError:  # validation says why
            continue
    for path, law, derived in checked:
        try:
            bad = first_nonfinite(law, t0, t1)
        except SceneError:  # a law that does not compile: validation reports it with the rest
            continue
        if bad is not None:
            t, value = bad
            if derived:
                what, mo = derived
                p.add(path, f"the {what} of {_short(mo.value)} (motion {mo.name!r}) is {value!r} at t = {t:.6g} s, "
                      f"inside the run's interval [{t0:g}, {t1:g}] s: a motion needs a finite rate and acceleration "
                      "(sqrt(t) has neither at 0); shift or smooth the law")
                continue
            p.add(path, f"{_short(law)} is {value!r} at t = {t:.6g} s, inside the run's interval [{t0:g}, {t1:g}] s "
                  f"(laws are checked at the start, the end, both sides of every breakpoint and on {LAW_GRID} "
                  "intervals): a drive must stay finite over the run; guard the expression (e.g. max(t, 1e-3) "
                  "for t in 1/t, or a piecewise law that starts later) or end the run before")
    p.raise_if_any()
    return scene


def _finite(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _check_name(p: _Problems, path: str, name: Any) -> None:
    if not isinstance(name, str) or not name.strip():
        p.add(path, f"{name!r}: must be a non-empty string")
    elif name != name.strip():
        p.add(path, f"{name!r}: must not begin or end with spaces")


def _check_keys(p: _Problems, path: str, table: dict, *, required, optional) -> None:
    for k in required:
        if k not in table:
            p.add(f"{path}.{k}", "missing (required)")
    allowed = set(required) | set(optional)
    for k in table:
        if k not in allowed:
            p.add(f"{path}.{k}", f"unknown key; allowed: {sorted(allowed)}")


def _check_vector(p: _Problems, path: str, v: Any, n: int) -> bool:
    if not isinstance(v, (list, tuple)) or len(v) != n or not all(_finite(x) for x in v):
        p.add(path, f"{v!r}: must be a list of {n} finite numbers")
        return False
    return True


def _check_inertia3(p: _Problems, path: str, J: Any, body: str) -> None:
    """Spatial inertia: [Ixx, Iyy, Izz] (principal) or a 3x3 symmetric positive-definite matrix
    whose principal moments satisfy the triangle inequality."""
    import numpy as np

    ok = False
    if isinstance(J, (list, tuple)) and len(J) == 3 and all(_finite(x) for x in J):
        M = np.diag(J).astype(float)
        ok = True
    elif (isinstance(J, (list, tuple)) and len(J) == 3
          and all(isinstance(r, (list, tuple)) and len(r) == 3 and all(_finite(x) for x in r) for r in J)):
        M = np.array(J, float)
        ok = True
    if not ok:
        p.add(path, f"{J!r} (body {body!r}): must be [Ixx, Iyy, Izz] or a 3x3 matrix of finite numbers, kg m^2")
        return
    if not np.allclose(M, M.T, rtol=1e-12, atol=0.0):
        p.add(path, f"{J!r} (body {body!r}): must be symmetric")
        return
    ev = np.linalg.eigvalsh(M)
    if ev[0] <= 0:
        p.add(path, f"{J!r} (body {body!r}): must be positive definite (principal moments {ev.tolist()})")
    elif ev[2] > ev[0] + ev[1] + 1e-12 * ev[2]:
        p.add(path, f"{J!r} (body {body!r}): principal moments {ev.tolist()} violate the triangle inequality "
              "(no rigid body has them)")


def _short(law: Any, limit: int = 60) -> str:
    """A law as written, for messages: its repr, cut to ``limit`` characters."""
    text = repr(law)
    return text if len(text) <= limit else text[:limit - 5] + " ...'"


def _check_motion_law(p: _Problems, path: str, mo) -> None:
    """A motion's law has a rate and an acceleration (timelaw.derivative), and its value and rate are
    continuous at every segment boundary (a jump in either would need an impulse)."""
    try:
        law = compile_law(mo.value, path=path)
        rate = derivative(law)
        derivative(rate)
    except SceneError as e:
        msg = str(e).split(": ", 1)[-1] if str(e).startswith(path) else str(e)
        if "has no derivative" in msg or "derivative of" in msg:  # (a law that does not compile: _check_law says so)
            p.add(path, f"motion {mo.name!r} (joint {mo.joint!r}): {msg}")
        return
    for what, c in (("value", law), ("rate", rate)):
        for k in range(1, c.nseg):
            tb = c.seg_t0[k]
            a, b = run_program(c.programs[k - 1], tb), run_program(c.programs[k], tb)
            if not abs(a - b) <= 1e-9 * (1.0 + max(abs(a), abs(b))):
                p.add(path, f"motion {mo.name!r} (joint {mo.joint!r}): its {what} jumps at t = {tb:g} s ({a:.6g} to "
                      f"{b:.6g}): a prescribed coordinate must have a continuous value and rate (a jump needs an "
                      "impulse); blend the segments (e.g. a cosine ramp) or start the motion where the last one ends")
                return


def _check_law(p: _Problems, path: str, law: Any, scene=None, names: dict | None = None) -> None:
    """The law compiles; with ``scene``, it may read the state, and every joint or body it names exists;
    ``names``: its element's own (statelaw.spring_names)."""
    try:
        c = compile_law(law, path=path, state=scene is not None, names=names)
        for ref in c.refs:
            if ref not in OWN_PROBES:
                resolve(ref, scene, path=path)
    except SceneError as e:
        p.add(path, str(e).split(": ", 1)[-1] if str(e).startswith(path) else str(e))
