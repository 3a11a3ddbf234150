"""MJCF (MuJoCo's model format) to a kinematic tree, through MuJoCo's own compiler.

MuJoCo (the optional extra ``twinbody[mjcf]``) compiles the file: includes, defaults, frames,
and the inertias it derives from geoms are its own, exactly as a MuJoCo run sees them. Read from
the compiled model: bodies (position, orientation, mass, centre of mass, inertia), one joint per
body (hinge -> revolute, slide -> prismatic, ball -> spherical, free -> a free body; none -> fixed
to the parent, merged), equality constraints connect (-> spherical joint) and weld (-> fixed
joint) as closing joints, gravity, and actuators that are plain joint torques or forces (a motor:
force = gear * ctrl, ctrl a time law, ``controls``). Refused by name: bodies with several joints,
tendons, other equality constraints, feedback actuators (position or velocity servos), and contacts
active in the initial configuration (twinbody has no contact). Ignored with one warning: joint
damping, armature, friction loss and springs, control limits, soft-constraint parameters
(twinbody's constraints are exact) and geometry.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import SceneError
from ..scenes.scene import Scene
from ..scenes.toml import _Problems
from . import xmlsafe
from .tree import Actuator, Link, Tree, TreeJoint, quat_matrix

_TYPES = {0: "free", 1: "spherical", 2: "prismatic", 3: "revolute"}
_NAMES = {0: "free", 1: "ball", 2: "slide", 3: "hinge"}
_TAGS = {"motor": ("motor", "general", "position", "velocity", "intvelocity", "damper", "cylinder", "muscle",
                   "adhesion", "plugin"),
         "tendon": ("spatial", "fixed"), "joint": ("joint", "freejoint")}


def _mujoco():
    try:
        import mujoco
    except ImportError:
        raise SceneError("reading MJCF needs MuJoCo: pip install 'twinbody[mjcf]' (the mujoco package)") from None
    return mujoco


def _element_lines(path: Path) -> dict[tuple[str, str], int]:
    """(tag, name) -> line in the top-level file (included files are not indexed)."""
    out: dict[tuple[str, str], int] = {}
    try:
        root = xmlsafe.parse(path.read_bytes(), str(path))
    except SceneError:
        return out
    todo = [root]
    while todo:
        e = todo.pop()
        if e.get("name"):
            out.setdefault((e.tag, e.get("name")), e.line)
        todo.extend(e.children)
    return out


def read(path: str | Path, *, actuators: str = "import") -> Tree:
    mujoco = _mujoco()
    path = Path(path)
    file = str(path)
    if actuators not in ("import", "ignore"):
        raise SceneError(f"actuators {actuators!r}: must be 'import' or 'ignore'", file=file)
    # refuse DTDs and entities before MuJoCo's parser sees the file (it reads only plain XML anyway)
    xmlsafe.parse(path.read_bytes(), file)
    try:
        m = mujoco.MjModel.from_xml_path(file)
    except ValueError as e:
        raise SceneError(f"MuJoCo's compiler refused the file: {e}", file=file) from None
    lines = _element_lines(path)
    p = _Problems(file)

    def name(objtype, i: int, fallback: str) -> str:
        return mujoco.mj_id2name(m, objtype, i) or f"{fallback}{i}"

    def add(tag: str, nm: str, message: str, line: int | None = None) -> None:
        """A problem of element <tag name=nm> (an actuator or tendon under its own XML tag)."""
        for t in _TAGS.get(tag, (tag,)):
            if (t, nm) in lines:
                tag, line = t, line or lines[(t, nm)]
                break
        path_ = nm if nm.startswith("<") else f"<{tag} name={nm!r}>"
        if line:
            p.lines[path_] = line
        p.add(path_, message)

    def geom(g: int) -> tuple[str, int | None]:
        """A geom's label and line: its name, or its number and body."""
        gn = mujoco.mj_id2name(m, OBJ.mjOBJ_GEOM, g)
        if gn:
            return f"<geom name={gn!r}>", lines.get(("geom", gn))
        return f"<geom> #{g} (unnamed) of body {bodies[int(m.geom_bodyid[g])]!r}", None

    OBJ = mujoco.mjtObj
    bodies = [name(OBJ.mjOBJ_BODY, i, "body") for i in range(m.nbody)]
    joints_of = [name(OBJ.mjOBJ_JOINT, i, "joint") for i in range(m.njnt)]
    links = {}
    for i in range(m.nbody):
        R = quat_matrix(m.body_iquat[i])
        links[bodies[i]] = Link(bodies[i], float(m.body_mass[i]), np.array(m.body_ipos[i], float),
                                R @ np.diag(m.body_inertia[i]) @ R.T, lines.get(("body", bodies[i])))
    ignored: dict[str, list[str]] = {}
    tree_joints: list[TreeJoint] = []
    positions: dict[str, list[float]] = {}
    for i in range(1, m.nbody):
        parent = bodies[m.body_parentid[i]]
        R, x = quat_matrix(m.body_quat[i]), np.array(m.body_pos[i], float)
        n, a0 = int(m.body_jntnum[i]), int(m.body_jntadr[i])
        if m.body_mocapid[i] >= 0:
            add("body", bodies[i], "a mocap body (moved by the user, not by dynamics): not supported")
            continue
        if n == 0:
            tree_joints.append(TreeJoint(f"{bodies[i]}:weld", "fixed", parent, bodies[i], R, x,
                                         line=lines.get(("body", bodies[i]))))
            continue
        if n > 1:
            add("body", bodies[i], f"has {n} joints ({joints_of[a0:a0 + n]}): a twinbody body takes one joint to "
                "its parent; give each joint its own body (with mass)")
            continue
        jt = int(m.jnt_type[a0])
        jn = joints_of[a0]
        qa = int(m.jnt_qposadr[a0])
        if jt == 0:  # free: qpos is the body frame's pose in the world
            if parent != bodies[0]:
                add("joint", jn, "a free joint in a body that is not a child of the world: not supported")
                continue
            tree_joints.append(TreeJoint(jn, "free", parent, bodies[i], np.eye(3), np.zeros(3),
                                         line=lines.get(("joint", jn)) or lines.get(("freejoint", jn))))
            positions[jn] = [float(v) for v in m.qpos0[qa:qa + 7]]
            continue
        off = float(m.qpos0[qa]) if jt in (2, 3) else 0.0
        tree_joints.append(TreeJoint(jn, _TYPES[jt], parent, bodies[i], R, x,
                                     np.array(m.jnt_axis[a0], float) / np.linalg.norm(m.jnt_axis[a0]),
                                     np.array(m.jnt_pos[a0], float), line=lines.get(("joint", jn)),
                                     offset=[off, 0.0] if jt == 2 else [0.0, off]))
    for i in range(m.njnt):
        d0, nv = int(m.jnt_dofadr[i]), {0: 6, 1: 3, 2: 1, 3: 1}[int(m.jnt_type[i])]
        for what, arr in (("joint damping", m.dof_damping), ("joint armature", m.dof_armature),
                          ("joint friction loss", m.dof_frictionloss)):
            if np.any(arr[d0:d0 + nv] != 0):
                ignored.setdefault(what, []).append(joints_of[i])
        if m.jnt_stiffness[i] != 0:
            ignored.setdefault("joint springs (stiffness)", []).append(joints_of[i])
        if m.jnt_limited[i]:
            ignored.setdefault("joint limits", []).append(joints_of[i])

    # closing joints from equality constraints
    loops = []
    data = mujoco.MjData(m)
    mujoco.mj_kinematics(m, data)
    for i in range(m.neq):
        en = name(OBJ.mjOBJ_EQUALITY, i, "equality")
        et = int(m.eq_type[i])
        tag = {0: "connect", 1: "weld"}.get(et, "equality")
        if not m.eq_active0[i]:
            ignored.setdefault("inactive equality constraints", []).append(en)
            continue
        if et not in (0, 1) or m.eq_objtype[i] != OBJ.mjOBJ_BODY:
            kind = mujoco.mjtEq(et).name.removeprefix("mjEQ_").lower()
            add(tag if et in (0, 1) else kind, en, f"a {kind} equality constraint" +
                (" between sites" if et in (0, 1) else "") + ": not supported (connect and weld between bodies are)")
            continue
        b1, b2 = int(m.eq_obj1id[i]), int(m.eq_obj2id[i])
        d = np.array(m.eq_data[i], float)
        if et == 0:
            loops.append((en, "spherical", bodies[b1], d[0:3], bodies[b2], d[3:6]))
        else:
            R1, R2 = data.xmat[b1].reshape(3, 3), data.xmat[b2].reshape(3, 3)
            rel_p = R1.T @ (data.xpos[b2] - data.xpos[b1])
            rel_R = R1.T @ R2
            if (np.linalg.norm(rel_p - d[3:6]) > 1e-9 * (1 + np.linalg.norm(rel_p))
                    or np.linalg.norm(rel_R - quat_matrix(d[6:10])) > 1e-9):
                add("weld", en, "its relpose differs from the bodies' relative pose in the reference configuration: "
                    "twinbody's fixed joint keeps the relative pose of the initial configuration")
                continue
            anchor_w = data.xpos[b2] + R2 @ d[0:3]
            loops.append((en, "fixed", bodies[b1], R1.T @ (anchor_w - data.xpos[b1]), bodies[b2], d[0:3]))
        ignored.setdefault("soft-constraint parameters (solref, solimp: twinbody's constraints are exact)",
                           []).append(en)
    for i in range(m.ntendon):
        tn = name(OBJ.mjOBJ_TENDON, i, "tendon")
        add("tendon", tn, "tendons are not supported (a spring between two sites maps onto a [[spring]] in a TOML "
            "scene that includes this model)")

    acts: list[Actuator] = []
    for i in range(m.nu):
        an = name(OBJ.mjOBJ_ACTUATOR, i, "actuator")
        tag = "motor"
        if actuators == "ignore":
            ignored.setdefault("actuators (actuators = 'ignore')", []).append(an)
            continue
        plain = (m.actuator_trntype[i] == mujoco.mjtTrn.mjTRN_JOINT and m.actuator_dyntype[i] == 0
                 and m.actuator_gaintype[i] == 0 and m.actuator_biastype[i] == 0)
        jid = int(m.actuator_trnid[i, 0])
        if not plain:
            add(tag, an, "not a plain joint torque or force (a servo with feedback, a tendon, muscle or site "
                "transmission, or activation dynamics): not supported; load the model with actuators = 'ignore' to "
                "leave the actuators out")
            continue
        if int(m.jnt_type[jid]) not in (2, 3):
            add(tag, an, f"acts on the {_NAMES[int(m.jnt_type[jid])]} joint {joints_of[jid]!r}: twinbody's actuators act "
                "along or about a hinge or slide axis")
            continue
        if m.actuator_ctrllimited[i] or m.actuator_forcelimited[i]:
            ignored.setdefault("actuator control and force limits", []).append(an)
        acts.append(Actuator(an, joints_of[jid], float(m.actuator_gear[i, 0] * m.actuator_gainprm[i, 0])))

    # contacts twinbody cannot model
    if not m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT and m.ngeom:
        mujoco.mj_forward(m, data)
        pairs = sorted({tuple(sorted((int(c.geom1), int(c.geom2)))) for c in data.contact[:data.ncon]})
        for g1, g2 in pairs:
            (n1, l1), (n2, _) = (geom(g) for g in (g1, g2))
            add("geom", n1, f"touches {n2} in the initial configuration: the model relies on contacts, which "
                "twinbody does not model; remove the contact (contype/conaffinity 0, <exclude>, or "
                '<option><flag contact="disable"/></option>)', l1)
        ignored.setdefault("geometry (geoms: their inertia is in the bodies; no contact in the initial "
                           "configuration)", []).append(f"{m.ngeom} geoms")
    p.raise_if_any()
    model_name = bytes(m.names).split(b"\0", 1)[0].decode() or Path(file).stem
    return Tree(model_name, file, "MJCF", links, tree_joints, [float(g) for g in m.opt.gravity], ignored, acts,
                positions, loops=loops)


def apply_controls(scene: Scene, tree: Tree, controls: dict) -> None:
    """Set the imported actuators' laws: gear times each control law (default 0)."""
    p = _Problems(tree.file)
    gears = {a.name: a.gear for a in tree.actuators}
    if not isinstance(controls, dict):
        raise SceneError(f"controls {controls!r}: must be a table of actuator name = time law", file=tree.file)
    by_name = {a.name: a for a in scene.actuators}
    for an, law in controls.items():
        if an not in gears:
            p.add(f"controls.{an}", f"no such actuator in {tree.file}; actuators: {sorted(gears)}")
            continue
        g = gears[an]
        if isinstance(law, (int, float)) and not isinstance(law, bool):
            value = g * float(law)
        elif isinstance(law, str):
            value = law if g == 1.0 else f"{g!r}*({law})"
        elif g == 1.0:
            value = law
        else:
            p.add(f"controls.{an}", f"{law!r}: actuator {an!r} has gear {g:g}: give its control as a number or an "
                  "expression of t (a table law cannot be scaled)")
            continue
        by_name[an].value = value
    p.raise_if_any()
