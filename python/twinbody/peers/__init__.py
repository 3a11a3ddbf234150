"""Peers: the built-in benchmarks modelled in other multibody codes (MuJoCo, Exudyn, Drake), run
at their own settings, timed and compared with this package's paths (``benchmarks/peers.py``,
``twinbody bench SCENE --peers``). Optional: ``pip install ".[peers]"``.

Each peer module has ``available()`` (its package imports), ``SETTINGS`` (scene name -> the
settings it is run at) and ``build(scene, setting, t_end) -> solve()``; ``run()`` times it. What the
models are: each module's docstring; what they reach: benchmarks/peers.md.

CPU time is the process time around the peer's solve only (the model is built before the clock
starts); outputs are the joint coordinates the comparison reads (``CHANNELS``):

* squeezer, squeezer-testset: the crank angle beta (body K1's absolute angle);
* robot: Z1, GA1, Y2, BE2, AL3 (the joint coordinates of the base, arm and wrist), every 0.05 s.
"""
from __future__ import annotations

import importlib
import statistics
import time
from dataclasses import dataclass, field

import numpy as np

PEERS = ("mujoco", "exudyn", "drake")
# the comparison's channels (studies/profiles.py's notation) per scene, in the order of PeerRun.y's columns
CHANNELS = {
    "squeezer": (("body", "K1", "angle"),),
    "squeezer-testset": (("body", "K1", "angle"),),
    "robot": (("coord", "base", 0), ("coord", "base", 1), ("coord", "arm", 0), ("coord", "arm", 1),
              ("coord", "wrist", 0)),
}
ROBOT_DT_OUT = 0.05  # the robot's output grid (s)


@dataclass
class PeerRun:
    peer: str
    setting: str
    t: np.ndarray            # output times
    y: np.ndarray            # (len(t), len(CHANNELS[scene]))
    cpu: list = field(default_factory=list)  # s, one per repeat
    steps: int | None = None

    @property
    def cpu_median(self) -> float:
        return statistics.median(self.cpu)


def module(peer: str):
    return importlib.import_module(f"{__name__}.{peer}_models")


def available() -> list[str]:
    """The peers whose package is installed."""
    out = []
    for p in PEERS:
        try:
            if module(p).available():
                out.append(p)
        except ImportError:
            pass
    return out


def settings(peer: str, scene: str) -> list:
    return list(module(peer).SETTINGS.get(scene, ()))


def run(peer: str, scene: str, setting, *, repeats: int = 3, t_end: float | None = None) -> PeerRun:
    """The peer at one setting: built once, solved ``repeats`` times (CPU of each solve)."""
    m = module(peer)
    solver = m.build(scene, setting, t_end)
    out = None
    cpu = []
    for _ in range(max(1, repeats)):
        c0 = time.process_time()
        out = solver()
        cpu.append(time.process_time() - c0)
    out.cpu = cpu
    return out


def robot_grid(t_end: float = 2.0) -> np.ndarray:
    n = int(round(t_end / ROBOT_DT_OUT))
    return ROBOT_DT_OUT * np.arange(n + 1)


def end_time(scene: str, t_end: float | None) -> float:
    return float(t_end) if t_end is not None else {"squeezer": 0.5, "squeezer-testset": 0.03, "robot": 2.0}[scene]


# --------------------------------------------------------------------------- the scenes' data
def robot_laws(t: float, phase: int | None = None) -> np.ndarray:
    """The robot's drive values (F1Z, L1Z, F2Y, L2Y = 0, L3X) at t, of the given phase (0: [0, 0.5),
    1: [0.5, 1.5), 2: [1.5, ...); None: the phase t lies in)."""
    if phase is None:
        phase = 0 if t < 0.5 else (1 if t < 1.5 else 2)
    if phase == 0:
        return np.array([6348.0, 673.0 * t - 508.0, 36.0 * t + 986.0, 0.0, 63.5])
    if phase == 1:
        return np.array([4905.0, 148.0 * np.exp(-5.5 * (t - 0.5)) + 8.0, -2.0, 0.0, 49.05])
    return np.array([3462.0, 240.0, -1019.0, 0.0, 34.6])


ROBOT_BREAKS = (0.5, 1.5)
ROBOT_Q0 = np.array([2.25, -0.5236, 0.75, 0.0, 0.0])
ROBOT_MASSES = (250.0, 150.0, 100.0)
ROBOT_INERTIAS = ((90.0, 10.0, 90.0), (13.0, 0.75, 13.0), (4.0, 1.0, 4.3))
ROBOT_L, ROBOT_C, GRAVITY = 0.5, 0.05, 9.81


def robot_step_average(t0: float, h: float) -> np.ndarray:
    """The drive values averaged over [t0, t0 + h] (3-point Gauss-Legendre per law phase, split at
    the law jumps): what a step that holds the force constant should apply."""
    x = np.array([-np.sqrt(0.6), 0.0, np.sqrt(0.6)])
    w = np.array([5.0, 8.0, 5.0]) / 18.0
    cuts = [t0] + [b for b in ROBOT_BREAKS if t0 < b < t0 + h] + [t0 + h]
    acc = np.zeros(5)
    for a, b in zip(cuts[:-1], cuts[1:]):
        ph = 0 if a < 0.5 - 1e-12 else (1 if a < 1.5 - 1e-12 else 2)
        mid, half = 0.5 * (a + b), 0.5 * (b - a)
        for xi, wi in zip(x, w):
            acc += 2 * wi * half * robot_laws(mid + half * xi, ph)
    return acc / h


def planar_scene(name: str):
    """The planar scene's data a peer model needs: bodies, joints split into a spanning tree
    (breadth first from the ground) and loop closures, the spring, the drive torque."""
    from ..scenes.registry import load_scene

    sc = load_scene(name)
    bodies = {b.name: b for b in sc.bodies}
    tree, loops, seen = [], [], {"ground"}
    frontier = ["ground"]
    pending = list(sc.joints)
    while frontier:
        nxt = []
        for parent in frontier:
            for j in list(pending):
                ends = (j.body1, j.body2)
                if parent not in ends:
                    continue
                child = j.body2 if j.body1 == parent else j.body1
                if child in seen:
                    continue
                tree.append((j, parent, child))
                seen.add(child)
                nxt.append(child)
                pending.remove(j)
        frontier = nxt
    loops = pending
    return sc, bodies, tree, loops


def point_of(sc, bodies, body: str, point: str) -> np.ndarray:
    """A named point in the body's frame (ground: the world)."""
    if body == "ground":
        return np.array(sc.ground_points[point], float)
    return np.array(bodies[body].points[point], float)


def world_point(sc, bodies, body: str, point: str) -> np.ndarray:
    p = point_of(sc, bodies, body, point)
    if body == "ground":
        return p
    b = bodies[body]
    c, s = np.cos(b.angle), np.sin(b.angle)
    return np.array(b.position, float) + np.array([[c, -s], [s, c]]) @ p


def squeezer_torque(scene: str, t: float) -> float:
    return 0.033 if (scene == "squeezer-testset" or t < 0.1) else 0.0
