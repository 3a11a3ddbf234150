"""Reading a scene from its TOML layout (a dict, as tomllib gives it): every key checked against
what its table allows, the elements built, then the whole scene validated (validation.py); all
problems reported together, each with its key path and, given the text, its line."""
from __future__ import annotations


from ..errors import SceneError
from .elements import BODY_KINDS, CENTRE, JOINT_FIELDS, JOINT_KEYS, Actuator, Body, Force, Joint, Motion, Spring, Torque
from .toml import _Problems, key_lines
from .validation import _check_keys, _check_name, _check_vector, _finite, validate



def read_scene(cls: type, d: dict, *, file: str | None = None, text: str | None = None):
    """Build and validate a scene from the TOML layout; all problems are reported together
    (with ``text``, the TOML the dict came from, each with its line too)."""
    if isinstance(d, dict) and "model" in d:
        raise SceneError("a [model] table (a URDF or MJCF model with additions, docs/models.md) is read by "
                         "tb.load_scene(file), or twinbody.importers.scene_from_toml(d, file=..., text=...) from a dict",
                         file=file)
    p = _Problems(file, key_lines(text) if text is not None else None)
    if not isinstance(d, dict):
        raise SceneError("a scene must be a table", file=file)
    known_top = {"scene", "ground", "body", "joint", "spring", "torque", "force", "actuator", "motion"}
    for k in d:
        if k not in known_top:
            p.add(k, f"unknown section; allowed: {sorted(known_top)}")
    head = d.get("scene", {})
    if not isinstance(head, dict):
        p.add("scene", "must be a table")
        head = {}
    _check_keys(p, "scene", head, required=("name",),
                optional=("description", "dimension", "t_end", "gravity", "output_interval"))
    dim = head.get("dimension", 2)
    if dim not in (2, 3):
        p.add("scene.dimension", f"{dim!r}: must be 2 (planar) or 3 (spatial)")
        dim = 2
    t_end = head.get("t_end", 1.0)
    if not _finite(t_end) or t_end <= 0:
        p.add("scene.t_end", f"{t_end!r}: must be a positive number of seconds")
    gravity = head.get("gravity", [0.0] * dim)
    if not _check_vector(p, "scene.gravity", gravity, dim):
        gravity = [0.0] * dim
    interval = head.get("output_interval")
    if interval is not None and (not _finite(interval) or interval <= 0):
        p.add("scene.output_interval", f"{interval!r}: must be a positive number of seconds")
    elif interval is not None and _finite(t_end) and interval > t_end:
        p.add("scene.output_interval", f"{interval!r}: must be at most t_end = {t_end!r} s")
    if "name" in head:
        _check_name(p, "scene.name", head["name"])
    if "description" in head and not isinstance(head["description"], str):
        p.add("scene.description", f"{head['description']!r}: must be a string")
    s = cls(str(head.get("name", "unnamed")), dimension=dim, gravity=gravity, t_end=t_end,
            description=str(head.get("description", "")), output_interval=interval)
    s.source = file
    ground = d.get("ground", {})
    if not isinstance(ground, dict):
        p.add("ground", "must be a table")
        ground = {}
    _check_keys(p, "ground", ground, required=(), optional=("points",))
    gpoints = ground.get("points") or {}
    if not isinstance(gpoints, dict):
        p.add("ground.points", f"{gpoints!r}: must be a table of name = [x, y(, z)]")
        gpoints = {}
    for name, pos in gpoints.items():
        if _check_vector(p, f"ground.points.{name}", pos, dim):
            s.ground_points[name] = list(pos)

    bad_tables: set[str] = set()

    def tables(key: str) -> list:
        v = d.get(key, [])
        if not isinstance(v, list) or not all(isinstance(x, dict) for x in v):
            if key not in bad_tables:
                p.add(key, f"must be an array of tables ([[{key}]])")
                bad_tables.add(key)
            return []
        return v

    for key in ("body", "joint", "spring", "torque", "force", "actuator", "motion"):
        for i, item in enumerate(tables(key)):
            if "name" in item:
                _check_name(p, f"{key}[{i}].name", item["name"])
            for ref in ("body", "body1", "body2", "reaction_body", "joint", "type", "kind"):
                if ref in item and not isinstance(item[ref], str):
                    p.add(f"{key}[{i}].{ref}", f"{item[ref]!r}: must be a string (a name)")
    for i, b in enumerate(tables("body")):
        path = f"body[{i}]"
        kind = b.get("kind", "rigid")
        if kind not in BODY_KINDS:
            if isinstance(kind, str):  # (not a string: reported above)
                p.add(f"{path}.kind", f"{kind!r}: must be one of {list(BODY_KINDS)}")
            kind = "rigid"
        if kind == "particle":
            for k in ("inertia", "angle", "orientation", "angular_velocity", "points"):
                if k in b:
                    p.add(f"{path}.{k}", f"a particle (body {b.get('name')!r}) has no {k}: it is a point mass "
                          f"with no orientation, and its only point is its centre ({CENTRE!r})")
            _check_keys(p, path, {k: v for k, v in b.items()
                                  if k not in ("inertia", "angle", "orientation", "angular_velocity", "points")},
                        required=("name", "mass", "position"), optional=("kind", "velocity", "exact"))
            s.bodies.append(Body(str(b.get("name", f"body{i}")), b.get("mass", 1.0), None,
                                 b.get("position", [0.0] * dim), 0.0, b.get("velocity", [0.0] * dim),
                                 [0.0] * 3 if dim == 3 else 0.0, {}, None, "particle", exact=b.get("exact", False)))
            continue
        pose_key = "orientation" if dim == 3 else "angle"
        points = b.get("points") or {}
        if not isinstance(points, dict):
            p.add(f"{path}.points", f"{points!r}: must be a table of name = [x, y(, z)]")
            points = {}
        _check_keys(p, path, b, required=("name", "mass", "inertia", "position"),
                    optional=(pose_key, "velocity", "angular_velocity", "points", "kind", "point_masses", "exact")
                    + (("angular_velocity_frame",) if dim == 3 else ()))
        pms = b.get("point_masses", [])
        if not isinstance(pms, list) or not all(isinstance(pm, dict) for pm in pms):
            p.add(f"{path}.point_masses", f"{pms!r}: must be a list of tables {{point = ..., mass = ...}}")
            pms = []
        for k, pm in enumerate(pms):
            _check_keys(p, f"{path}.point_masses[{k}]", pm, required=("point", "mass"), optional=())
        s.bodies.append(Body(str(b.get("name", f"body{i}")), b.get("mass", 1.0), b.get("inertia", 1.0),
                             b.get("position", [0.0] * dim), b.get("angle", 0.0),
                             b.get("velocity", [0.0] * dim),
                             b.get("angular_velocity", [0.0] * 3 if dim == 3 else 0.0),
                             dict(points),
                             b.get("orientation", [1.0, 0.0, 0.0, 0.0]) if dim == 3 else None,
                             point_masses=[dict(pm) for pm in pms],
                             angular_velocity_frame=b.get("angular_velocity_frame", "body"),
                             exact=b.get("exact", False)))
    for i, j in enumerate(tables("joint")):
        path = f"joint[{i}]"
        jtype = j.get("type")
        spec = JOINT_FIELDS[dim].get(jtype) if isinstance(jtype, str) else None
        if spec is None:
            if isinstance(jtype, str):  # (not a string, or missing: reported above)
                p.add(f"{path}.type", f"{jtype!r}: unknown joint type for a {dim}-D scene; "
                      f"allowed: {sorted(JOINT_FIELDS[dim])}")
            # an unknown type: check only the keys no joint type has (the fields of Joint)
            spec = {"required": (), "optional": JOINT_KEYS}
        _check_keys(p, path, j, required=("name", "type", "body1", "body2") + spec["required"],
                    optional=spec["optional"])
        s.joints.append(Joint(str(j.get("name", f"joint{i}")), str(jtype), str(j.get("body1", "")),
                              str(j.get("body2", "")),
                              **{k: j.get(k) for k in spec["required"] + spec["optional"]}))
    for i, sp in enumerate(tables("spring")):
        path = f"spring[{i}]"
        stiff = () if "law" in sp else ("stiffness",)  # a tension law replaces it
        _check_keys(p, path, sp, required=("name", "body1", "point1", "body2", "point2") + stiff,
                    optional=("damping", "free_length", "law") + (("stiffness",) if not stiff else ()))
        s.springs.append(Spring(str(sp.get("name", f"spring{i}")), str(sp.get("body1", "")), sp.get("point1"),
                                str(sp.get("body2", "")), sp.get("point2"), sp.get("stiffness", 0.0 if stiff else None),
                                sp.get("damping", 0.0), sp.get("free_length"), sp.get("law")))
    for i, t in enumerate(tables("torque")):
        path = f"torque[{i}]"
        _check_keys(p, path, t, required=("name", "body", "value"),
                    optional=("reaction_body", "reference") + (("axis",) if dim == 3 else ()))
        s.torques.append(Torque(str(t.get("name", f"torque{i}")), str(t.get("body", "")), t.get("value", 0.0),
                                t.get("reaction_body"), t.get("axis"), t.get("reference")))
    for i, f in enumerate(tables("force")):
        path = f"force[{i}]"
        _check_keys(p, path, f, required=("name", "body", "point", "value"), optional=())
        s.forces.append(Force(str(f.get("name", f"force{i}")), str(f.get("body", "")), f.get("point"),
                              f.get("value", [0.0] * dim)))
    for i, a in enumerate(tables("actuator")):
        path = f"actuator[{i}]"
        _check_keys(p, path, a, required=("name", "joint", "kind", "value"), optional=("reference",))
        s.actuators.append(Actuator(str(a.get("name", f"actuator{i}")), str(a.get("joint", "")),
                                    str(a.get("kind", "")), a.get("value", 0.0), a.get("reference")))
    for i, m in enumerate(tables("motion")):
        _check_keys(p, f"motion[{i}]", m, required=("name", "joint", "value"), optional=("coordinate", "reference"))
        s.motions.append(Motion(str(m.get("name", f"motion{i}")), str(m.get("joint", "")), m.get("value", 0.0),
                                m.get("coordinate"), m.get("reference")))
    validate(s, p)
    return s
