"""What a scene is made of: the element types (bodies, joints, springs, drives) and the tables of
what each joint type and body kind takes, shared by the scene model (scene.py), its reading
(reading.py) and validation (validation.py), the compilation (twinbody.model) and the Result."""
from __future__ import annotations

from dataclasses import KW_ONLY, dataclass, field
from typing import Any

from .. import _core

GROUND = "ground"
# (coordinates, velocities) of a body by (kind, dimension): the core's layout (model.hpp body_size;
# a compiled scene reads each body's offsets from its Model)
BODY_SIZES = {(k.split("/")[0], int(k.split("/")[1])): tuple(n) for k, n in _core.body_sizes.items()}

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


def _coordinate_tables():
    """The joint coordinates each joint type has, as the core's joint list declares them
    (_core.joint_info): slots into the coordinate block (slot 0, slot 1, their rates), in the type's
    order, and their CSV labels ("<name> [m]" for translations, "<name> [rad]" for rotations). A
    keyword names the same coordinates in both dimensions (the Result names types by keyword)."""
    slots: dict[str, tuple[int, ...]] = {}
    labels: dict[str, tuple[str, ...]] = {}
    for key, info in _core.joint_info.items():
        if info["motion"]:
            continue
        kw = key.rsplit("/", 1)[0]
        s = tuple(slot for _, slot in info["coordinates"])
        lab = tuple(f"{n} [{'m' if n.startswith('translation') else 'rad'}]" for n, _ in info["coordinates"])
        if slots.setdefault(kw, s) != s or labels.setdefault(kw, lab) != lab:
            raise AssertionError(f"joint type {kw!r} names other coordinates in 2-D and 3-D (joint_list.hpp)")
    return slots, labels


# which joint coordinates each joint type has: slots into (translation, rotation) of the coordinate
# block, and their CSV labels
JOINT_COORDINATES, COORDINATE_LABELS = _coordinate_tables()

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
    reference: Any = None     # a time law reported beside the torque, not applied (REFERENCE)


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
    reference: Any = None  # a time law reported beside the drive's force, not applied (REFERENCE)


@dataclass
class Motion:
    """A joint coordinate prescribed in time (a rheonomic constraint: the solver reports the force
    or torque it takes)."""
    name: str
    joint: str
    value: Any                    # the coordinate's law (m or rad); its rate and acceleration are derived
    coordinate: str | None = None  # "translation" or "rotation" (default: the joint's only one)
    reference: Any = None          # a time law reported beside the force the motion takes (REFERENCE)


# A drive's ``reference``: the force or torque the user expects it to produce, as a time law (e.g.
# the published force law that a servo replaces): never applied; the compare report draws it beside
# the drive's value on both paths and gives their differences from it (studies/comparison_report.py).
REFERENCE = "reference"


def inertia_matrix(J) -> list[list[float]]:
    """A spatial body's inertia as a 3x3 list (from [Ixx, Iyy, Izz] or a 3x3 matrix)."""
    if all(not isinstance(x, (list, tuple)) for x in J):
        return [[float(J[0]), 0.0, 0.0], [0.0, float(J[1]), 0.0], [0.0, 0.0, float(J[2])]]
    return [[float(x) for x in r] for r in J]
