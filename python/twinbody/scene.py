"""The scene model: bodies, joints, springs and drives, described once for both solution paths.

A scene is built in Python (:class:`Scene` and its ``add_*`` methods) or read from a TOML file
(:func:`load_scene`); both give the same :class:`Scene`, and ``Scene.to_dict()`` is exactly the
TOML layout (docs/scene-format.md explains it key by key). Validation collects every problem in a
scene and raises one :class:`~twinbody.errors.SceneError` that lists them all, each with its key
path (``body[2].mass``), the value found and what is allowed.
"""
from __future__ import annotations

import copy
import hashlib
import math
import re
import tomllib
from dataclasses import KW_ONLY, dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from . import _core
from .errors import SceneError
from .statelaw import spring_names
from .timelaw import compile_law

GROUND = "ground"

# Joint types come from the core's one joint list (cpp/include/twinbody/joint_list.hpp): each
# type's header declares its scene keys, joint coordinates, actuator kinds and whether it constrains
# points only, and the core exports them (_core.joint_info, "keyword/dimension"); the tables below
# are read from it. Motion row types (motion-<coordinate>, joints/motion.hpp) are not scene keywords.
# Keys: point1, point2; axis (world frame at t = 0) or axis1 (body1's frame), the joint axis;
# axis2, a second direction perpendicular to it (world frame at t = 0); length (m).
JOINT_INFO: dict[int, dict[str, dict]] = {2: {}, 3: {}}
for _key, _info in _core.joint_info.items():
    if not _info["motion"]:
        JOINT_INFO[int(_key.rsplit("/", 1)[1])][_key.rsplit("/", 1)[0]] = _info
# the fields each joint type takes besides name/body1/body2
JOINT_FIELDS = {dim: {kw: {"required": i["required"], "optional": i["optional"]} for kw, i in t.items()}
                for dim, t in JOINT_INFO.items()}
AXIS_JOINTS = {dim: {kw for kw, i in t.items() if "axis" in i["optional"]} for dim, t in JOINT_INFO.items()}
# The joint coordinates a [[motion]] may prescribe, per dimension and joint type: those with a motion
# row type (the first is the default when the motion names none)
MOTION_COORDINATES = {dim: {kw: c for kw, i in t.items()
                            if (c := tuple(n for n, _ in i["coordinates"] if f"motion-{n}/{dim}" in _core.joint_info))}
                      for dim, t in JOINT_INFO.items()}
# Joint types that constrain only points, so that they may attach to particles (point masses
# without orientation). A planar revolute qualifies too: on a particle it is a point coincidence.
POINT_JOINTS = {dim: {kw for kw, i in t.items() if i["particles"]} for dim, t in JOINT_INFO.items()}
# the actuator kinds (force along the axis, torque about it) each joint type takes
ACTUATOR_KINDS = {dim: {kw: i["actuators"] for kw, i in t.items()} for dim, t in JOINT_INFO.items()}
_KEY_MEANING = {"point1": "a point of body1", "point2": "a point of body2",
                "axis": "the joint axis, world frame at t = 0", "axis1": "the joint axis in body1's frame",
                "axis2": "a unit vector perpendicular to the axis, world frame at t = 0",
                "length": "a length, m"}
JOINT_KEYS = tuple(_KEY_MEANING)  # every key some joint type takes
BODY_KINDS = ("rigid", "particle")
CENTRE = "centre"  # the implicit point at every body's centre of mass (a particle's only point)


@dataclass
class Body:
    name: str
    mass: float
    inertia: Any             # particles: None
    position: list
    angle: float = 0.0
    velocity: list = field(default_factory=lambda: [0.0, 0.0])
    angular_velocity: Any = 0.0      # planar: rad/s; spatial: [wx, wy, wz] in the body frame
    points: dict = field(default_factory=dict)
    orientation: list | None = None  # spatial: unit quaternion [e0, e1, e2, e3] (e0 scalar), body to world
    kind: str = "rigid"              # "rigid" or "particle" (a point mass: no inertia, no orientation)
    _: KW_ONLY                       # the options below by name only (they were added one by one)
    # point masses fixed to the body: [{"point": name or [x, y(, z)], "mass": kg}], merged into its
    # mass, centre of mass and inertia when the scene is compiled (model.composite_bodies)
    point_masses: list = field(default_factory=list)
    angular_velocity_frame: str = "body"  # spatial: "body" or "world", the frame angular_velocity is given in
    exact: bool = False              # its initial pose and velocity are right: assembly keeps them

    @property
    def is_particle(self) -> bool:
        return self.kind == "particle"


@dataclass
class Joint:
    name: str
    type: str
    body1: str
    body2: str
    point1: Any = None
    point2: Any = None
    axis: Any = None    # spatial: joint axis, world frame at t = 0
    axis1: Any = None   # spatial: joint axis in body1's frame (instead of axis)
    axis2: Any = None   # a second axis, perpendicular to the first, world frame at t = 0 (universal)
    length: Any = None  # distance joint: rod length, m (default: the initial distance)


@dataclass
class Spring:
    name: str
    body1: str
    point1: Any
    body2: str
    point2: Any
    stiffness: float | None = None  # N/m; with a law, a constant it may read (default 0)
    damping: float = 0.0
    free_length: float | None = None
    law: Any = None  # tension law of d, v, t and the state (replaces stiffness (L - L0) + damping dL/dt)


@dataclass
class Torque:
    name: str
    body: str
    value: Any
    reaction_body: str | None = None
    axis: list | None = None  # spatial: world axis of the torque (default z)


@dataclass
class Force:
    name: str
    body: str
    point: Any
    value: list


@dataclass
class Actuator:
    name: str
    joint: str
    kind: str   # "force" along or "torque" about the joint axis
    value: Any


@dataclass
class Motion:
    """A joint coordinate prescribed in time (a rheonomic constraint: the solver reports the force
    or torque it takes)."""
    name: str
    joint: str
    value: Any                    # the coordinate's law (m or rad); its rate and acceleration are derived
    coordinate: str | None = None  # "translation" or "rotation" (default: the joint's only one)


class _Problems:
    """Collects validation problems; raises them together. With ``lines`` (key path -> line of a
    TOML file, :func:`key_lines`) each problem in the message also names its line."""

    def __init__(self, file: str | None, lines: dict[str, int] | None = None):
        self.file = file
        self.lines = lines or {}
        self.items: list[str] = []
        self.paths: list[str] = []

    def add(self, path: str, message: str) -> None:
        self.items.append(f"{path}: {message}")
        self.paths.append(path)

    def line(self, path: str) -> int | None:
        """The line of ``path`` or of its nearest enclosing key that the file has."""
        while path:
            if path in self.lines:
                return self.lines[path]
            cut = max(path.rfind("."), path.rfind("["))
            path = path[:cut] if cut > 0 else ""
        return None

    def raise_if_any(self) -> None:
        if self.items:
            head = f"{len(self.items)} problem(s) in scene" + (f" {self.file}" if self.file else "")
            shown, lines = [], []
            for path, item in zip(self.paths, self.items):
                ln = self.line(path)
                lines.append(ln)
                shown.append(item if ln is None else f"{path} (line {ln}){item[len(path):]}")
            err = SceneError(head + ":\n  - " + "\n  - ".join(shown), file=None)
            err.problems = list(self.items)
            err.paths = list(self.paths)
            err.lines = lines
            err.file = self.file
            raise err


_HEADER = re.compile(r"^\s*(\[\[?)\s*([A-Za-z0-9_.\-]+)\s*\]\]?")
_KEYLINE = re.compile(r'^\s*([A-Za-z0-9_\-]+|"[^"]*")\s*=')


def key_lines(text: str) -> dict[str, int]:
    """Key paths of a TOML text (``body[2].mass``, ``ground.points.A``) -> their line (1-based), by
    a light scan of the headers and ``key =`` lines (tomllib gives no positions)."""
    out: dict[str, int] = {}
    counts: dict[str, int] = {}
    table = ""
    depth = 0  # open brackets of a multi-line value
    for no, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0] if '"' not in raw else raw
        if depth > 0:
            depth += line.count("[") - line.count("]")
            continue
        m = _HEADER.match(line)
        if m:
            name = m.group(2)
            if m.group(1) == "[[":
                counts[name] = counts.get(name, -1) + 1
                table = f"{name}[{counts[name]}]"
            else:
                head, _, rest = name.partition(".")
                table = f"{head}[{counts[head]}].{rest}" if head in counts and rest else name
            out.setdefault(table, no)
            continue
        k = _KEYLINE.match(line)
        if k:
            key = k.group(1).strip('"')
            out.setdefault(f"{table}.{key}" if table else key, no)
            value = line[k.end():]
            depth = max(0, value.count("[") - value.count("]"))
    return out


def _finite(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


class Scene:
    """A multibody scene. Build it with the ``add_*`` methods or load it with :func:`load_scene`."""

    def __init__(self, name: str, *, dimension: int = 2, gravity=None, t_end: float = 1.0,
                 description: str = "", output_interval: float | None = None):
        self.name = name
        self.description = description
        self.dimension = dimension
        self.t_end = t_end
        self.gravity = list(gravity) if gravity is not None else [0.0] * dimension
        self.output_interval = output_interval
        self.ground_points: dict[str, list] = {}
        self.bodies: list[Body] = []
        self.joints: list[Joint] = []
        self.springs: list[Spring] = []
        self.torques: list[Torque] = []
        self.forces: list[Force] = []
        self.actuators: list[Actuator] = []
        self.motions: list[Motion] = []
        self.source: str | None = None  # file the scene was read from, if any
        self.joint_space = None  # a model imported from URDF/MJCF: its joints (twinbody.importers.tree.JointSpace)

    # ---- builder -------------------------------------------------------------------------------
    def add_ground_point(self, name: str, position) -> "Scene":
        self.ground_points[name] = list(position)
        return self

    def add_body(self, name: str, *, mass: float, inertia, position, angle: float = 0.0,
                 velocity=None, angular_velocity=None, points: dict | None = None,
                 orientation=None, point_masses=None, angular_velocity_frame: str = "body", exact: bool = False) -> Body:
        """A rigid body (planar: ``angle``; spatial: ``orientation``, a unit quaternion). ``exact``:
        its initial pose and velocity are right, and assembling the initial state keeps them."""
        spatial = self.dimension == 3
        if angular_velocity is None:
            angular_velocity = [0.0, 0.0, 0.0] if spatial else 0.0
        b = Body(name, mass, inertia, list(position), angle,
                 list(velocity) if velocity is not None else [0.0] * self.dimension,
                 list(angular_velocity) if spatial else angular_velocity,
                 {k: list(v) for k, v in (points or {}).items()},
                 (list(orientation) if orientation is not None else [1.0, 0.0, 0.0, 0.0]) if spatial else None,
                 point_masses=[dict(pm) for pm in (point_masses or [])], angular_velocity_frame=angular_velocity_frame,
                 exact=exact)
        self.bodies.append(b)
        return b

    def add_particle(self, name: str, *, mass: float, position, velocity=None, exact: bool = False) -> Body:
        """A point mass: ``dimension`` coordinates, no inertia and no orientation. Its only point
        is its centre (``"centre"`` or zero coordinates)."""
        b = Body(name, mass, None, list(position), 0.0,
                 list(velocity) if velocity is not None else [0.0] * self.dimension,
                 [0.0, 0.0, 0.0] if self.dimension == 3 else 0.0, {}, None, "particle", exact=exact)
        self.bodies.append(b)
        return b

    def add_distance(self, name: str, body1: str, point1, body2: str, point2, *, length: float | None = None) -> Joint:
        """A massless rigid rod between two points (default length: their initial distance)."""
        return self.add_joint(name, "distance", body1, body2, point1=point1, point2=point2, length=length)

    def add_joint(self, name: str, type: str, body1: str, body2: str, **fields) -> Joint:
        j = Joint(name, type, body1, body2, **fields)
        self.joints.append(j)
        return j

    def add_revolute(self, name: str, body1: str, point1, body2: str, point2) -> Joint:
        return self.add_joint(name, "revolute", body1, body2, point1=point1, point2=point2)

    def add_spring(self, name: str, body1: str, point1, body2: str, point2, *, stiffness: float | None = None,
                   damping: float = 0.0, free_length: float | None = None, law=None) -> Spring:
        s = Spring(name, body1, point1, body2, point2, stiffness, damping, free_length, law)
        self.springs.append(s)
        return s

    def add_torque(self, name: str, body: str, value, reaction_body: str | None = None) -> Torque:
        t = Torque(name, body, value, reaction_body)
        self.torques.append(t)
        return t

    def add_force(self, name: str, body: str, point, value) -> Force:
        f = Force(name, body, point, list(value))
        self.forces.append(f)
        return f

    def add_actuator(self, name: str, joint: str, kind: str, value) -> Actuator:
        a = Actuator(name, joint, kind, value)
        self.actuators.append(a)
        return a

    def add_motion(self, name: str, joint: str, value, coordinate: str | None = None) -> Motion:
        """Prescribe a joint's coordinate by a time law (m or rad from the joint's zero, as the
        Result's joint coordinates); ``coordinate`` "translation" or "rotation" where the joint has
        both (cylindrical)."""
        m = Motion(name, joint, value, coordinate)
        self.motions.append(m)
        return m

    def add_prismatic(self, name: str, body1: str, point1, body2: str, point2, *, axis=None, axis1=None) -> Joint:
        """A prismatic (translational) joint: point2 slides along the line through point1 with
        direction ``axis`` (world frame at t = 0) or ``axis1`` (body1's frame); no relative rotation."""
        return self.add_joint(name, "prismatic", body1, body2, point1=point1, point2=point2, axis=axis, axis1=axis1)

    # ---- look-ups ------------------------------------------------------------------------------
    def body(self, name: str) -> Body:
        """The (first) body of that name; a SceneError naming the bodies there are if none."""
        i = self._find(name)
        if i < 0:
            names = [b.name for b in self.bodies]
            shown = names if len(names) <= 20 else names[:20] + [f"... ({len(names)} bodies)"]
            raise SceneError(f"no body named {name!r}; bodies: {shown}")
        return self.bodies[i]

    def body_index(self, name: str) -> int:
        if name == GROUND:
            return -1
        if self._find(name) < 0:
            self.body(name)  # raises
        return self._find(name)

    def _find(self, name: str) -> int:
        """Index of the first body named ``name`` (-1: none), through a name index that is rebuilt
        when the bodies changed under it (look-ups stay O(1) on scenes of 10,000 bodies)."""
        n, index = self.__dict__.get("_names", (-1, {}))
        i = index.get(name, -1)
        if n == len(self.bodies) and 0 <= i < n and self.bodies[i].name == name:
            return i
        index = {}
        for k, b in enumerate(self.bodies):
            index.setdefault(b.name, k)
        self._names = (len(self.bodies), index)
        return index.get(name, -1)

    def point(self, body: str, point) -> list:
        """A body-frame point (ground: world frame), by name or as coordinates. Every body has the
        implicit point ``"centre"`` (its centre of mass) unless it names a point so itself; a
        particle has no other point."""
        if isinstance(point, str):
            if body != GROUND and point == CENTRE and point not in self.body(body).points:
                return [0.0] * self.dimension
            table = self.ground_points if body == GROUND else self.body(body).points
            if point not in table:
                raise SceneError(f"body {body!r} has no point {point!r}; points: {sorted(table)}")
            return list(table[point])
        if body != GROUND and self.body(body).is_particle and any(float(x) != 0.0 for x in point):
            raise SceneError(f"{point!r}: particle {body!r} has no extent: its only point is its centre "
                             f"({CENTRE!r} or {[0.0] * self.dimension})")
        return list(point)

    # ---- dict / TOML round trip ------------------------------------------------------------------
    def to_dict(self) -> dict:
        scene = {"name": self.name, "description": self.description, "dimension": self.dimension,
                 "t_end": self.t_end, "gravity": list(self.gravity)}
        if self.output_interval is not None:
            scene["output_interval"] = self.output_interval
        d: dict[str, Any] = {"scene": scene}
        if self.ground_points:
            d["ground"] = {"points": copy.deepcopy(self.ground_points)}
        d["body"] = []
        for b in self.bodies:
            exact = {"exact": True} if b.exact else {}  # written only when set (scene hashes stay)
            if b.is_particle:
                d["body"].append({"name": b.name, "kind": "particle", "mass": b.mass, "position": b.position,
                                  "velocity": b.velocity, **exact})
                continue
            pose = {"orientation": b.orientation} if self.dimension == 3 else {"angle": b.angle}
            d["body"].append({"name": b.name, "mass": b.mass, "inertia": b.inertia, "position": b.position,
                              **pose, "velocity": b.velocity,
                              "angular_velocity": b.angular_velocity, **exact, "points": copy.deepcopy(b.points)})
            if b.angular_velocity_frame != "body":
                d["body"][-1]["angular_velocity_frame"] = b.angular_velocity_frame
            if b.point_masses:
                d["body"][-1]["point_masses"] = copy.deepcopy(b.point_masses)
        if self.joints:
            d["joint"] = [{k: v for k, v in vars(j).items() if v is not None} for j in self.joints]
        if self.springs:
            d["spring"] = [{k: v for k, v in vars(s).items() if v is not None} for s in self.springs]
        if self.torques:
            d["torque"] = [{k: v for k, v in vars(t).items() if v is not None} for t in self.torques]
        if self.forces:
            d["force"] = [dict(vars(f)) for f in self.forces]
        if self.actuators:
            d["actuator"] = [dict(vars(a)) for a in self.actuators]
        if self.motions:
            d["motion"] = [{k: v for k, v in vars(m).items() if v is not None} for m in self.motions]
        return copy.deepcopy(d)

    @classmethod
    def from_dict(cls, d: dict, *, file: str | None = None, text: str | None = None) -> "Scene":
        """Build and validate a scene from the TOML layout; all problems are reported together
        (with ``text``, the TOML the dict came from, each with its line too)."""
        if isinstance(d, dict) and "model" in d:  # a URDF/MJCF model with additions (docs/models.md)
            from .importers import scene_from_toml

            return scene_from_toml(d, file=file, text=text)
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
                        optional=("reaction_body",) + (("axis",) if dim == 3 else ()))
            s.torques.append(Torque(str(t.get("name", f"torque{i}")), str(t.get("body", "")), t.get("value", 0.0),
                                    t.get("reaction_body"), t.get("axis")))
        for i, f in enumerate(tables("force")):
            path = f"force[{i}]"
            _check_keys(p, path, f, required=("name", "body", "point", "value"), optional=())
            s.forces.append(Force(str(f.get("name", f"force{i}")), str(f.get("body", "")), f.get("point"),
                                  f.get("value", [0.0] * dim)))
        for i, a in enumerate(tables("actuator")):
            path = f"actuator[{i}]"
            _check_keys(p, path, a, required=("name", "joint", "kind", "value"), optional=())
            s.actuators.append(Actuator(str(a.get("name", f"actuator{i}")), str(a.get("joint", "")),
                                        str(a.get("kind", "")), a.get("value", 0.0)))
        for i, m in enumerate(tables("motion")):
            _check_keys(p, f"motion[{i}]", m, required=("name", "joint", "value"), optional=("coordinate",))
            s.motions.append(Motion(str(m.get("name", f"motion{i}")), str(m.get("joint", "")), m.get("value", 0.0),
                                    m.get("coordinate")))
        s._validate(p)
        return s

    def validate(self) -> "Scene":
        """Check the whole scene; raise one SceneError listing every problem."""
        self._validate(_Problems(self.source))
        return self

    def _validate(self, p: _Problems) -> None:
        dim = self.dimension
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
        if not self.bodies:
            p.add("body", "the scene has no bodies: it needs at least one [[body]] (a rigid body or a particle) to move")
        for i, b in enumerate(self.bodies):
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
                table = self.ground_points if body == GROUND else bodies[body].points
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

        for i, b in enumerate(self.bodies):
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

        for i, j in enumerate(self.joints):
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
        for i, s in enumerate(self.springs):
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
                _check_law(p, f"{path}.law", s.law, self, names=spring_names(s.stiffness, s.damping))
            if not _finite(s.damping) or s.damping < 0:
                p.add(f"{path}.damping", f"{s.damping!r}: must be a number >= 0 N s/m")
            if s.free_length is not None and (not _finite(s.free_length) or s.free_length < 0):
                p.add(f"{path}.free_length", f"{s.free_length!r}: must be a number >= 0 m (omit it to use the "
                      "initial length)")
        for i, t in enumerate(self.torques):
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
        joints = {j.name: j for j in self.joints}
        for i, a in enumerate(self.actuators):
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
        for i, mo in enumerate(self.motions):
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
        for i, f in enumerate(self.forces):
            path = f"force[{i}]"
            unique("drive", path, f.name)
            if ref_body(f"{path}.body", f.body) and f.body != GROUND:
                ref_point(f"{path}.point", f.body, f.point)
            if not isinstance(f.value, list) or len(f.value) != dim:
                p.add(f"{path}.value", f"{f.value!r}: must be a list of {dim} time laws (world components)")
        for path, law in self.laws():
            _check_law(p, path, law, self)
        for path, name, first in repeated:
            missing = sorted({n for _, n in unresolved})
            also = (f"; the scene refers to {', '.join(map(repr, missing))} ({', '.join(q for q, _ in unresolved)}), "
                    f"which no body is named: was {path} meant to be {missing[0]!r}?") if missing else ""
            p.add(f"{path}.name", f"duplicate body name {name!r} (also {first}){also}")
        p.raise_if_any()

    def laws(self) -> list[tuple[str, Any]]:
        """(key path, law as written) of every drive law: the torques', the actuators', the motions', then each
        component of the forces' (those given as a list of ``dimension`` laws)."""
        out = [(f"torque[{i}].value", t.value) for i, t in enumerate(self.torques)]
        out += [(f"actuator[{i}].value", a.value) for i, a in enumerate(self.actuators)]
        out += [(f"motion[{i}].value", m.value) for i, m in enumerate(self.motions)]
        out += [(f"force[{i}].value[{k}]", law) for i, f in enumerate(self.forces)
                if isinstance(f.value, list) and len(f.value) == self.dimension for k, law in enumerate(f.value)]
        return out

    def check_laws(self, t0: float = 0.0, t_end: float | None = None) -> "Scene":
        """Every drive law finite over the run's interval [t0, t_end] (default: the scene's t_end),
        by :func:`twinbody.timelaw.first_nonfinite` (t0, t_end, both sides of every breakpoint and
        a grid of 1000 intervals); one SceneError naming each law that is not, by its key path."""
        from .timelaw import LAW_GRID, derivative, first_nonfinite

        t1 = float(self.t_end if t_end is None else t_end)
        p = _Problems(self.source)
        checked = [(path, law, None) for path, law in self.laws()]
        for i, mo in enumerate(self.motions):  # a motion's rate and acceleration enter the run too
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
        return self

    # ---- identity --------------------------------------------------------------------------------
    def to_toml(self) -> str:
        return _dump_toml(self.to_dict())

    def content_hash(self) -> str:
        return hashlib.sha256(self.to_toml().encode()).hexdigest()[:16]

    def copy(self) -> "Scene":
        return copy.deepcopy(self)

    def __repr__(self) -> str:
        return (f"Scene({self.name!r}: {len(self.bodies)} bodies, {len(self.joints)} joints, "
                f"{len(self.springs)} springs, "
                f"{len(self.torques) + len(self.forces) + len(self.actuators) + len(self.motions)} drives)")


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


def inertia_matrix(J) -> list[list[float]]:
    """A spatial body's inertia as a 3x3 list (from [Ixx, Iyy, Izz] or a 3x3 matrix)."""
    if all(not isinstance(x, (list, tuple)) for x in J):
        return [[float(J[0]), 0.0, 0.0], [0.0, float(J[1]), 0.0], [0.0, 0.0, float(J[2])]]
    return [[float(x) for x in r] for r in J]


def _short(law: Any, limit: int = 60) -> str:
    """A law as written, for messages: its repr, cut to ``limit`` characters."""
    text = repr(law)
    return text if len(text) <= limit else text[:limit - 5] + " ...'"


def _check_motion_law(p: _Problems, path: str, mo: "Motion") -> None:
    """A motion's law has a rate and an acceleration (timelaw.derivative), and its value and rate are
    continuous at every segment boundary (a jump in either would need an impulse)."""
    from .timelaw import derivative, run_program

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


def _check_law(p: _Problems, path: str, law: Any, scene: "Scene | None" = None, names: dict | None = None) -> None:
    """The law compiles; with ``scene``, it may read the state, and every joint or body it names exists;
    ``names``: its element's own (statelaw.spring_names)."""
    from .statelaw import OWN_PROBES, resolve

    try:
        c = compile_law(law, path=path, state=scene is not None, names=names)
        for ref in c.refs:
            if ref not in OWN_PROBES:
                resolve(ref, scene, path=path)
    except SceneError as e:
        p.add(path, str(e).split(": ", 1)[-1] if str(e).startswith(path) else str(e))


# ---- files ---------------------------------------------------------------------------------------

def builtin_scenes() -> dict[str, str]:
    """Built-in scene names and their descriptions (``chain-N`` stands for every N >= 1)."""
    out = {}
    for f in sorted(resources.files("twinbody.scenes").iterdir(), key=lambda f: f.name):
        if f.name.endswith(".toml"):
            d = tomllib.loads(f.read_text())
            out[f.name[:-5]] = d.get("scene", {}).get("description", "")
    out["chain-N"] = "planar chain of N rods pinned at the origin, released horizontal (any N >= 1, e.g. chain-100)"
    return out


def load_scene(name_or_path: str | Path) -> Scene:
    """A built-in scene by name (``twinbody scenes`` lists them; ``chain-N`` for any N >= 1 is
    built by :func:`twinbody.scenes.builders.chain_scene`), a scene file by path, or a URDF
    (``.urdf``) or MJCF (``.xml``, ``.mjcf``) model (:func:`twinbody.importers.load_model`)."""
    if isinstance(name_or_path, Scene):
        return name_or_path
    from . import importers

    if Path(name_or_path).suffix.lower() in importers.SUFFIXES:
        return importers.load_model(name_or_path)
    from .scenes import builders

    m = builders.CHAIN_NAME.match(str(name_or_path))
    if m and not Path(name_or_path).exists():
        return builders.chain_scene(int(m.group(1)))
    text = None
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists():
        if not path.exists():
            raise SceneError(f"scene file not found: {path}")
        if path.is_dir():
            raise SceneError(f"{path} is a folder, not a scene file: give a .toml file (or a built-in scene name)")
        file = str(path)
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError as e:
            raise SceneError(f"not a text file in UTF-8 (byte {e.object[e.start:e.start + 1]!r} at offset {e.start}): a "
                             "scene file is TOML text; save it as UTF-8", file=file) from None
        except OSError as e:
            raise SceneError(f"cannot read the file: {e.strerror or e}", file=file) from None
    else:
        res = resources.files("twinbody.scenes") / f"{name_or_path}.toml"
        if not res.is_file():
            raise SceneError(f"unknown scene {str(name_or_path)!r}: not a file and not a built-in scene; "
                             f"built-in: {sorted(builtin_scenes())}")
        file = f"<built-in {name_or_path}>"
        text = res.read_text()
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SceneError(f"not valid TOML: {e}", file=file) from None
    return Scene.from_dict(d, file=file, text=text)


def _toml_value(v: Any) -> str:
    if hasattr(v, "tolist") and not isinstance(v, (str, bytes)):  # numpy scalars and arrays as Python values
        v = v.tolist()
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return repr(int(v))
    if isinstance(v, float):
        v = float(v)
        return repr(v) if math.isfinite(v) else ("nan" if v != v else ("inf" if v > 0 else "-inf"))
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_key(k)} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def _key(k: str) -> str:
    return k if k.replace("_", "").replace("-", "").isalnum() else _toml_value(k)


def _dump_toml(d: dict) -> str:
    lines = []
    for section, body in d.items():
        if isinstance(body, dict):
            subtables = {k: v for k, v in body.items() if isinstance(v, dict)}
            lines.append(f"[{section}]")
            lines += [f"{_key(k)} = {_toml_value(v)}" for k, v in body.items() if k not in subtables]
            for k, v in subtables.items():
                lines.append(f"[{section}.{k}]")
                lines += [f"{_key(kk)} = {_toml_value(vv)}" for kk, vv in v.items()]
            lines.append("")
        else:
            for item in body:
                lines.append(f"[[{section}]]")
                subtables = {k: v for k, v in item.items() if k == "points"}
                lines += [f"{_key(k)} = {_toml_value(v)}" for k, v in item.items() if k not in subtables]
                for k, v in subtables.items():
                    lines.append(f"[{section}.{k}]")
                    lines += [f"{_key(kk)} = {_toml_value(vv)}" for kk, vv in v.items()]
                lines.append("")
    return "\n".join(lines)
