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
from typing import Any

from ..errors import SceneError
from .elements import CENTRE, GROUND, Actuator, Body, Force, Joint, Motion, Spring, Torque
from .reading import read_scene
from .toml import _dump_toml, _Problems
from .validation import check_laws, validate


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

    def add_torque(self, name: str, body: str, value, reaction_body: str | None = None, *, reference=None) -> Torque:
        """A torque on ``body`` (and its reaction on ``reaction_body``); ``reference``: a time law the
        compare report shows beside it (never applied)."""
        t = Torque(name, body, value, reaction_body, reference=reference)
        self.torques.append(t)
        return t

    def add_force(self, name: str, body: str, point, value) -> Force:
        f = Force(name, body, point, list(value))
        self.forces.append(f)
        return f

    def add_actuator(self, name: str, joint: str, kind: str, value, *, reference=None) -> Actuator:
        """A force along ("force") or torque about ("torque") a joint's axis; ``reference``: a time law
        the compare report shows beside it (never applied)."""
        a = Actuator(name, joint, kind, value, reference)
        self.actuators.append(a)
        return a

    def add_motion(self, name: str, joint: str, value, coordinate: str | None = None, *, reference=None) -> Motion:
        """Prescribe a joint's coordinate by a time law (m or rad from the joint's zero, as the
        Result's joint coordinates); ``coordinate`` "translation", "rotation" or "rotation2" where
        the joint has several (cylindrical, universal); ``reference``: a time law of the force or
        torque it should take, which the compare report shows beside it."""
        m = Motion(name, joint, value, coordinate, reference)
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
            d["actuator"] = [{k: v for k, v in vars(a).items() if v is not None} for a in self.actuators]
        if self.motions:
            d["motion"] = [{k: v for k, v in vars(m).items() if v is not None} for m in self.motions]
        return copy.deepcopy(d)

    @classmethod
    def from_dict(cls, d: dict, *, file: str | None = None, text: str | None = None) -> "Scene":
        """Build and validate a scene from the TOML layout; all problems are reported together
        (with ``text``, the TOML the dict came from, each with its line too)."""
        return read_scene(cls, d, file=file, text=text)

    def validate(self) -> "Scene":
        """Check the whole scene; raise one SceneError listing every problem."""
        validate(self, _Problems(self.source))
        return self

    def laws(self) -> list[tuple[str, Any]]:
        """(key path, law as written) of every drive law: the torques', the actuators', the motions', then each
        component of the forces' (those given as a list of ``dimension`` laws)."""
        out = [(f"torque[{i}].value", t.value) for i, t in enumerate(self.torques)]
        out += [(f"actuator[{i}].value", a.value) for i, a in enumerate(self.actuators)]
        out += [(f"motion[{i}].value", m.value) for i, m in enumerate(self.motions)]
        out += [(f"force[{i}].value[{k}]", law) for i, f in enumerate(self.forces)
                if isinstance(f.value, list) and len(f.value) == self.dimension for k, law in enumerate(f.value)]
        return out

    def references(self) -> list[tuple[str, Any]]:
        """(key path, law) of every drive's ``reference`` (elements.REFERENCE), by drive name order
        of the Result: torques, actuators, motions."""
        out = [(f"torque[{i}].reference", t.reference) for i, t in enumerate(self.torques)]
        out += [(f"actuator[{i}].reference", a.reference) for i, a in enumerate(self.actuators)]
        out += [(f"motion[{i}].reference", m.reference) for i, m in enumerate(self.motions)]
        return [(path, law) for path, law in out if law is not None]

    def check_laws(self, t0: float = 0.0, t_end: float | None = None) -> "Scene":
        """Every drive law finite over the run's interval [t0, t_end] (default: the scene's t_end),
        by :func:`twinbody.timelaw.first_nonfinite` (t0, t_end, both sides of every breakpoint and
        a grid of 1000 intervals); one SceneError naming each law that is not, by its key path."""
        return check_laws(self, t0, t_end)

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


# ---- files ---------------------------------------------------------------------------------------
