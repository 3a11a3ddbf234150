"""MuJoCo (pip ``mujoco``) models of the squeezer (both scenarios) and the robot.

* Squeezer: a kinematic tree of the 7 hinges (breadth first from the ground: O, A5, A7, B, then
  F, G, H), the loop closed by 3 ``connect`` equality constraints at E (E23, E34, E36). MuJoCo's
  constraints are soft: with the default solref the crank is 8.3 rad off after 0.03 s, so
  ``solref = (2 dt, 1)`` and ``solimp = (0.9999, 0.9999, 0.001, 0.5, 2)`` make them stiff; the
  Newton solver at tolerance 1e-10. The spring D-C is a spatial tendon, the drive torque on K1's
  hinge in ``qfrc_applied`` (set to 0 at 0.1 s in the 0.5 s scenario, a step boundary). No
  contacts, no gravity. Stepped with ``mj_step(m, d, nstep=N)`` between outputs.
* Robot: a kinematic tree (slide Z1 + hinge GA1 along/about world z; slide Y2 + hinge BE2
  along/about body 1's y; hinge AL3 about body 2's x at P), the drives as joint-space forces in
  ``qfrc_applied`` (each coordinate is the displacement along the actuated axis, so the joint
  force is the actuator value; tests/oracles/robot.py), averaged over each step, gravity -z; one
  ``mujoco.rollout`` over the whole run.
"""
from __future__ import annotations

import numpy as np

from . import (GRAVITY, ROBOT_C, ROBOT_INERTIAS, ROBOT_L, ROBOT_MASSES, ROBOT_Q0, PeerRun, end_time, planar_scene,
               point_of, robot_grid, robot_step_average, squeezer_torque)

# (integrator, dt) per scene; the defaults of benchmarks/peers.py
SETTINGS = {
    "squeezer-testset": [("RK4", 3e-5), ("Euler", 4e-6)],
    "squeezer": [("RK4", 1e-5)],
    "robot": [("RK4", 1e-3)],
}


def available() -> bool:
    try:
        import mujoco  # noqa: F401
    except ImportError:
        return False
    return True


def _f(x) -> str:
    return " ".join(repr(float(v)) for v in x)


def squeezer_xml(scene: str, dt: float, integrator: str) -> str:
    sc, bodies, tree, loops = planar_scene(scene)
    children = {}
    for j, parent, child in tree:
        children.setdefault(parent, []).append((j, child))

    def angle(name):
        return 0.0 if name == "ground" else float(bodies[name].angle)

    def pos(name):
        return np.zeros(2) if name == "ground" else np.array(bodies[name].position, float)

    def body_xml(parent: str, j, child: str, indent: str) -> str:
        b = bodies[child]
        th = angle(child) - angle(parent)
        c, s = np.cos(-angle(parent)), np.sin(-angle(parent))
        rel = np.array([[c, -s], [s, c]]) @ (pos(child) - pos(parent))
        jp = point_of(sc, bodies, child, j.point2 if j.body2 == child else j.point1)
        I = float(b.inertia)
        out = [f'{indent}<body name="{child}" pos="{_f([*rel, 0.0])}" quat="{_f([np.cos(th / 2), 0, 0, np.sin(th / 2)])}">',
               f'{indent}  <inertial pos="0 0 0" mass="{float(b.mass)!r}" diaginertia="{_f([I, I, I])}"/>',
               f'{indent}  <joint name="{j.name}" type="hinge" axis="0 0 1" pos="{_f([*jp, 0.0])}"/>']
        for pname, p in b.points.items():
            out.append(f'{indent}  <site name="{child}_{pname}" pos="{_f([*p, 0.0])}"/>')
        for jj, cc in children.get(child, []):
            out.append(body_xml(child, jj, cc, indent + "  "))
        out.append(f"{indent}</body>")
        return "\n".join(out)

    world = "\n".join(body_xml("ground", j, c, "    ") for j, c in children["ground"])
    gsites = "\n".join(f'    <site name="ground_{n}" pos="{_f([*p, 0.0])}"/>' for n, p in sc.ground_points.items())
    eq = "\n".join(
        f'    <connect body1="{j.body1}" body2="{j.body2}" anchor="{_f([*point_of(sc, bodies, j.body1, j.point1), 0.0])}" '
        f'solref="{2 * dt!r} 1" solimp="0.9999 0.9999 0.001 0.5 2"/>' for j in loops)
    spr = sc.springs[0]
    tendon = (f'    <spatial name="{spr.name}" stiffness="{spr.stiffness!r}" springlength="{spr.free_length!r}">\n'
              f'      <site site="{spr.body1}_{spr.point1}"/>\n      <site site="{spr.body2}_{spr.point2}"/>\n'
              f'    </spatial>')
    return f"""<mujoco model="{scene}">
  <option timestep="{dt!r}" integrator="{integrator}" gravity="0 0 0" solver="Newton" tolerance="1e-10"
          iterations="100">
    <flag contact="disable"/>
  </option>
  <worldbody>
{gsites}
{world}
  </worldbody>
  <equality>
{eq}
  </equality>
  <tendon>
{tendon}
  </tendon>
</mujoco>"""


def robot_xml(dt: float, integrator: str) -> str:
    (m1, m2, m3), (i1, i2, i3) = ROBOT_MASSES, ROBOT_INERTIAS
    return f"""<mujoco model="robot">
  <option timestep="{dt!r}" integrator="{integrator}" gravity="0 0 {-GRAVITY!r}">
    <flag contact="disable"/>
  </option>
  <worldbody>
    <body name="body1">
      <inertial pos="0 0 0" mass="{m1!r}" diaginertia="{_f(i1)}"/>
      <joint name="Z1" type="slide" axis="0 0 1"/>
      <joint name="GA1" type="hinge" axis="0 0 1"/>
      <body name="body2">
        <inertial pos="0 0 0" mass="{m2!r}" diaginertia="{_f(i2)}"/>
        <joint name="Y2" type="slide" axis="0 1 0"/>
        <joint name="BE2" type="hinge" axis="0 1 0"/>
        <body name="body3" pos="0 {ROBOT_L!r} 0">
          <inertial pos="0 {ROBOT_C!r} 0" mass="{m3!r}" diaginertia="{_f(i3)}"/>
          <joint name="AL3" type="hinge" axis="1 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>"""


def build(scene: str, setting, t_end: float | None = None):
    """A function that runs the peer once and returns its PeerRun."""
    import mujoco

    integrator, dt = setting
    t_end = end_time(scene, t_end)
    label = f"MuJoCo {integrator} dt {dt:g}"
    if scene == "robot":
        m = mujoco.MjModel.from_xml_string(robot_xml(dt, integrator))
        d = mujoco.MjData(m)
        n = int(round(t_end / dt))
        every = int(round(0.05 / dt))
        d.qpos[:] = ROBOT_Q0
        mujoco.mj_forward(m, d)
        spec = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)
        state0 = np.empty(mujoco.mj_stateSize(m, spec))
        mujoco.mj_getState(m, d, state0, spec)
        grid = robot_grid(t_end)
        from mujoco import rollout

        def solve():
            ts = dt * np.arange(n)
            ctrl = _step_averages(ts, dt)
            state, _ = rollout.rollout(m, d, state0, ctrl[None], control_spec=int(mujoco.mjtState.mjSTATE_QFRC_APPLIED),
                                       nstep=n)
            q = np.vstack([ROBOT_Q0, state[0, every - 1::every, 1:1 + m.nq]])
            return PeerRun("mujoco", label, grid, q[:len(grid)], steps=n)
        return solve

    xml = squeezer_xml(scene, dt, integrator)
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    k1 = m.joint("O").dofadr[0]
    beta0 = float(planar_scene(scene)[1]["K1"].angle)
    out_dt = 1e-3 if scene == "squeezer-testset" else 1e-2
    per_out = max(1, int(round(out_dt / dt)))
    n = int(round(t_end / dt))

    def solve():
        mujoco.mj_resetData(m, d)
        T, Y = [0.0], [beta0]
        k = 0
        while k < n:
            nstep = min(per_out, n - k)
            d.qfrc_applied[k1] = squeezer_torque(scene, d.time + 0.5 * dt)
            if scene == "squeezer" and d.time < 0.1 - 0.5 * dt < d.time + nstep * dt:  # stop at the switch-off
                nstep = int(round((0.1 - d.time) / dt))
            mujoco.mj_step(m, d, nstep=nstep)
            k += nstep
            T.append(k * dt)
            Y.append(beta0 + float(d.qpos[k1]))
        return PeerRun("mujoco", label, np.array(T), np.array(Y)[:, None], steps=n)
    return solve


def _step_averages(ts: np.ndarray, dt: float) -> np.ndarray:
    """The drive values averaged over each step [t, t + dt] (vectorized; the few steps across a law
    jump by robot_step_average)."""
    x = np.array([-np.sqrt(0.6), 0.0, np.sqrt(0.6)])
    w = np.array([5.0, 8.0, 5.0]) / 18.0
    tg = ts[:, None] + 0.5 * dt * (1.0 + x[None, :])
    out = np.zeros((len(ts), 5))
    p0, p1, p2 = tg < 0.5, (tg >= 0.5) & (tg < 1.5), tg >= 1.5
    out[:, 0] = (w * np.where(p0, 6348.0, np.where(p1, 4905.0, 3462.0))).sum(1)
    out[:, 1] = (w * np.where(p0, 673.0 * tg - 508.0, np.where(p1, 148.0 * np.exp(-5.5 * (tg - 0.5)) + 8.0, 240.0))).sum(1)
    out[:, 2] = (w * np.where(p0, 36.0 * tg + 986.0, np.where(p1, -2.0, -1019.0))).sum(1)
    out[:, 4] = (w * np.where(p0, 63.5, np.where(p1, 49.05, 34.6))).sum(1)
    for i in np.nonzero((ts < 0.5) & (ts + dt > 0.5) | (ts < 1.5) & (ts + dt > 1.5))[0]:
        out[i] = robot_step_average(float(ts[i]), dt)
    return out
