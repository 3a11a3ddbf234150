"""URDF (the ROS Unified Robot Description Format) to a kinematic tree (twinbody.importers.tree).

Read: links' <inertial> (origin xyz/rpy, mass, the full inertia tensor), joints of type revolute,
continuous, prismatic, fixed and floating with origin, parent, child and axis. Reported as ignored
(one warning): joint limits, <dynamics> damping and friction, <mimic>, <safety_controller>,
<calibration>, geometry (<visual>, <collision>: not needed for dynamics, and package:// or
relative mesh paths are never opened), <transmission> and <gazebo>. Refused by name: planar joints
(no spatial planar joint in twinbody) and anything malformed. URDF has no gravity: -9.81 m/s^2
along z, as ROS and Pinocchio assume.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..scenes.toml import _Problems
from . import xmlsafe
from .tree import Link, Tree, TreeJoint, check_structure, lines_of, rpy_matrix

JOINT_TYPES = {"revolute": "revolute", "continuous": "revolute", "prismatic": "prismatic", "fixed": "fixed",
               "floating": "free"}
GRAVITY = [0.0, 0.0, -9.81]


def read(path: str | Path) -> Tree:
    path = Path(path)
    file = str(path)
    return parse(path.read_bytes(), file)


def parse(data: bytes | str, file: str = "<urdf>") -> Tree:
    root = xmlsafe.parse(data, file)
    p = _Problems(file)
    lines: dict[str, int] = {}

    def add(kind: str, name, line: int, message: str) -> None:
        path = f"{kind} {name!r}" if name is not None else f"<{kind}>"
        lines.setdefault(path, line)
        p.lines = lines
        p.add(path, message)

    if root.tag != "robot":
        add("robot", None, root.line, f"the root element is <{root.tag}>: a URDF file has <robot>")
        p.raise_if_any()

    def numbers(kind, name, e, key, n, default=None):
        raw = e.get(key)
        if raw is None:
            if default is None:
                add(kind, name, e.line, f"<{e.tag}> needs {key}=\"{' '.join(['x'] * n)}\"")
                return np.zeros(n)
            return np.array(default, float)
        try:
            v = [float(x) for x in raw.split()]
        except ValueError:
            v = []
        if len(v) != n or not all(math.isfinite(x) for x in v):
            add(kind, name, e.line, f"<{e.tag} {key}={raw!r}>: must be {n} finite number(s)")
            return np.array(default if default is not None else [0.0] * n, float)
        return np.array(v)

    def origin(kind, name, e):
        o = e.find("origin") if e is not None else None
        if o is None:
            return np.eye(3), np.zeros(3)
        return rpy_matrix(numbers(kind, name, o, "rpy", 3, [0, 0, 0])), numbers(kind, name, o, "xyz", 3, [0, 0, 0])

    ignored: dict[str, list[str]] = {}
    links: dict[str, Link] = {}
    def named(kind: str, e, seen: dict[str, int]) -> str | None:
        """The element's name, or None (a problem) when it has none or repeats one."""
        name = e.get("name")
        if not name:
            add(kind, None, e.line, f"a <{kind}> needs a name")
        elif name in seen:
            add(kind, name, e.line, f"duplicate {kind} name (also line {seen[name]})")
        else:
            seen[name] = e.line
            return name
        return None

    link_lines: dict[str, int] = {}
    for e in root.findall("link"):
        name = named("link", e, link_lines)
        if name is None:
            continue
        ln = Link(name, line=e.line)
        links[name] = ln
        if e.find("visual") is not None or e.find("collision") is not None:
            ignored.setdefault("geometry (<visual>, <collision>) of links", []).append(name)
        inertial = e.find("inertial")
        if inertial is None:
            continue
        R, x = origin("link", name, inertial)
        m = inertial.find("mass")
        mass = numbers("link", name, m, "value", 1)[0] if m is not None else 0.0
        if mass < 0:
            add("link", name, m.line, f"<mass value={m.get('value')!r}>: must be >= 0 kg")
        it = inertial.find("inertia")
        I = np.zeros((3, 3))
        if it is not None:
            c = {k: numbers("link", name, it, k, 1, [0.0])[0] for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
            I = np.array([[c["ixx"], c["ixy"], c["ixz"]], [c["ixy"], c["iyy"], c["iyz"]],
                          [c["ixz"], c["iyz"], c["izz"]]])
            ev = np.linalg.eigvalsh(I)
            if ev[0] < -1e-12 * max(abs(ev[2]), 1e-300):
                add("link", name, it.line, f"<inertia>: not positive semi-definite (principal moments "
                    f"{[float(f'{v:.6g}') for v in ev]} kg m^2)")
        elif mass > 0:
            add("link", name, inertial.line, "<inertial> has a <mass> but no <inertia>")
        ln.mass = float(mass)
        ln.com = x
        ln.inertia = R @ I @ R.T

    joints: list[TreeJoint] = []
    seen: dict[str, int] = {}
    for e in root.findall("joint"):
        name = named("joint", e, seen)
        if name is None:
            continue
        jt = e.get("type")
        if jt not in JOINT_TYPES:
            hint = (": twinbody has no spatial planar joint; model it in a TOML scene (e.g. a prismatic and a "
                    "revolute joint through an intermediate body)" if jt == "planar" else
                    f"; URDF types: {sorted(JOINT_TYPES) + ['planar']}")
            add("joint", name, e.line, f"type={jt!r}: not supported" + hint)
            continue
        rel = {}
        for role in ("parent", "child"):
            r = e.find(role)
            if r is None or not r.get("link"):
                add("joint", name, e.line, f"needs <{role} link=\"...\"/>")
            else:
                rel[role] = r.get("link")
        R, x = origin("joint", name, e)
        ax = e.find("axis")
        axis = numbers("joint", name, ax, "xyz", 3, [1, 0, 0]) if ax is not None else np.array([1.0, 0.0, 0.0])
        nrm = float(np.linalg.norm(axis))
        if JOINT_TYPES[jt] in ("revolute", "prismatic") and nrm == 0:
            add("joint", name, ax.line, "<axis xyz=\"0 0 0\">: a joint axis needs a direction")
            nrm = 1.0
        dyn = e.find("dynamics")
        if dyn is not None and any(_is_number(dyn.get(k)) and float(dyn.get(k)) != 0 for k in ("damping", "friction")):
            ignored.setdefault("joint damping and friction (<dynamics>)", []).append(name)
        for tag, what in (("limit", "joint limits"), ("mimic", "mimic joints"),
                          ("safety_controller", "safety controllers"), ("calibration", "calibration")):
            if e.find(tag) is not None and not (tag == "limit" and jt in ("continuous", "fixed")):
                ignored.setdefault(what, []).append(name)
        if len(rel) == 2:
            joints.append(TreeJoint(name, JOINT_TYPES[jt], rel["parent"], rel["child"], R, x,
                                    axis / nrm if nrm > 0 else np.array([1.0, 0.0, 0.0]),
                                    line=e.line))
    for tag, what in (("transmission", "transmissions"), ("gazebo", "<gazebo> extensions")):
        found = root.findall(tag)
        if found:
            ignored[what] = [t.get("name") or t.get("reference") or f"line {t.line}" for t in found]
    tree = Tree(root.get("name") or Path(file).stem, file, "URDF", links, joints, list(GRAVITY), ignored)
    p.lines = {**lines_of(tree), **lines}
    check_structure(tree, p)  # so that every problem of the file is reported at once
    p.raise_if_any()
    return tree


def _is_number(s) -> bool:
    try:
        float(s)
        return True
    except (TypeError, ValueError):
        return False
