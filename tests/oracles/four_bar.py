"""The N-four-bar mechanism on its physical branch, as a 1-DOF system (an independent oracle).

With every link rigid and every loop a parallelogram, all vertical links keep one angle th (from
+x, counter-clockwise) and the horizontal links translate with their tops. From the mechanism's
energies (slender uniform links of length l = 1 m and mass m = 1 kg, N + 1 vertical, N horizontal):

    T = 1/2 I th'^2,  I = (N + 1) m l^2 / 3 + N m l^2       (verticals about their pivots; the
                                                              horizontal links move at l |th'|)
    V = K sin th,     K = g ((N + 1) m l / 2 + N m l)       (centres of mass at l/2 sin th, l sin th)

Lagrange's equation: I th'' = -K cos th. B0 (V0's top) = l (cos th, sin th). Integrated by scipy's
DOP853 at rtol 1e-12 from th = pi/2, th' = -v_B0 / l. At th = 0 and pi (all links along the ground
line) the full mechanism is singular, but this equation is regular there: it is the branch the
mechanism keeps when nothing breaks its symmetry.
"""
from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from . import cached


def constants(n: int = 40, g: float = 9.81):
    I = (n + 1) / 3.0 + n
    K = g * ((n + 1) * 0.5 + n)
    return I, K


@cached
def solve(t, *, n: int = 40, g: float = 9.81, speed: float = 1.0):
    t = np.asarray(t, float)
    I, K = constants(n, g)
    sol = solve_ivp(lambda _, x: [x[1], -K * np.cos(x[0]) / I], (0.0, float(t[-1])), [np.pi / 2, -speed],
                    method="DOP853", rtol=1e-12, atol=1e-12, t_eval=t, dense_output=False)
    th, thd = sol.y
    B0 = np.column_stack([np.cos(th), np.sin(th)])
    return th, thd, B0


def energy(th, thd, *, n: int = 40, g: float = 9.81):
    I, K = constants(n, g)
    return 0.5 * I * thd ** 2 + K * np.sin(th)


def b0_of(res) -> np.ndarray:
    """B0 (V0's top, m) of a four-bar-chain Result of either path, per output time."""
    v0 = res.body("V0")
    return v0.position + 0.5 * np.column_stack([np.cos(v0.angle), np.sin(v0.angle)])


def branch_spread(res, n: int = 40) -> np.ndarray:
    """Per output time, the largest difference (rad) between the unwrapped angles of the vertical
    links V0..Vn and V0's: 0 on the physical branch (all vertical links parallel)."""
    a0 = np.unwrap(res.body("V0").angle)
    return np.max([np.abs(np.unwrap(res.body(f"V{k}").angle) - a0) for k in range(n + 1)], axis=0)


def passages(angle) -> int:
    """Number of passages of the horizontal (singular) position: crossings of a multiple of pi by
    the unwrapped angle of the vertical links (rad)."""
    return int(np.sum(np.diff(np.floor(np.unwrap(angle) / np.pi)) != 0))


def passage_times(th, t) -> np.ndarray:
    """Times of those passages (linear interpolation between the samples t of th)."""
    i = np.nonzero(np.diff(np.floor(th / np.pi)) != 0)[0]
    c = np.pi * np.maximum(np.floor(th[i] / np.pi), np.floor(th[i + 1] / np.pi))  # the multiple crossed
    return t[i] + (c - th[i]) / (th[i + 1] - th[i]) * (t[i + 1] - t[i])


SINGULAR_SIN = 0.05  # |sin th| below this: within 2.9 deg of the horizontal (singular) position


def near_singular(th) -> np.ndarray:
    """True where the vertical links are within 2.9 deg of the horizontal position (th in rad)."""
    return np.abs(np.sin(th)) < SINGULAR_SIN
