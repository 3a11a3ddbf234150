"""Independent oracle for the spatial robot manipulator (paper "Benchmark Problem 2").

The minimal-coordinate model of /work/shared/benchmarks/spatial-robot.md ("robot after
Schiehlen", Gekeler; Multibody Systems Handbook): 3 rigid bodies, 5 joint coordinates

    q = (Z1, GA1, Y2, BE2, AL3),        M(q) q'' = Q(t, q) - c(q, q').

Geometry (world frame, gravity 9.81 m/s^2 along -z; Rx, Ry, Rz elementary rotations):

    body 1 (column)  r1 = (0, 0, Z1),               R1 = Rz(GA1)
    body 2 (arm)     r2 = r1 + R1 (0, Y2, 0),       R2 = Rz(GA1) Ry(BE2)
    joint point      P  = r1 + R1 (0, Y2 + L, 0)
    body 3 (hand)    r3 = P + R3 (0, C, 0),          R3 = R2 Rx(AL3)

with L = 0.5 m, C = 0.05 m, masses 250, 150, 100 kg and principal inertias about each centre of
mass in the body's own frame (90, 10, 90), (13, 0.75, 13), (4, 1, 4.3) kg m^2.

Equations of motion (Kane / Lagrange, hand-derived, exact). With the unit vectors
e_z, n = R1 e_x = (cos GA1, sin GA1, 0), u = R1 e_y = (-sin GA1, cos GA1, 0) (= R2 e_y),
a = R2 e_x and s = R3 e_y, the angular velocities are w1 = GA1' e_z, w2 = w1 + BE2' u,
w3 = w2 + AL3' a (these equal vee(R_i' R_i^T)), and the velocity Jacobians are

    Jv1 = [e_z, 0, 0, 0, 0]          Jw1 = [0, e_z, 0, 0, 0]
    Jv2 = [e_z, -Y2 n, u, 0, 0]      Jw2 = [0, e_z, 0, u, 0]
    JvP = [e_z, -(Y2+L) n, u, 0, 0]  Jw3 = [0, e_z, 0, u, a]
    Jv3 = JvP + C Jw3 x s  (column by column).

The velocity-product ("bias", q'' = 0) accelerations follow from u' = w1 x u, a' = w2 x a,
s' = w3 x s, n' = GA1' u:

    alpha1_b = 0,  alpha2_b = -GA1' BE2' n,  alpha3_b = alpha2_b + AL3' (w2 x a)
    a1_b = 0,  a2_b = -2 Y2' GA1' n - Y2 GA1'^2 u,  aP_b = -2 Y2' GA1' n - (Y2+L) GA1'^2 u
    a3_b = aP_b + C (alpha3_b x s + w3 x (w3 x s)),

so that  M = sum_i m_i Jv_i^T Jv_i + Jw_i^T I_i^W Jw_i  (I_i^W = R_i diag(I_i) R_i^T) and
c = sum_i m_i Jv_i^T a_i_b + Jw_i^T (I_i^W alpha_i_b + w_i x I_i^W w_i).

Generalized forces. Gravity: Q_g = -dV/dq with V = g (m1 z1 + m2 z2 + m3 z3)
= g (500 Z1 + m3 C sin AL3 cos BE2), i.e. Q_g = (-500 g, 0, 0, m3 g C sin AL3 sin BE2,
-m3 g C cos AL3 cos BE2). Actuators, Q_act = (F1Z, L1Z, F2Y, L2Y = 0, L3X), because each
coordinate is exactly the joint displacement / rotation along / about the actuated axis
(virtual power of each action-reaction pair = actuator value x coordinate rate):
  * F1Z along e_z, ground on body 1 (the ground does not move): power F1Z e_z.v1 = F1Z Z1'.
  * L1Z about e_z, ground on body 1: power L1Z e_z.w1 = L1Z GA1'.
  * F2Y along body 1's y axis u, body 1 on body 2, applied at a point on that axis (r2 is on
    it): power F2Y u.(v2 - v1(r2)); v2 - v1(r2) = Y2' u (v2 = Z1' e_z + Y2' u + GA1' e_z x Y2 u,
    v1(r2) = Z1' e_z + GA1' e_z x Y2 u), so the power is F2Y Y2'.
  * L2Y about u (body 1 -> body 2) would give L2Y u.(w2 - w1) = L2Y BE2'; it is zero.
    BE2 rotates about body 1's y axis, which is also body 2's y axis (Ry(BE2) keeps e_y).
  * L3X about a = R2 e_x (body 2 on body 3): power L3X a.(w3 - w2) = L3X AL3'
    (Rx(AL3) keeps body 2's x axis, so a is both body 2's and body 3's x axis).
(tests/test_oracle_robot.py re-checks these powers from the positions and rotation matrices.)

Drive laws (`drive_laws`): piecewise in t with jumps at 0.5 s and 1.5 s; the table's intervals
are closed on the left, so a value reported *at* a breakpoint uses the new law (right limit);
`drive_laws(t, left=True)` gives the left limits. The integration is restarted exactly at the
breakpoints and at every output time (no dense-output interpolation error); each segment uses
its own law, so the jumps are resolved exactly. The actuator work W = int Q_act . q' dt is an
extra ODE state.

Outputs (`Solution`): joint coordinates and rates, every body's centre-of-mass position,
velocity and acceleration, rotation matrix, angular velocity and acceleration (world), the joint
point P, actuator values, energies, and the load of the ground on the robot:
    ground_force  = sum_i m_i (a_i + g e_z)
    ground_moment = sum_i r_i x m_i (a_i + g e_z) + I_i^W alpha_i + w_i x I_i^W w_i   (about O)
(Newton-Euler for the whole robot: the ground acts only through the base joint and its two
actuators). Their split into actuator part (F1Z e_z, L1Z e_z; F1Z acts along the z axis, so its
moment about O is zero) and constraint reaction of the cylindrical base joint is
`base_reaction_force` / `base_reaction_moment`; the reaction has no z component (force) and
no z component (moment), which holds identically in this model.

Nothing here imports twinbody: numpy and scipy only.
"""
from __future__ import annotations

from dataclasses import dataclass
from math import cos, sin, exp
import numpy as np
from scipy.integrate import solve_ivp

from . import cached

# --------------------------------------------------------------------------- parameters (SI)
G = 9.81
L = 0.50
C = 0.05
MASSES = np.array([250.0, 150.0, 100.0])
INERTIAS = np.array([[90.0, 10.0, 90.0],      # principal, about the CoM, body frame (xx, yy, zz)
                     [13.0, 0.75, 13.0],
                     [4.0, 1.0, 4.3]])
M_TOTAL = float(MASSES.sum())

COORD_NAMES = ("Z1", "GA1", "Y2", "BE2", "AL3")
ACTUATOR_NAMES = ("F1Z", "L1Z", "F2Y", "L2Y", "L3X")   # same order as q: Q_act = drive_laws(t)
BODY_NAMES = ("column", "arm", "hand")
BREAKPOINTS = (0.5, 1.5)
T_END = 2.0

Q0 = np.array([2.25, -0.5236, 0.75, 0.0, 0.0])
QD0 = np.zeros(5)

EZ = np.array([0.0, 0.0, 1.0])


# --------------------------------------------------------------------------- drive laws
def _phase(t, left=False):
    if left:
        return 0 if t <= 0.5 else (1 if t <= 1.5 else 2)
    return 0 if t < 0.5 else (1 if t < 1.5 else 2)


def _law(phase, t):
    """Actuator values (F1Z, L1Z, F2Y, L2Y, L3X) of one phase (0, 1, 2) at time t."""
    if phase == 0:
        return np.array([6348.0, 673.0 * t - 508.0, 36.0 * t + 986.0, 0.0, 63.5])
    if phase == 1:
        return np.array([4905.0, 148.0 * exp(-5.5 * (t - 0.5)) + 8.0, -2.0, 0.0, 49.05])
    return np.array([3462.0, 240.0, -1019.0, 0.0, 34.6])


def drive_laws(t, left=False):
    """Actuator values in the order ACTUATOR_NAMES = (F1Z, L1Z, F2Y, L2Y, L3X) (N, N m).

    t: scalar -> (5,), array -> (n, 5). At t = 0.5 and 1.5 the new law applies (the table's
    intervals are [0, 0.5), [0.5, 1.5), [1.5, 2]); left=True returns the left limits there.
    The last law is continued for t > 2 (the benchmark ends at 2 s); t < 0 is an error."""
    ts = np.asarray(t, dtype=float)
    if np.any(ts < 0):
        raise ValueError("drive laws are defined for t >= 0")
    if ts.ndim == 0:
        tt = float(ts)
        return _law(_phase(tt, left), tt)
    return np.array([_law(_phase(float(tt), left), float(tt)) for tt in ts.ravel()]).reshape(
        ts.shape + (5,))


# --------------------------------------------------------------------------- kinematics
def _rx(a):
    c, s = cos(a), sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _ry(a):
    c, s = cos(a), sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rz(a):
    c, s = cos(a), sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotations(q):
    """(R1, R2, R3), shape (3, 3, 3)."""
    _, ga, _, be, al = (float(x) for x in q)
    R1 = _rz(ga)
    R2 = R1 @ _ry(be)
    R3 = R2 @ _rx(al)
    return np.array([R1, R2, R3])


def kinematics(q, qd, qdd=None):
    """Exact kinematics of the three centres of mass and the joint point P.

    Returns a dict with
      r (3,3), v (3,3), a (3,3): CoM position / velocity / acceleration of body i in row i,
      R (3,3,3): rotation matrices, w (3,3): angular velocities (world), alpha (3,3): angular
      accelerations (world), P, vP, aP (3,): the joint point between body 2 and body 3,
      Jv, Jw (3,3,5): translational / angular velocity Jacobians (v_i = Jv[i] q'),
      JP (3,5), a_bias, alpha_bias (3,3), aP_bias (3,): the accelerations for q'' = 0,
      I_world (3,3,3): inertia tensors about the CoMs in world axes.
    If qdd is None the accelerations a, alpha, aP are the bias terms (q'' = 0)."""
    q = np.asarray(q, dtype=float)
    qd = np.asarray(qd, dtype=float)
    Z1, ga, Y2, be, al = q.tolist()
    Z1d, gad, Y2d, bed, ald = qd.tolist()
    R = rotations(q)
    n = R[0][:, 0].copy()                     # body-1 x axis
    u = R[0][:, 1].copy()                     # body-1 y axis (= body-2 y axis)
    ax = R[1][:, 0].copy()                    # body-2 x axis (= body-3 x axis)
    s = R[2][:, 1].copy()                     # body-3 y axis

    r1 = np.array([0.0, 0.0, Z1])
    r2 = r1 + Y2 * u
    P = r1 + (Y2 + L) * u
    r3 = P + C * s

    Jw = np.zeros((3, 3, 5))
    Jw[0][:, 1] = EZ
    Jw[1][:, 1] = EZ
    Jw[1][:, 3] = u
    Jw[2][:, 1] = EZ
    Jw[2][:, 3] = u
    Jw[2][:, 4] = ax

    Jv = np.zeros((3, 3, 5))
    Jv[0][:, 0] = EZ
    Jv[1][:, 0] = EZ
    Jv[1][:, 1] = -Y2 * n
    Jv[1][:, 2] = u
    JP = np.zeros((3, 5))
    JP[:, 0] = EZ
    JP[:, 1] = -(Y2 + L) * n
    JP[:, 2] = u
    Jv[2] = JP + C * np.cross(Jw[2].T, s).T

    w = Jw @ qd                               # (3, 3)
    v = Jv @ qd
    vP = JP @ qd

    alpha_b = np.zeros((3, 3))
    alpha_b[1] = -gad * bed * n
    alpha_b[2] = alpha_b[1] + ald * np.cross(w[1], ax)
    aP_b = -2.0 * Y2d * gad * n - (Y2 + L) * gad**2 * u
    a_b = np.zeros((3, 3))
    a_b[1] = -2.0 * Y2d * gad * n - Y2 * gad**2 * u
    a_b[2] = aP_b + C * (np.cross(alpha_b[2], s) + np.cross(w[2], np.cross(w[2], s)))

    if qdd is None:
        a, alpha, aP = a_b.copy(), alpha_b.copy(), aP_b.copy()
    else:
        qdd = np.asarray(qdd, dtype=float)
        a = Jv @ qdd + a_b
        alpha = Jw @ qdd + alpha_b
        aP = JP @ qdd + aP_b

    I_world = np.array([R[i] @ np.diag(INERTIAS[i]) @ R[i].T for i in range(3)])
    return dict(r=np.array([r1, r2, r3]), v=v, a=a, R=R, w=w, alpha=alpha, P=P, vP=vP, aP=aP,
                Jv=Jv, Jw=Jw, JP=JP, a_bias=a_b, alpha_bias=alpha_b, aP_bias=aP_b,
                I_world=I_world)


# --------------------------------------------------------------------------- dynamics
def _mass_and_bias(k):
    M = np.zeros((5, 5))
    c = np.zeros(5)
    for i in range(3):
        Jv, Jw, I = k["Jv"][i], k["Jw"][i], k["I_world"][i]
        w = k["w"][i]
        M += MASSES[i] * Jv.T @ Jv + Jw.T @ I @ Jw
        c += MASSES[i] * Jv.T @ k["a_bias"][i] + Jw.T @ (I @ k["alpha_bias"][i]
                                                          + np.cross(w, I @ w))
    return 0.5 * (M + M.T), c


def mass_matrix(q):
    """M(q), 5x5 symmetric positive definite."""
    return _mass_and_bias(kinematics(q, np.zeros(5)))[0]


def bias_forces(q, qd):
    """c(q, q') (Coriolis / centrifugal / gyroscopic terms): M q'' + c = Q."""
    return _mass_and_bias(kinematics(q, qd))[1]


def gravity_forces(q):
    """Q_g = -dV/dq, V = g sum_i m_i z_i = g (M_TOTAL Z1 + m3 C sin(AL3) cos(BE2))."""
    _, _, _, be, al = (float(x) for x in q)
    m3 = MASSES[2]
    return np.array([-M_TOTAL * G, 0.0, 0.0, m3 * G * C * sin(al) * sin(be),
                     -m3 * G * C * cos(al) * cos(be)])


def potential_energy(q):
    _, _, _, be, al = (float(x) for x in q)
    return G * (M_TOTAL * float(q[0]) + MASSES[2] * C * sin(al) * cos(be))


def kinetic_energy(q, qd):
    qd = np.asarray(qd, dtype=float)
    return 0.5 * qd @ mass_matrix(q) @ qd


def accelerations(q, qd, q_act):
    """q'' from M q'' = Q_act + Q_g - c, with Q_act the actuator values (F1Z, L1Z, F2Y, L2Y, L3X)."""
    M, c = _mass_and_bias(kinematics(q, qd))
    return np.linalg.solve(M, np.asarray(q_act, float) + gravity_forces(q) - c)


def ground_load(k):
    """(force, moment about O) of the ground on the robot from kinematics k (with accelerations):
    sum m_i (a_i + g e_z) and sum r_i x m_i (a_i + g e_z) + I_i^W alpha_i + w_i x I_i^W w_i."""
    F = np.zeros(3)
    Mo = np.zeros(3)
    for i in range(3):
        f = MASSES[i] * (k["a"][i] + G * EZ)
        I, w = k["I_world"][i], k["w"][i]
        F += f
        Mo += np.cross(k["r"][i], f) + I @ k["alpha"][i] + np.cross(w, I @ w)
    return F, Mo


# --------------------------------------------------------------------------- solution
@dataclass
class Solution:
    t: np.ndarray                    # (n,)
    q: np.ndarray                    # (n, 5) Z1, GA1, Y2, BE2, AL3
    qd: np.ndarray                   # (n, 5)
    qdd: np.ndarray                  # (n, 5) (with the law valid at t: right limit at jumps)
    r: np.ndarray                    # (n, 3, 3) CoM positions, [:, i] = body i+1
    v: np.ndarray                    # (n, 3, 3) CoM velocities
    a: np.ndarray                    # (n, 3, 3) CoM accelerations
    R: np.ndarray                    # (n, 3, 3, 3) rotation matrices (body -> world)
    w: np.ndarray                    # (n, 3, 3) angular velocities (world)
    alpha: np.ndarray                # (n, 3, 3) angular accelerations (world)
    P: np.ndarray                    # (n, 3) joint point body 2 - body 3
    vP: np.ndarray                   # (n, 3)
    aP: np.ndarray                   # (n, 3)
    actuators: np.ndarray            # (n, 5) F1Z, L1Z, F2Y, L2Y, L3X at t (right limit at jumps)
    kinetic_energy: np.ndarray       # (n,)
    potential_energy: np.ndarray     # (n,) g sum m_i z_i (zero level z = 0)
    actuator_work: np.ndarray        # (n,) int_0^t Q_act . q' dt
    ground_force: np.ndarray         # (n, 3) sum m_i (a_i + g e_z): ground on robot, total
    ground_moment: np.ndarray        # (n, 3) about the origin O
    base_reaction_force: np.ndarray  # (n, 3) ground_force - F1Z e_z (base-joint constraint)
    base_reaction_moment: np.ndarray  # (n, 3) ground_moment - L1Z e_z (about O)
    nfev: int = 0

    @property
    def energy_balance(self):
        """KE + PE - actuator work: constant (= PE(0)) for an exact solution."""
        return self.kinetic_energy + self.potential_energy - self.actuator_work

    def base_reaction_moment_about(self, point):
        """Base-joint reaction moment about another point (3,) or (n, 3): M_O - p x F."""
        p = np.broadcast_to(np.asarray(point, float), self.base_reaction_force.shape)
        return self.base_reaction_moment - np.cross(p, self.base_reaction_force)

    def __getitem__(self, key):      # dict-like access
        return getattr(self, key)


def _rhs(phase):
    def rhs(t, y):
        q, qd = y[:5], y[5:10]
        Qa = _law(phase, t)
        qdd = accelerations(q, qd, Qa)
        return np.concatenate([qd, qdd, [Qa @ qd]])
    return rhs


def initial_state():
    """(q0, q'0) at t = 0."""
    return Q0.copy(), QD0.copy()


@cached
def solve(t_eval, rtol=1e-12, atol=1e-12, method="DOP853", q0=None, qd0=None):
    """Integrate from the benchmark's rest state at t = 0 and report at the times t_eval (>= 0,
    sorted). Segments [0, 0.5], [0.5, 1.5], [1.5, ...] each use their own drive law; every
    breakpoint and output time is hit by restarting the integrator. Returns a `Solution`."""
    t_eval = np.atleast_1d(np.asarray(t_eval, dtype=float))
    if np.any(t_eval < 0) or np.any(np.diff(t_eval) < 0):
        raise ValueError("t_eval must be sorted and >= 0")
    y = np.concatenate([Q0 if q0 is None else np.asarray(q0, float),
                        QD0 if qd0 is None else np.asarray(qd0, float), [0.0]])
    t = 0.0
    nfev = 0
    stops = sorted(set(float(x) for x in t_eval) | {b for b in BREAKPOINTS if b < t_eval[-1]})
    states = {}
    for tk in stops:
        if tk > t:
            r = solve_ivp(_rhs(_phase(t)), (t, tk), y, method=method, rtol=rtol, atol=atol)
            if not r.success:
                raise RuntimeError(r.message)
            nfev += r.nfev
            t, y = tk, r.y[:, -1].copy()
        states[tk] = y.copy()
    Y = np.array([states[float(tk)] for tk in t_eval])
    return _post(t_eval, Y, nfev)


def _post(t_eval, Y, nfev):
    n = len(t_eval)
    q, qd, W = Y[:, :5], Y[:, 5:10], Y[:, 10]
    out = {k: [] for k in ("qdd", "r", "v", "a", "R", "w", "alpha", "P", "vP", "aP", "act",
                           "ke", "pe", "F", "Mo")}
    for k in range(n):
        Qa = drive_laws(t_eval[k])
        qdd = accelerations(q[k], qd[k], Qa)
        kin = kinematics(q[k], qd[k], qdd)
        F, Mo = ground_load(kin)
        out["qdd"].append(qdd)
        for key in ("r", "v", "a", "R", "w", "alpha", "P", "vP", "aP"):
            out[key].append(kin[key])
        out["act"].append(Qa)
        out["ke"].append(kinetic_energy(q[k], qd[k]))
        out["pe"].append(potential_energy(q[k]))
        out["F"].append(F)
        out["Mo"].append(Mo)
    A = {key: np.array(val) for key, val in out.items()}
    act = A["act"]
    Fr = A["F"].copy()
    Fr[:, 2] -= act[:, 0]
    Mr = A["Mo"].copy()
    Mr[:, 2] -= act[:, 1]
    return Solution(t=np.asarray(t_eval, float), q=q, qd=qd, qdd=A["qdd"], r=A["r"], v=A["v"],
                    a=A["a"], R=A["R"], w=A["w"], alpha=A["alpha"], P=A["P"], vP=A["vP"],
                    aP=A["aP"], actuators=act, kinetic_energy=A["ke"],
                    potential_energy=A["pe"], actuator_work=W, ground_force=A["F"],
                    ground_moment=A["Mo"], base_reaction_force=Fr, base_reaction_moment=Mr,
                    nfev=nfev)
