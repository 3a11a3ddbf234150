"""Exact motion of a simple pendulum released at rest (Jacobi elliptic functions).

Point mass on a massless rod of length l, gravity g, angle th from the downward vertical
(counter-clockwise positive), released at rest from th0 (|th0| < pi). With w0 = sqrt(g / l),
k = sin(|th0| / 2), K = K(k) the complete elliptic integral of the first kind (parameter m = k^2):

    sin(th / 2) = sign(th0) k sn(K - w0 t, k),     period 4 K / w0

(at t = 0, sn(K) = 1 gives th0; the pendulum passes the bottom at t = K / w0). Position
(l sin th, -l cos th), velocity l th' (cos th, sin th), th' = -2 sign(th0) k w0 cn dn / cos(th / 2).
"""
from __future__ import annotations

import numpy as np
from scipy.special import ellipj, ellipk


def solve(t, *, length=1.0, g=9.81, th0=-np.pi / 2):
    t = np.asarray(t, float)
    w0 = np.sqrt(g / length)
    k = np.sin(abs(th0) / 2)
    m = k * k
    K = ellipk(m)
    sn, cn, dn, _ = ellipj(K - w0 * t, m)
    sg = np.sign(th0)
    half = np.arcsin(sg * k * sn)
    th = 2 * half
    thd = -2 * sg * k * w0 * cn * dn / np.cos(half)
    pos = length * np.column_stack([np.sin(th), -np.cos(th)])
    vel = length * thd[:, None] * np.column_stack([np.cos(th), np.sin(th)])
    return th, thd, pos, vel


def period(*, length=1.0, g=9.81, th0=-np.pi / 2) -> float:
    return 4 * ellipk(np.sin(abs(th0) / 2) ** 2) / np.sqrt(g / length)
