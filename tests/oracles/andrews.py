"""Independent oracle for Andrews' squeezer (7-link planar mechanism).

The minimal-coordinate model of /work/shared/benchmarks/andrews-squeezer.md (Hairer & Wanner,
Solving ODEs II, sec. VII.7; IVP test set problem "andrews"; IFToMM A03):

    q = (beta, Theta, gamma, Phi, delta, Omega, epsilon),   6 multipliers lambda,
    M(q) q'' = f(t, q, q') - G(q)^T lambda,   g(q) = 0,   G = dg/dq.

Solved as the index-1 system

    [M  G^T] [q''   ]   [ f          ]
    [G  0  ] [lambda] = [ -(G q')' q' ]     ((G q')' q' = sum_jk d2g/dq_j dq_k q_j' q_k')

with scipy's solve_ivp (DOP853 by default) at tight tolerance. The constraints and the centres
of mass are sums of terms a*cos(c.q) / a*sin(c.q) with integer vectors c, so their first and
second derivatives are exact (analytic) and evaluated by one small routine (`_TrigMap`).
The drift of g and G q' is measured along every solution (`Solution.g_max`, `Solution.gd_max`).
Plain index-1 integration (baumgarte=0) at rtol 1e-12 drifts to |g| ~ 2e-11 m, |G q'| ~ 8e-11 m/s
over the 0.5 s paper scenario (beta' reaches ~1900 rad/s); the default Baumgarte term
(G q'' = -(G q')' q' - 2a G q' - a^2 g, a = 1000/s, zero on the exact solution) keeps
|g| ~ 1e-14 m and |G q'| ~ 1e-11 m/s and improves the 0.5 s self-convergence
(rtol 1e-12 vs 1e-13: 8e-8 rad -> 2e-9 rad in q). Output times are hit by restarting the
integration (no dense-output interpolation error).

Nothing here imports twinbody: numpy and scipy only.

Joint reactions (`Solution.reactions`) follow the scene-file convention "the force body1 exerts
on body2" for the joints O, F, E23, E34, E36, G, H, A5, A7, B. They come from the multipliers
(lambda[0:2] = force transmitted from the crank chain K1-K2 to K3 at E, lambda[2:4] to K4,
lambda[4:6] to K6) plus Newton's law for each body's centre of mass.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from math import cos, sin, hypot
import numpy as np
from scipy.integrate import solve_ivp

from . import cached

# --------------------------------------------------------------------------- parameters (SI)
m1, m2, m3, m4, m5, m6, m7 = 0.04325, 0.00365, 0.02373, 0.00706, 0.07050, 0.00706, 0.05498
I1, I2, I3, I4, I5, I6, I7 = 2.194e-6, 4.410e-7, 5.255e-6, 5.667e-7, 1.169e-5, 5.667e-7, 1.912e-5
MASSES = np.array([m1, m2, m3, m4, m5, m6, m7])
INERTIAS = np.array([I1, I2, I3, I4, I5, I6, I7])
rr, ra = 0.007, 0.00092
d, da = 0.028, 0.0115
e, ea = 0.02, 0.01421
zf, fa = 0.02, 0.01421
zt = 0.04
ss, sa, sb, sc, sd = 0.035, 0.01874, 0.01043, 0.018, 0.02
ta, tb = 0.02308, 0.00916
u, ua, ub = 0.04, 0.01228, 0.00449
c0, l0 = 4530.0, 0.07785
MOM = 0.033
xa, ya = -0.06934, -0.00227
xb, yb = -0.03635, 0.03273
xc, yc = 0.014, 0.072
GROUND = {"O": (0.0, 0.0), "A": (xa, ya), "B": (xb, yb), "C": (xc, yc)}

BODY_NAMES = ("K1", "K2", "K3", "K4", "K5", "K6", "K7")
ANGLE_NAMES = ("beta", "Theta", "gamma", "Phi", "delta", "Omega", "epsilon")
JOINT_NAMES = ("O", "F", "E23", "E34", "E36", "G", "H", "A5", "A7", "B")

# consistent initial minimal angles, as published (30 digits); all velocities zero
Q0_STR = (
    "-0.0617138900142764496358948458001",
    "0",
    "0.455279819163070380255912382449",
    "0.222668390165885884674473185609",
    "0.487364979543842550225598953530",
    "-0.222668390165885884674473185609",
    "1.23054744454982119249735015568",
)
Q0 = np.array([float(s) for s in Q0_STR])
QD0 = np.zeros(7)

# absolute angles phi = PHI_OF_Q @ q
PHI_OF_Q = np.array([
    [1, 0, 0, 0, 0, 0, 0],   # phi1 = beta
    [1, 1, 0, 0, 0, 0, 0],   # phi2 = beta + Theta
    [0, 0, 1, 0, 0, 0, 0],   # phi3 = gamma
    [0, 0, 0, 1, 1, 0, 0],   # phi4 = Phi + delta
    [0, 0, 0, 0, 1, 0, 0],   # phi5 = delta
    [0, 0, 0, 0, 0, 1, 1],   # phi6 = Omega + epsilon
    [0, 0, 0, 0, 0, 0, 1],   # phi7 = epsilon
], dtype=float)


# --------------------------------------------------------------------------- trig sums
class _TrigMap:
    """y_r(q) = const_r + sum_k a_k trig_k(c_k . q); value, Jacobian and (J' q') exactly."""

    def __init__(self, rows):
        # rows: list of (const, [(coef, "cos"|"sin", angle-index tuple), ...])
        self.const = np.array([r[0] for r in rows], dtype=float)
        coef, is_sin, C, S = [], [], [], []
        for i, (_, terms) in enumerate(rows):
            for a, kind, idx in terms:
                c = np.zeros(7)
                for j in idx:
                    c[j] += 1.0
                coef.append(a)
                is_sin.append(kind == "sin")
                C.append(c)
                row = np.zeros(len(rows))
                row[i] = 1.0
                S.append(row)
        self.coef = np.array(coef)
        self.is_sin = np.array(is_sin)
        self.C = np.array(C)            # (nterms, 7)
        self.S = np.array(S).T          # (nrows, nterms)

    def value(self, q):
        th = self.C @ q
        v = self.coef * np.where(self.is_sin, np.sin(th), np.cos(th))
        return self.const + self.S @ v

    def eval(self, q, qd):
        """(value, Jacobian d y/d q, convective term (dJ/dt) q')."""
        th = self.C @ q
        w = self.C @ qd
        s, c = np.sin(th), np.cos(th)
        trig = np.where(self.is_sin, s, c)              # a*trig
        dtrig = np.where(self.is_sin, c, -s)            # d trig / d th
        val = self.const + self.S @ (self.coef * trig)
        jac = self.S @ ((self.coef * dtrig)[:, None] * self.C)
        conv = self.S @ (-self.coef * trig * w * w)     # d2 trig / d th2 = -trig
        return val, jac, conv


B_, T_, GA, PH, DE, OM, EP = range(7)
_CHAIN_EX = [(rr, "cos", (B_,)), (-d, "cos", (B_, T_))]      # x of E through K1-K2
_CHAIN_EY = [(rr, "sin", (B_,)), (-d, "sin", (B_, T_))]

CONSTRAINTS = _TrigMap([
    (-xb, _CHAIN_EX + [(-ss, "sin", (GA,))]),
    (-yb, _CHAIN_EY + [(ss, "cos", (GA,))]),
    (-xa, _CHAIN_EX + [(-e, "sin", (PH, DE)), (-zt, "cos", (DE,))]),
    (-ya, _CHAIN_EY + [(e, "cos", (PH, DE)), (-zt, "sin", (DE,))]),
    (-xa, _CHAIN_EX + [(-zf, "cos", (OM, EP)), (-u, "sin", (EP,))]),
    (-ya, _CHAIN_EY + [(-zf, "sin", (OM, EP)), (u, "cos", (EP,))]),
])

# centres of mass (x1, y1, ..., x7, y7), then the spring point D (x, y)
COM = _TrigMap([
    (0.0, [(ra, "cos", (B_,))]),
    (0.0, [(ra, "sin", (B_,))]),
    (0.0, [(rr, "cos", (B_,)), (-da, "cos", (B_, T_))]),
    (0.0, [(rr, "sin", (B_,)), (-da, "sin", (B_, T_))]),
    (xb, [(sa, "sin", (GA,)), (sb, "cos", (GA,))]),
    (yb, [(-sa, "cos", (GA,)), (sb, "sin", (GA,))]),
    (xa, [(zt, "cos", (DE,)), (e - ea, "sin", (PH, DE))]),
    (ya, [(zt, "sin", (DE,)), (-(e - ea), "cos", (PH, DE))]),
    (xa, [(ta, "cos", (DE,)), (-tb, "sin", (DE,))]),
    (ya, [(ta, "sin", (DE,)), (tb, "cos", (DE,))]),
    (xa, [(u, "sin", (EP,)), (zf - fa, "cos", (OM, EP))]),
    (ya, [(-u, "cos", (EP,)), (zf - fa, "sin", (OM, EP))]),
    (xa, [(ua, "sin", (EP,)), (-ub, "cos", (EP,))]),
    (ya, [(-ua, "cos", (EP,)), (-ub, "sin", (EP,))]),
])
SPRING_D = _TrigMap([
    (xb, [(sd, "cos", (GA,)), (sc, "sin", (GA,))]),
    (yb, [(sd, "sin", (GA,)), (-sc, "cos", (GA,))]),
])

# world positions of the joint points (on the constraint manifold), for moment checks
JOINT_POINTS = _TrigMap([
    (0.0, [(rr, "cos", (B_,))]), (0.0, [(rr, "sin", (B_,))]),                 # F
    (0.0, _CHAIN_EX), (0.0, _CHAIN_EY),                                        # E (via K1-K2)
    (xa, [(zt, "cos", (DE,))]), (ya, [(zt, "sin", (DE,))]),                    # G
    (xa, [(u, "sin", (EP,))]), (ya, [(-u, "cos", (EP,))]),                     # H
])


# --------------------------------------------------------------------------- model
def mass_matrix(q):
    """The published symmetric 7x7 mass matrix M(q)."""
    T, P, O = float(q[1]), float(q[3]), float(q[5])
    ef, zf_ = e - ea, zf - fa
    M = np.zeros((7, 7))
    M[0, 0] = m1 * ra**2 + m2 * (rr**2 - 2 * da * rr * cos(T) + da**2) + I1 + I2
    M[1, 0] = M[0, 1] = m2 * (da**2 - da * rr * cos(T)) + I2
    M[1, 1] = m2 * da**2 + I2
    M[2, 2] = m3 * (sa**2 + sb**2) + I3
    M[3, 3] = m4 * ef**2 + I4
    M[4, 3] = M[3, 4] = m4 * (ef**2 + zt * ef * sin(P)) + I4
    M[4, 4] = m4 * (zt**2 + 2 * zt * ef * sin(P) + ef**2) + m5 * (ta**2 + tb**2) + I4 + I5
    M[5, 5] = m6 * zf_**2 + I6
    M[6, 5] = M[5, 6] = m6 * (zf_**2 - u * zf_ * sin(O)) + I6
    M[6, 6] = m6 * (zf_**2 - 2 * u * zf_ * sin(O) + u**2) + m7 * (ua**2 + ub**2) + I6 + I7
    return M


def spring(q):
    """(L, force on D (fx, fy), D) with F = -c0 (L - l0) / L, f = F (D - C)."""
    g = float(q[2])
    cg, sg = cos(g), sin(g)
    D = (xb + sd * cg + sc * sg, yb + sd * sg - sc * cg)
    dx, dy = D[0] - xc, D[1] - yc
    L = hypot(dx, dy)
    F = -c0 * (L - l0) / L
    return L, np.array([F * dx, F * dy]), np.array(D)


def forces(q, qd, mom):
    """The published right-hand side f(q, q') with drive torque mom."""
    b, T, g, P, de, O, ep = q.tolist()
    bd, Td, gd, Pd, ded, Od, epd = qd.tolist()
    ef, zf_ = e - ea, zf - fa
    _, (fx, fy), _ = spring(q)
    fx, fy = float(fx), float(fy)
    f = np.empty(7)
    f[0] = mom - m2 * da * rr * Td * (Td + 2 * bd) * sin(T)
    f[1] = m2 * da * rr * bd**2 * sin(T)
    f[2] = fx * (sc * cos(g) - sd * sin(g)) + fy * (sd * cos(g) + sc * sin(g))
    f[3] = m4 * zt * ef * ded**2 * cos(P)
    f[4] = -m4 * zt * ef * Pd * (Pd + 2 * ded) * cos(P)
    f[5] = -m6 * u * zf_ * epd**2 * cos(O)
    f[6] = m6 * u * zf_ * Od * (Od + 2 * epd) * cos(O)
    return f


def accelerations(q, qd, mom, baumgarte=0.0):
    """Solve the index-1 system: returns (q'', lambda).

    baumgarte = a > 0 replaces G q'' = -(G q')' q' by G q'' = -(G q')' q' - 2 a G q' - a^2 g
    (same exact solution; drift off the manifold is damped with rate a)."""
    M = mass_matrix(q)
    gv, G, conv = CONSTRAINTS.eval(q, qd)
    if baumgarte:
        conv = conv + 2.0 * baumgarte * (G @ qd) + baumgarte**2 * gv
    A = np.zeros((13, 13))
    A[:7, :7] = M
    A[:7, 7:] = G.T
    A[7:, :7] = G
    rhs = np.concatenate([forces(q, qd, mom), -conv])
    x = np.linalg.solve(A, rhs)
    return x[:7], x[7:]


def _torque_law(torque, switch_off):
    tau = torque if callable(torque) else (lambda t, c=float(torque): c)
    if switch_off is None:
        return tau
    return lambda t: tau(t) if t <= switch_off else 0.0


# --------------------------------------------------------------------------- solution
@dataclass
class Solution:
    t: np.ndarray                    # (n,)
    q: np.ndarray                    # (n, 7) minimal angles
    qd: np.ndarray                   # (n, 7)
    qdd: np.ndarray                  # (n, 7)
    lam: np.ndarray                  # (n, 6) multipliers
    phi: np.ndarray                  # (n, 7) absolute angles of K1..K7
    omega: np.ndarray                # (n, 7) absolute angular velocities
    alpha: np.ndarray                # (n, 7) absolute angular accelerations
    com: np.ndarray                  # (n, 7, 2) centres of mass
    com_velocity: np.ndarray         # (n, 7, 2)
    com_acceleration: np.ndarray     # (n, 7, 2)
    torque: np.ndarray               # (n,) drive torque applied at the output times
    spring_length: np.ndarray        # (n,)
    spring_force: np.ndarray         # (n,) magnitude c0 |L - l0|
    spring_force_on_D: np.ndarray    # (n, 2)
    kinetic_energy: np.ndarray       # (n,) 1/2 q'^T M q'
    potential_energy: np.ndarray     # (n,) 1/2 c0 (L - l0)^2
    drive_work: np.ndarray           # (n,) integral of torque * beta'
    reactions: dict = field(default_factory=dict)   # joint name -> (n, 2), force body1 on body2
    g_max: float = 0.0               # max |g(q)| over the outputs
    gd_max: float = 0.0              # max |G q'| over the outputs
    nfev: int = 0

    @property
    def total_energy(self):
        return self.kinetic_energy + self.potential_energy

    @property
    def energy_balance(self):
        """KE + PE - drive work: constant for an exact solution."""
        return self.kinetic_energy + self.potential_energy - self.drive_work

    def __getitem__(self, key):      # dict-like access
        return getattr(self, key)


def _rhs(tau, baumgarte=0.0):
    def rhs(t, y):
        q, qd = y[:7], y[7:14]
        mom = tau(t)
        qdd, _ = accelerations(q, qd, mom, baumgarte)
        return np.concatenate([qd, qdd, [mom * qd[0]]])
    return rhs


def _integrate(rhs, t0, y0, t_out, rtol, atol, method):
    """Integrate from t0, returning the states at t_out (sorted, >= t0) and the end state.

    Each output point is hit by a step boundary (integration restarted there), so no dense-output
    interpolation error enters the results."""
    ys, nfev, t, y = [], 0, t0, y0
    for tk in t_out:
        if tk > t:
            r = solve_ivp(rhs, (t, tk), y, method=method, rtol=rtol, atol=atol)
            if not r.success:
                raise RuntimeError(r.message)
            nfev += r.nfev
            t, y = tk, r.y[:, -1]
        ys.append(y.copy())
    return ys, t, y, nfev


def _post(t_eval, Y, taus, nfev):
    n = len(t_eval)
    q, qd, W = Y[:, :7], Y[:, 7:14], Y[:, 14]
    qdd, lam = np.empty((n, 7)), np.empty((n, 6))
    com, comv, coma = np.empty((n, 7, 2)), np.empty((n, 7, 2)), np.empty((n, 7, 2))
    L, fD, ke, gres, gdres = (np.empty(n), np.empty((n, 2)), np.empty(n), np.empty(n),
                              np.empty(n))
    for k in range(n):
        qdd[k], lam[k] = accelerations(q[k], qd[k], taus[k])
        gv, G, _ = CONSTRAINTS.eval(q[k], qd[k])
        gres[k] = np.max(np.abs(gv))
        gdres[k] = np.max(np.abs(G @ qd[k]))
        p, J, conv = COM.eval(q[k], qd[k])
        com[k] = p.reshape(7, 2)
        comv[k] = (J @ qd[k]).reshape(7, 2)
        coma[k] = (J @ qdd[k] + conv).reshape(7, 2)
        L[k], fD[k], _ = spring(q[k])
        ke[k] = 0.5 * qd[k] @ mass_matrix(q[k]) @ qd[k]
    ma = MASSES[None, :, None] * coma            # (n, 7, 2)
    F34, F36 = lam[:, 2:4], lam[:, 4:6]
    F23 = lam[:, 0:2] + F34 + F36
    FF = ma[:, 1] + F23                          # K1 on K2
    FO = ma[:, 0] + FF                           # ground on K1
    FB = ma[:, 2] - lam[:, 0:2] - fD             # ground on K3
    FG = F34 - ma[:, 3]                          # K4 on K5
    FA5 = ma[:, 4] - FG                          # ground on K5
    FH = F36 - ma[:, 5]                          # K6 on K7
    FA7 = ma[:, 6] - FH                          # ground on K7
    reactions = {"O": FO, "F": FF, "E23": F23, "E34": F34, "E36": F36, "G": FG, "H": FH,
                 "A5": FA5, "A7": FA7, "B": FB}
    return Solution(
        t=np.asarray(t_eval, float), q=q, qd=qd, qdd=qdd, lam=lam,
        phi=q @ PHI_OF_Q.T, omega=qd @ PHI_OF_Q.T, alpha=qdd @ PHI_OF_Q.T,
        com=com, com_velocity=comv, com_acceleration=coma, torque=np.asarray(taus, float),
        spring_length=L, spring_force=c0 * np.abs(L - l0), spring_force_on_D=fD,
        kinetic_energy=ke, potential_energy=0.5 * c0 * (L - l0) ** 2, drive_work=W,
        reactions=reactions, g_max=float(gres.max()), gd_max=float(gdres.max()), nfev=nfev)


@cached
def solve(t_eval, torque=MOM, switch_off=None, rtol=1e-12, atol=1e-14, method="DOP853",
          baumgarte=1000.0, q0=None):
    """Integrate from the consistent rest state at t = 0 and report at the times t_eval (>= 0).

    torque: a number or a callable of t (N m, on K1, reaction on ground).
    switch_off: if given, the torque is zero for t > switch_off; the integration is restarted
    exactly at switch_off (values reported at t == switch_off use the torque still on).
    baumgarte: stabilisation rate a (1/s) of the acceleration-level constraint (0 = plain index-1
    system); the default 1000 keeps |g| ~ 1e-14 and improves the long-run accuracy.
    q0: other consistent initial angles (e.g. `consistent_angles(-0.061994)`), velocities zero.
    Returns a `Solution` (attribute or dict-like access).
    """
    t_eval = np.atleast_1d(np.asarray(t_eval, dtype=float))
    if np.any(t_eval < 0) or np.any(np.diff(t_eval) < 0):
        raise ValueError("t_eval must be sorted and >= 0")
    tau = _torque_law(torque, switch_off)
    y0 = np.concatenate([Q0 if q0 is None else np.asarray(q0, float), QD0, [0.0]])
    atol_v = np.full(15, atol)
    if switch_off is None:
        ys, _, _, nfev = _integrate(_rhs(tau, baumgarte), 0.0, y0, t_eval, rtol, atol_v, method)
    else:
        first, second = t_eval[t_eval <= switch_off], t_eval[t_eval > switch_off]
        on = _torque_law(torque, None)
        ys1, t1, y1, n1 = _integrate(_rhs(on, baumgarte), 0.0, y0, list(first) + [switch_off],
                                     rtol, atol_v, method)
        ys2, _, _, n2 = _integrate(_rhs(lambda t: 0.0, baumgarte), t1, y1, second, rtol, atol_v, method)
        ys, nfev = ys1[:-1] + ys2, n1 + n2
    taus = [tau(t) for t in t_eval]
    return _post(t_eval, np.array(ys), taus, nfev)


def initial_state():
    """(q0, q'0) at t = 0 from the published 30-digit consistent angles."""
    return Q0.copy(), QD0.copy()


def consistent_angles(beta, guess=None, tol=1e-15, maxiter=50):
    """The 7 minimal angles with the given beta that satisfy g(q) = 0 (Newton on the other six,
    starting from `guess`, default the published initial angles)."""
    q = np.array(Q0 if guess is None else guess, dtype=float)
    q[0] = beta
    for _ in range(maxiter):
        gv, G, _ = CONSTRAINTS.eval(q, np.zeros(7))
        dq = np.linalg.solve(G[:, 1:], -gv)
        q[1:] += dq
        if np.max(np.abs(dq)) < tol:
            break
    else:
        raise RuntimeError("consistent_angles: Newton did not converge")
    return q


def joint_point_positions(q):
    """World positions of the joint points F, E, G, H on the manifold (dict name -> (2,))."""
    p = JOINT_POINTS.value(q).reshape(4, 2)
    return {"F": p[0], "E": p[1], "G": p[2], "H": p[3]}
