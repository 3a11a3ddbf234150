"""An oracle in joint coordinates for imported robots: Pinocchio's articulated-body algorithm
(ABA) and recursive Newton-Euler (RNEA) on the URDF as Pinocchio itself reads it, and scipy's
DOP853 at rtol = atol = 1e-12 on q'' = ABA(q, q', tau(t)).

Independent of twinbody's importers: Pinocchio parses the URDF, builds its own tree and merges
fixed links itself; only the conversions below (Pinocchio's frames to centre-of-mass quantities
in the world) are written here. No twinbody import.
"""
from __future__ import annotations

from dataclasses import dataclass
from importlib.metadata import distribution

import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp

ROBOTS = distribution("example-robot-data").locate_file("cmeel.prefix/share/example-robot-data/robots")
URDF = {"double_pendulum": "double_pendulum_description/urdf/double_pendulum.urdf",
        "ur5": "ur_description/urdf/ur5_robot.urdf",
        "panda": "panda_description/urdf/panda.urdf",
        "solo12": "solo_description/robots/solo12.urdf",
        "talos_reduced": "talos_data/robots/talos_reduced.urdf"}


def urdf_path(name: str) -> str:
    return str(ROBOTS / URDF[name])


def model(name: str, free: bool = False) -> pin.Model:
    path = urdf_path(name)
    return pin.buildModelFromUrdf(path, pin.JointModelFreeFlyer()) if free else pin.buildModelFromUrdf(path)


def joints(m: pin.Model) -> list[tuple[str, int, int, int]]:
    """(name, idx_q, nq, idx_v) of every joint but the universe."""
    return [(m.names[i], m.joints[i].idx_q, m.joints[i].nq, m.joints[i].idx_v) for i in range(1, m.njoints)]


def is_prismatic(m: pin.Model, name: str) -> bool:
    return "JointModelP" in m.joints[m.getJointId(name)].shortname()


def configuration(m: pin.Model, angles: np.ndarray) -> np.ndarray:
    """Pinocchio's q from one angle (or length) per 1-dof joint: continuous joints are (cos, sin)."""
    q = np.zeros(m.nq)
    for name, iq, nq, iv in joints(m):
        q[iq:iq + nq] = [np.cos(angles[iv]), np.sin(angles[iv])] if nq == 2 else angles[iv]
    return q


def com_accelerations(m: pin.Model, d: pin.Data, link_coms: dict[str, np.ndarray]):
    """{link: (centre-of-mass acceleration, angular acceleration), world} after forwardKinematics
    with accelerations; link_coms: a point in each link's frame."""
    out = {}
    for link, c in link_coms.items():
        fr = m.frames[m.getFrameId(link)]
        i = fr.parentJoint
        Rw = d.oMi[i].rotation
        r = fr.placement.act(np.asarray(c, float))   # the point in joint i's frame
        v, a = d.v[i], d.a[i]                         # spatial, joint frame
        w = v.angular
        acc = Rw @ (a.linear + np.cross(a.angular, r) + np.cross(w, v.linear + np.cross(w, r)))
        out[link] = (acc, Rw @ a.angular)
    return out


def joint_wrenches(m: pin.Model, d: pin.Data) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """{joint: (force, moment about the joint origin)} that the parent exerts on the child through
    the joint, world frame, after rnea (data.f is in the joint frame)."""
    out = {}
    for name, *_ in joints(m):
        i = m.getJointId(name)
        R = d.oMi[i].rotation
        out[name] = (R @ d.f[i].linear, R @ d.f[i].angular)
    return out


@dataclass
class Trajectory:
    t: np.ndarray
    q: np.ndarray    # (n, nv): one angle or length per joint (continuous joints unwrapped)
    qd: np.ndarray
    nfev: int


def simulate(m: pin.Model, q0: np.ndarray, v0: np.ndarray, tau, t_out, rtol: float = 1e-12) -> Trajectory:
    """q'' = ABA(q, q', tau(t)) for a fixed-base robot of 1-dof joints, DOP853 at rtol = atol."""
    d = m.createData()
    nv = m.nv

    def f(t, y):
        return np.concatenate([y[nv:], pin.aba(m, d, configuration(m, y[:nv]), y[nv:], tau(t))])

    t_out = np.asarray(t_out, float)
    sol = solve_ivp(f, (t_out[0], t_out[-1]), np.concatenate([q0, v0]), method="DOP853", t_eval=t_out,
                    rtol=rtol, atol=rtol)
    assert sol.success, sol.message
    return Trajectory(sol.t, sol.y[:nv].T, sol.y[nv:].T, sol.nfev)
