"""Scenes built in Python (parametric families that do not fit one TOML file).

``chain-N`` (any N >= 1) is a built-in scene name resolved by :func:`twinbody.load_scene` through
:func:`chain_scene`; ``four-bar-chain.toml`` is written by :func:`four_bar_chain` (through
tools/derive_four_bar_chain.py, which also checks the committed file). The squeezer's variants
(scenes.registry.stiff_squeezer) start from its file.
"""
from __future__ import annotations

import math
import re

from .elements import GROUND
from .scene import Scene

CHAIN_NAME = re.compile(r"^chain-([1-9][0-9]*)$")


def chain_scene(n: int, *, link_length: float = 0.1, mass: float = 0.1, gravity: float = 9.81,
                t_end: float = 1.0) -> Scene:
    """A planar chain of ``n`` uniform rods joined end to end by revolute joints, the first one
    pinned to the ground at the origin, released at rest in a horizontal line under gravity (-y).

    Link i (``L0``, ``L1``, ...) has its centre at ((i + 1/2) l, 0), mass ``mass`` and inertia
    m l^2 / 12 about its centre; joints ``J0`` (ground - L0) and ``J<i>`` (L<i-1> - L<i>).
    n bodies, n joints, 2n constraint rows, n degrees of freedom."""
    if n < 1:
        raise ValueError(f"a chain needs at least one link, got n = {n!r}")
    l = float(link_length)
    s = Scene(f"chain-{n}", gravity=[0.0, -float(gravity)], t_end=t_end,
              description=f"planar chain of {n} rods ({l:g} m, {mass:g} kg) pinned at the origin, released horizontal")
    s.add_ground_point("O", [0.0, 0.0])
    half = 0.5 * l
    for i in range(n):
        s.add_body(f"L{i}", mass=float(mass), inertia=float(mass) * l * l / 12.0, position=[(i + 0.5) * l, 0.0],
                   points={"a": [-half, 0.0], "b": [half, 0.0]})
    s.add_revolute("J0", GROUND, "O", "L0", "a")
    for i in range(1, n):
        s.add_revolute(f"J{i}", f"L{i - 1}", "b", f"L{i}", "a")
    return s


def four_bar_chain(n: int = 40, *, gravity: float = 9.81, speed: float = 1.0, t_end: float = 20.0) -> Scene:
    """The N-four-bar mechanism: 2N + 1 uniform slender links of 1 m and 1 kg (inertia 1/12 kg m^2
    about the centre): N + 1 vertical links ``V0``..``VN`` pivoted on the ground at (k, 0) (joints
    ``O0``..``ON``), their tops joined by N horizontal links ``H0``..``H(N-1)`` from (k, 1) to
    (k + 1, 1) (joints ``L<k>``: H_k's left end on V_k's top, ``R<k>``: H_k's right end on
    V_(k+1)'s top). Gravity along -y. At t = 0 the vertical links stand vertical and rotate at
    -speed rad/s (clockwise), the horizontal links translate at ``speed`` m/s along +x: V0's top B0
    = (0, 1) moves at ``speed`` along +x.

    Each link's body x axis runs along the link (vertical links at angle pi/2), points ``a`` (x =
    -1/2) and ``b`` (x = +1/2). 2N + 1 bodies (6N + 3 coordinates), 3N + 1 joints (6N + 2 rows):
    Grubler's count 1. Where the vertical links lie along the ground line (angle 0 or pi) all links
    are collinear, the Jacobian loses N ranks and the mobility jumps from 1 to N + 1."""
    if n < 1:
        raise ValueError(f"a four-bar chain needs at least one loop, got n = {n!r}")
    w = -float(speed)  # rad/s of the vertical links (B0 at radius 1 moves at speed along +x)
    s = Scene("four-bar-chain" if n == 40 else f"four-bar-chain-{n}", gravity=[0.0, -float(gravity)],
              t_end=float(t_end), output_interval=0.01,
              description=f"N-four-bar mechanism, N = {n}: {2 * n + 1} links, singular where it passes the "
                          "horizontal position")
    pts = {"a": [-0.5, 0.0], "b": [0.5, 0.0]}
    for k in range(n + 1):
        s.add_ground_point(f"O{k}", [float(k), 0.0])
    for k in range(n + 1):
        s.add_body(f"V{k}", mass=1.0, inertia=1.0 / 12.0, position=[float(k), 0.5], angle=math.pi / 2,
                   velocity=[-0.5 * w, 0.0], angular_velocity=w, points=pts)
    for k in range(n):
        s.add_body(f"H{k}", mass=1.0, inertia=1.0 / 12.0, position=[k + 0.5, 1.0], angle=0.0,
                   velocity=[-w, 0.0], angular_velocity=0.0, points=pts)
    for k in range(n + 1):
        s.add_revolute(f"O{k}", GROUND, f"O{k}", f"V{k}", "a")
    for k in range(n):
        s.add_revolute(f"L{k}", f"V{k}", "b", f"H{k}", "a")
        s.add_revolute(f"R{k}", f"V{k + 1}", "b", f"H{k}", "b")
    return s


SQUEEZER_SPRING_LENGTH = 0.052672516  # m: the squeezer's spring length at t = 0 (tests/test_scene_files_derived.py)
