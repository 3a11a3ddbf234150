"""From a kinematic tree (what URDF and MJCF describe) to a twinbody Scene, and back to joint space.

Both importers read their file into a :class:`Tree`: links with mass, centre of mass and inertia
in the link frame; joints with the child's pose in the parent frame at the joint's zero, an axis
and an anchor in the child frame. :func:`build_scene` then

* merges links joined by fixed joints into one rigid body (composite mass, centre of mass, and
  inertia by the parallel-axis rule: I = sum(R_i I_i R_i^T + m_i (|d_i|^2 1 - d_i d_i^T)), d_i the
  link's centre of mass from the composite one); a fixed base merges into the ground;
* gives every body a frame parallel to the root link's frame in the zero configuration (origin
  at its centre of mass). With all bodies parallel at the zero, every revolute joint's twinbody
  rotation (from body1's reference axis to body2's, docs/scene-format.md) is zero there, so that
  ``res.joint(name).coordinates`` are the file's joint coordinates;
* places the bodies and sets their velocities from joint positions and rates (forward
  kinematics): :meth:`JointSpace.set_state`.

Joint coordinates in the file's convention (``positions`` / ``rates``, by joint name):
revolute/continuous/hinge and prismatic/slide 1 number; cylindrical (MJCF slide + hinge on one
axis) [translation, rotation]; spherical (ball) a unit quaternion [w, x, y, z] of the child in
the parent's joint frame, rates its angular velocity in the child frame; free (URDF floating, MJCF
free, ``base = "free"``'s ``root_joint``) [x, y, z, w, x, y, z], the child link frame's position
and orientation in the parent frame, rates [vx, vy, vz, wx, wy, wz]: the link origin's velocity in
the parent frame and the angular velocity in the child frame (MuJoCo's free-joint convention).
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from ..errors import ModelImportWarning, SceneError
from ..scenes.elements import GROUND
from ..scenes.scene import Scene
from ..scenes.toml import _Problems

MOVING = {"revolute", "prismatic", "cylindrical", "spherical"}
ROOT_JOINT = "root_joint"  # the free joint of base = "free" (Pinocchio's name for it)
NQ = {"revolute": 1, "prismatic": 1, "cylindrical": 2, "spherical": 4, "free": 7, "fixed": 0}
NV = {"revolute": 1, "prismatic": 1, "cylindrical": 2, "spherical": 3, "free": 6, "fixed": 0}


@dataclass
class Link:
    name: str
    mass: float = 0.0
    com: np.ndarray = field(default_factory=lambda: np.zeros(3))        # link frame, m
    inertia: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))  # about com, link frame, kg m^2
    line: int | None = None


@dataclass
class TreeJoint:
    name: str
    type: str            # revolute, prismatic, cylindrical, spherical, free, fixed
    parent: str
    child: str
    R: np.ndarray        # child link frame in the parent link frame at the joint's zero
    p: np.ndarray
    axis: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))  # unit, child frame
    anchor: np.ndarray = field(default_factory=lambda: np.zeros(3))            # child frame
    line: int | None = None
    # the file's [translation, rotation] at the joint's zero (MJCF's qpos0 of hinges and slides)
    offset: list = field(default_factory=lambda: [0.0, 0.0])


@dataclass
class Actuator:
    name: str
    joint: str
    gear: float  # force or torque per unit of control


@dataclass
class Tree:
    name: str
    file: str
    kind: str                              # "URDF" or "MJCF"
    links: dict[str, Link]
    joints: list[TreeJoint]
    gravity: list[float]
    ignored: dict[str, list[str]] = field(default_factory=dict)  # what -> names (one warning)
    actuators: list[Actuator] = field(default_factory=list)
    positions: dict[str, list[float]] = field(default_factory=dict)  # the file's own initial state
    t_end: float = 1.0
    # closing joints (MJCF equality constraints): (name, type, link1, point in link1, link2, point in link2)
    loops: list = field(default_factory=list)


def where(kind: str, name: str, line: int | None) -> str:
    return f"<{kind} name={name!r}>" + (f" (line {line})" if line else "")


# ---- rotations ------------------------------------------------------------------------------------

def rpy_matrix(rpy) -> np.ndarray:
    """URDF's fixed-axis roll, pitch, yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def quat_matrix(e) -> np.ndarray:
    w, x, y, z = np.asarray(e, float) / np.linalg.norm(e)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def matrix_quat(R: np.ndarray) -> list[float]:
    """Unit quaternion [w, x, y, z] (w >= 0) of a rotation matrix (Shepperd's method)."""
    t = np.trace(R)
    k = int(np.argmax([t, R[0, 0], R[1, 1], R[2, 2]]))
    if k == 0:
        s = 2.0 * math.sqrt(1.0 + t)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    elif k == 1:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s]
    elif k == 2:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s]
    q = np.array(q)
    q = q / np.linalg.norm(q)
    return [float(x) for x in (q if q[0] >= 0 else -q)]


def axis_angle(a: np.ndarray, angle: float) -> np.ndarray:
    a = np.asarray(a, float)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


# ---- the tree's structure -------------------------------------------------------------------------

def check_structure(tree: Tree, p: _Problems) -> str | None:
    """Every joint names existing links, every link has at most one parent, one root, no loop.
    Returns the root link (None if the problems leave none)."""
    parent_of: dict[str, TreeJoint] = {}
    for j in tree.joints:
        path = f"joint {j.name!r}"
        for role in ("parent", "child"):
            name = getattr(j, role)
            if name not in tree.links:
                p.add(path, f"<{role} link={name!r}>: no such link; links: {sorted(tree.links)[:20]}")
        if j.child in parent_of:
            other = parent_of[j.child]
            p.add(path, f"link {j.child!r} is already the child of joint {other.name!r}"
                  + (f" (line {other.line})" if other.line else "")
                  + f": a {tree.kind} model is a tree; close a loop with a [[joint]] in a TOML scene that "
                    "includes the model (docs/models.md)")
        elif j.child in tree.links:
            parent_of[j.child] = j
        if j.parent == j.child:
            p.add(path, f"joins link {j.child!r} to itself")
    roots = [n for n in tree.links if n not in parent_of]
    if len(roots) > 1:
        p.add(f"link {roots[1]!r}", f"the model has {len(roots)} root links ({roots[:6]}): every link but one "
              "must be the child of a joint")
    reached, todo = set(roots[:1]), list(roots[:1])
    children: dict[str, list[TreeJoint]] = {}
    for j in tree.joints:
        children.setdefault(j.parent, []).append(j)
    while todo:
        for j in children.get(todo.pop(), []):
            if j.child not in reached and parent_of.get(j.child) is j:
                reached.add(j.child)
                todo.append(j.child)
    loop = [j for j in tree.joints if j.child in tree.links and j.child not in reached and parent_of.get(j.child) is j]
    if loop:
        names = [j.name for j in loop]
        p.add(f"joint {loop[0].name!r}", f"joints {names[:8]} form a kinematic loop (no path from the root link "
              f"{roots[0] if roots else None!r} reaches them): a {tree.kind} model is a tree; close loops with a "
              "[[joint]] in a TOML scene that includes the model")
    return roots[0] if len(roots) == 1 and not loop else None


def lines_of(tree: Tree) -> dict[str, int]:
    out = {f"link {n!r}": ln.line for n, ln in tree.links.items() if ln.line}
    out.update({f"joint {j.name!r}": j.line for j in tree.joints if j.line})
    return out


# ---- the builder ----------------------------------------------------------------------------------

@dataclass
class _Group:
    root: str                 # the link nearest the tree's root: the body's name
    links: list[str]
    mass: float = 0.0
    com: np.ndarray = field(default_factory=lambda: np.zeros(3))       # reference frame
    inertia: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))
    ground: bool = False


class JointSpace:
    """An imported model's joints and links, attached to its Scene as ``scene.joint_space``.

    ``joints``: the file's joints by name -> (type, the scene joint that models it or None for a
    merged fixed joint or a free body's joint, the child body); ``links``: link -> (body, R, t),
    the body (or "ground") the link belongs to and the map from link-frame coordinates to body
    coordinates, x_body = R x_link + t. ``positions`` / ``rates``: the current initial state.
    """

    def __init__(self, tree: Tree, root: str, groups: dict[str, _Group], group_of: dict[str, str],
                 zero: dict[str, tuple[np.ndarray, np.ndarray]], scene_joints: dict[str, str], base: str):
        self.tree = tree
        self.file = tree.file
        self.root = root
        self.base = base
        self._groups = groups
        self._group_of = group_of
        self._zero = zero
        self.joints: dict[str, tuple[str, str | None, str]] = {}
        for j in self._tree_joints():
            g = groups.get(group_of[j.child])  # None: a massless leaf, dropped
            self.joints[j.name] = (j.type, scene_joints.get(j.name), None if g is None else GROUND if g.ground else g.root)
        self.links: dict[str, tuple[str, np.ndarray, np.ndarray]] = {}
        for name in tree.links:
            g = groups.get(group_of[name])
            if g is None:
                continue
            R0, p0 = zero[name]
            self.links[name] = (GROUND if g.ground else g.root, R0, p0 - g.com)
        self.positions: dict[str, list[float]] = {}
        self.rates: dict[str, list[float]] = {}

    def _tree_joints(self) -> list[TreeJoint]:
        js = list(self.tree.joints)
        if self.base == "free":
            js.insert(0, TreeJoint(ROOT_JOINT, "free", GROUND, self.root, np.eye(3), np.zeros(3)))
        return js

    def link_point(self, link: str, x) -> tuple[str, list[float]]:
        """(body, point in the body frame) of a point given in a link's frame."""
        body, R, t = self.links[link]
        return body, [float(v) for v in R @ np.asarray(x, float) + t]

    def link_vector(self, link: str, u) -> tuple[str, list[float]]:
        body, R, _ = self.links[link]
        return body, [float(v) for v in R @ np.asarray(u, float)]

    # ---- state -------------------------------------------------------------------------------------
    def _check_state(self, positions: dict, rates: dict, p: _Problems) -> None:
        for what, table, count in (("positions", positions, NQ), ("rates", rates, NV)):
            if not isinstance(table, dict):
                p.add(what, f"{table!r}: must be a table of joint name = value")
                continue
            for name, val in table.items():
                if name not in self.joints:
                    p.add(f"{what}.{name}", f"no such joint in {self.file}; joints: {sorted(self.joints)[:30]}")
                    continue
                jt = self.joints[name][0]
                n = count[jt]
                vals = [val] if n == 1 and not isinstance(val, (list, tuple)) else val
                if n == 0:
                    p.add(f"{what}.{name}", f"joint {name!r} is fixed: it has no {what}")
                elif (not isinstance(vals, (list, tuple)) or len(vals) != n
                      or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
                                 for x in vals)):
                    p.add(f"{what}.{name}", f"{val!r}: a {jt} joint takes {n} finite number(s) "
                          + {"spherical": "(a unit quaternion [w, x, y, z])" if what == "positions" else
                             "(angular velocity in the child frame)",
                             "free": "([x, y, z, w, x, y, z])" if what == "positions" else
                             "([vx, vy, vz] in the parent frame, [wx, wy, wz] in the child frame)",
                             "cylindrical": "([translation, rotation])"}.get(jt, ""))
                elif what == "positions" and jt in ("spherical", "free"):
                    e = np.asarray(vals[-4:], float)
                    if abs(np.linalg.norm(e) - 1.0) > 1e-6:
                        p.add(f"{what}.{name}", f"{val!r}: the quaternion [w, x, y, z] must have norm 1 "
                              f"(it has {np.linalg.norm(e):.9g})")

    def set_state(self, scene: Scene, positions: dict | None = None, rates: dict | None = None) -> Scene:
        """Place the bodies of ``scene`` at joint ``positions`` with joint ``rates`` (by the file's
        joint names; joints not given keep their current values, initially the zero or the file's
        own initial state). Returns the scene."""
        positions = dict(positions or {})
        rates = dict(rates or {})
        p = _Problems(self.file)
        self._check_state(positions, rates, p)
        p.raise_if_any()
        as_list = (lambda v: [float(x) for x in (v if isinstance(v, (list, tuple)) else [v])])
        self.positions.update({k: as_list(v) for k, v in positions.items()})
        self.rates.update({k: as_list(v) for k, v in rates.items()})
        frames = self.forward_kinematics()
        bodies = {b.name: b for b in scene.bodies}
        for g in self._groups.values():
            if g.ground or g.root not in bodies:
                continue
            R, x, w, v = frames[g.root]
            R0, p0 = self._zero[g.root]
            c_link = R0.T @ (g.com - p0)
            Rb = R @ R0.T
            b = bodies[g.root]
            b.position = [float(t) for t in x + R @ c_link]
            b.orientation = matrix_quat(Rb)
            b.velocity = [float(t) for t in v + np.cross(w, R @ c_link)]
            b.angular_velocity = [float(t) for t in Rb.T @ w]
        return scene

    def forward_kinematics(self) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
        """link -> (R, origin, angular velocity, origin velocity), world frame, at the current state."""
        out = {self.root: (np.eye(3), np.zeros(3), np.zeros(3), np.zeros(3))}
        for j in _topological(self._tree_joints(), self.root):
            parent = out.get(j.parent, (np.eye(3), np.zeros(3), np.zeros(3), np.zeros(3)))
            Rp, xp, wp, vp = parent
            Rj, xj = Rp @ j.R, xp + Rp @ j.p
            qj = self.file_positions(j)
            if j.type in ("revolute", "prismatic", "cylindrical"):  # the file's coordinates -> from the zero
                qj = [x - o for x, o in zip(qj, _offset(j))]
            dq = self.rates.get(j.name, [0.0] * NV[j.type])
            a, s = j.axis, j.anchor
            if j.type == "free":
                R = Rj @ quat_matrix(qj[3:])
                x = xj + Rj @ np.asarray(qj[:3])
                w = wp + R @ np.asarray(dq[3:])
                v = vp + np.cross(wp, x - xp) + Rj @ np.asarray(dq[:3])
                out[j.child] = (R, x, w, v)
                continue
            Rq, tq = np.eye(3), np.zeros(3)
            w_rel, v_rel = np.zeros(3), np.zeros(3)  # child frame
            if j.type in ("prismatic", "cylindrical"):
                tq = a * qj[0]
                v_rel = a * dq[0]
            if j.type in ("revolute", "cylindrical"):
                k = 0 if j.type == "revolute" else 1
                Rq = axis_angle(a, qj[k])
                w_rel = a * dq[k]
            if j.type == "spherical":
                Rq = quat_matrix(qj)
                w_rel = np.asarray(dq, float)
            # child frame = zero frame . Trans(t + s) Rot Trans(-s): rotation about the anchor
            R = Rj @ Rq
            x = xj + Rj @ (tq + s - Rq @ s)
            w = wp + R @ w_rel
            v = vp + np.cross(wp, x - xp) + Rj @ v_rel + np.cross(R @ w_rel, -(R @ s))
            out[j.child] = (R, x, w, v)
        return out

    def file_positions(self, j: TreeJoint) -> list[float]:
        """Joint j's position in the file's coordinates: as set, else the file's value at the zero."""
        if j.name in self.positions:
            return list(self.positions[j.name])
        if j.type in ("revolute", "prismatic", "cylindrical"):
            return _offset(j)
        return {"spherical": [1.0, 0.0, 0.0, 0.0], "free": [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]}.get(j.type, [])

    def coordinate_meta(self) -> dict:
        """What a Result needs to show these joints in the file's coordinates: per scene joint,
        the file's value at the twinbody zero (offset) and the initial value (start, which picks
        the rotation's branch), as [translation, rotation]."""
        out = {}
        for j in self._tree_joints():
            jt, sj, _ = self.joints[j.name]
            if sj is None or jt not in ("revolute", "prismatic", "cylindrical"):
                continue
            q = self.file_positions(j)
            start = [0.0, q[0]] if jt == "revolute" else [q[0], 0.0] if jt == "prismatic" else q[:2]
            out[sj] = {"offset": list(j.offset), "start": start}
        return out

    def joint_positions(self, res, name: str) -> np.ndarray:
        """(n, nq) the file's coordinates of joint ``name`` over a Result (also for free joints and
        merged-away fixed ones), from the Result's joint and body views."""
        jt, sj, body = self.joints[name]
        if sj is not None and jt in ("revolute", "prismatic", "cylindrical"):
            return res.joint(sj).coordinates
        if jt == "fixed":
            return np.zeros((len(res.t), 0))
        j = next(t for t in self._tree_joints() if t.name == name)
        bp = res.body(body)
        g = self._groups[self._group_of[j.child]]
        R0, p0 = self._zero[j.child]
        c_link = R0.T @ (g.com - p0)
        out = np.zeros((len(res.t), NQ[jt]))
        parent = self._group_of.get(j.parent)
        for k in range(len(res.t)):
            Rb = quat_matrix(bp.orientation[k])
            R = Rb @ R0
            x = bp.position[k] - R @ c_link
            if parent is not None and not self._groups[parent].ground:
                pv = res.body(self._groups[parent].root)
                Rpb = quat_matrix(pv.orientation[k])
                Rp0, pp0 = self._zero[j.parent]
                gp = self._groups[parent]
                Rp = Rpb @ Rp0
                xp = pv.position[k] - Rp @ (Rp0.T @ (gp.com - pp0))
            else:
                Rp, xp = (np.eye(3), np.zeros(3)) if j.parent == GROUND else self._zero[j.parent]
            Rj, xj = Rp @ j.R, xp + Rp @ j.p
            Rrel = Rj.T @ R
            if jt == "free":
                out[k] = [*(Rj.T @ (x - xj)), *matrix_quat(Rrel)]
            else:  # spherical
                out[k] = matrix_quat(Rrel)
        return out


def _offset(j: TreeJoint) -> list[float]:
    return {"revolute": j.offset[1:], "prismatic": j.offset[:1], "cylindrical": list(j.offset)}[j.type]


def _topological(joints: list[TreeJoint], root: str) -> list[TreeJoint]:
    children: dict[str, list[TreeJoint]] = {}
    for j in joints:
        children.setdefault(j.parent, []).append(j)
    out, todo = [], [root, GROUND]
    while todo:
        for j in children.get(todo.pop(), []):
            out.append(j)
            todo.append(j.child)
    return out


def build_scene(tree: Tree, *, merge_fixed: bool = True, base: str = "fixed", positions: dict | None = None,
                rates: dict | None = None) -> Scene:
    """The Scene of a tree (see the module docstring); ``base``: "fixed" (the root link is welded
    to the world, as Pinocchio's default) or "free" (it is a free body, joint ``root_joint``)."""
    p = _Problems(tree.file, lines_of(tree))
    if base not in ("fixed", "free"):
        raise SceneError(f"base {base!r}: must be 'fixed' (the root link welded to the world) or 'free' "
                         "(a floating base)", file=tree.file)
    root = check_structure(tree, p)
    p.raise_if_any()
    for name in tree.links:
        if name == GROUND:
            p.add(f"link {name!r}", f"{GROUND!r} is reserved for twinbody's ground: rename the link")
    for j in tree.joints:
        if j.type not in MOVING | {"fixed", "free"}:
            p.add(f"joint {j.name!r}", f"type {j.type!r} has no twinbody joint")
    p.raise_if_any()

    # zero configuration: every link frame in the root link's frame
    zero: dict[str, tuple[np.ndarray, np.ndarray]] = {root: (np.eye(3), np.zeros(3))}
    for j in _topological(tree.joints, root):
        Rp, xp = zero[j.parent]
        zero[j.child] = (Rp @ j.R, xp + Rp @ j.p)

    # groups of links that move as one
    group_of = {n: n for n in tree.links}

    def find(n: str) -> str:
        while group_of[n] != n:
            n = group_of[n]
        return n

    for j in _topological(tree.joints, root):
        if j.type == "fixed" and merge_fixed:
            group_of[find(j.child)] = find(j.parent)
    group_of = {n: find(n) for n in tree.links}
    groups: dict[str, _Group] = {}
    for n in [root] + [j.child for j in _topological(tree.joints, root)]:
        g = groups.setdefault(group_of[n], _Group(group_of[n], []))
        g.links.append(n)
    groups[group_of[root]].ground = base == "fixed"
    for g in groups.values():
        ms = [tree.links[n].mass for n in g.links]
        g.mass = float(sum(ms))
        if g.mass > 0:
            g.com = sum(tree.links[n].mass * (zero[n][0] @ tree.links[n].com + zero[n][1]) for n in g.links) / g.mass
        I = np.zeros((3, 3))
        for n in g.links:
            ln = tree.links[n]
            R0, p0 = zero[n]
            d = R0 @ ln.com + p0 - g.com
            I += R0 @ ln.inertia @ R0.T + ln.mass * (d @ d * np.eye(3) - np.outer(d, d))
        g.inertia = 0.5 * (I + I.T)

    # massless bodies: a leaf is dropped (it carries nothing), anything else is refused
    child_groups: dict[str, list[str]] = {}
    for j in tree.joints:
        if group_of[j.child] != group_of[j.parent]:
            child_groups.setdefault(group_of[j.parent], []).append(group_of[j.child])
    dropped: list[str] = []
    for key, g in list(groups.items()):
        if g.ground:
            continue
        links = f"link {g.root!r}" + (f" (merged with {g.links[1:]})" if len(g.links) > 1 else "")
        if g.mass <= 0 and not child_groups.get(key):
            dropped.append(g.root)
            continue
        ev = np.linalg.eigvalsh(g.inertia)
        if g.mass <= 0:
            p.add(f"link {g.root!r}", f"{links} has no mass but moves and carries {child_groups[key][:4]}: "
                  "twinbody's bodies need mass and inertia; give it an <inertial>, or make its joint fixed")
        elif ev[0] <= 1e-12 * max(ev[2], 1e-300) or ev[2] > ev[0] + ev[1] + 1e-9 * ev[2]:
            p.add(f"link {g.root!r}", f"{links}: mass {g.mass:.6g} kg with principal moments of inertia "
                  f"{[float(f'{x:.6g}') for x in ev]} kg m^2 about its centre of mass: a twinbody body needs "
                  "a positive-definite inertia satisfying the triangle inequality (a point mass or a rod has "
                  "none); give the link an <inertial> with a real inertia")
    p.raise_if_any()
    for n in dropped:
        del groups[n]
    if dropped:
        tree.ignored.setdefault("massless leaf links (dropped, with their joints)", []).extend(dropped)

    scene = Scene(tree.name, dimension=3, gravity=list(tree.gravity), t_end=tree.t_end,
                  description=f"imported from {tree.file}")
    scene.source = tree.file
    for g in groups.values():
        if not g.ground:
            scene.add_body(g.root, mass=g.mass, inertia=[[float(x) for x in r] for r in g.inertia],
                           position=[float(x) for x in g.com])
    scene_joints: dict[str, str] = {}
    for j in _topological(tree.joints, root):
        gp, gc = group_of[j.parent], group_of[j.child]
        if gc not in groups or gp == gc or j.type == "free":
            continue
        Pg, Cg = groups[gp], groups[gc]
        R0, p0 = zero[j.child]
        x = R0 @ j.anchor + p0
        b1 = GROUND if Pg.ground else Pg.root
        fields = {"point1": [float(t) for t in x - (np.zeros(3) if Pg.ground else Pg.com)],
                  "point2": [float(t) for t in x - Cg.com]}
        if j.type in ("revolute", "prismatic", "cylindrical"):
            fields["axis1"] = [float(t) for t in R0 @ j.axis]
        scene.add_joint(j.name, j.type, b1, Cg.root, **fields)
        scene_joints[j.name] = j.name
    js = JointSpace(tree, root, groups, group_of, zero, scene_joints, base)
    for name, jtype, l1, x1, l2, x2 in tree.loops:
        (b1, s1), (b2, s2) = js.link_point(l1, x1), js.link_point(l2, x2)
        if b1 == b2:
            tree.ignored.setdefault("closing joints within one rigid body (merged links)", []).append(name)
            continue
        scene.add_joint(name, jtype, b1, b2, point1=s1, point2=s2)
    for a in tree.actuators:
        jt, sj, _ = js.joints[a.joint]
        scene.add_actuator(a.name, sj, "force" if jt == "prismatic" else "torque", 0.0)
    scene.joint_space = js
    js.set_state(scene, {**tree.positions, **(positions or {})}, rates)
    if tree.ignored:
        warnings.warn(ignored_message(tree), ModelImportWarning, stacklevel=_caller_level())
    return scene


def _caller_level() -> int:
    """warnings.warn's stacklevel of the first frame outside the twinbody package."""
    import sys
    from pathlib import Path

    package = str(Path(__file__).resolve().parents[1])
    f, level = sys._getframe(1), 1
    while f is not None and str(Path(f.f_code.co_filename).resolve()).startswith(package):
        f, level = f.f_back, level + 1
    return level


def ignored_message(tree: Tree) -> str:
    parts = [f"{what}: {', '.join(map(str, names[:6]))}" + (f" and {len(names) - 6} more" if len(names) > 6 else "")
             for what, names in tree.ignored.items()]
    return f"{tree.file}: not modelled by twinbody, ignored: " + "; ".join(parts)
