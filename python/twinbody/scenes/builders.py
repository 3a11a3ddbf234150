"""Scenes built in Python (parametric families that do not fit one TOML file)."""
from __future__ import annotations

from ..scene import GROUND, Scene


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
