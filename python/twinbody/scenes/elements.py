"""What a scene is made of: the element types (bodies, joints, springs, drives) and the tables of
what each joint type and body kind takes, shared by the scene model (scene.py), its reading
(reading.py) and validation (validation.py), the compilation (twinbody.model) and the Result."""
from __future__ import annotations

from dataclasses import KW_ONLY, dataclass, field
from typing import Any

GROUND = "ground"

# Joint keywords a scene may use per dimension, and the fields each takes besides name/body1/body2.
# Joints with an axis (spatial ones, the planar prismatic) take it in the world frame at t = 0
# (``axis``) or in body1's frame (``axis1``).
_AXIS = {"required": ("point1", "point2"), "optional": ("axis", "axis1")}
_DISTANCE = {"required": ("point1", "point2"), "optional": ("length",)}
JOINT_FIELDS: dict[int, dict[str, dict[str, tuple[str, ...]]]] = {
    2: {"revolute": {"required": ("point1", "point2"), "optional": ()}, "distance": _DISTANCE,
        "prismatic": _AXIS},
    3: {"revolute": _AXIS, "cylindrical": _AXIS, "prismatic": _AXIS,
        "spherical": {"required": ("point1", "point2"), "optional": ()},
        "fixed": {"required": ("point1", "point2"), "optional": ()}, "distance": _DISTANCE},
}
AXIS_JOINTS = {2: {"prismatic"}, 3: {"revolute", "cylindrical", "prismatic"}}
# The joint coordinates a [[motion]] may prescribe, per dimension and joint type (the first is the
# default when the motion names none)
MOTION_COORDINATES = {2: {"revolute": ("rotation",), "prismatic": ("translation",)},
                      3: {"revolute": ("rotation",), "cylindrical": ("translation", "rotation"),
                          "prismatic": ("translation",)}}
# which joint coordinates each joint type has: indices into (translation, rotation)
JOINT_COORDINATES = {"revolute": (1,), "cylindrical": (0, 1), "prismatic": (0,), "spherical": (), "fixed": (),
                     "distance": ()}
# Joint types that constrain only points, so that they may attach to particles (point masses
# without orientation). A planar revolute qualifies too: on a particle it is a point coincidence.
POINT_JOINTS = {2: {"revolute", "distance"}, 3: {"spherical", "distance"}}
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


def inertia_matrix(J) -> list[list[float]]:
    """A spatial body's inertia as a 3x3 list (from [Ixx, Iyy, Izz] or a 3x3 matrix)."""
    if all(not isinstance(x, (list, tuple)) for x in J):
        return [[float(J[0]), 0.0, 0.0], [0.0, float(J[1]), 0.0], [0.0, 0.0, float(J[2])]]
    return [[float(x) for x in r] for r in J]
