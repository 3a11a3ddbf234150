"""Penalty parameters and the critical time step of the FE path.

Effective masses. Joint j's rows have Jacobian blocks G_a, G_b on its two bodies; the inverse
effective mass matrix of its rows is W_j = G_a M_a^-1 G_a^T + G_b M_b^-1 G_b^T (rotational inertia
included). Its stiffest direction has the smallest mass, m_eff,j = 1 / lambda_max(W_j). A joint alone,
with kp and cp = 2 zeta sqrt(kp m_eff), is a damped oscillator of omega_j = sqrt(kp / m_eff) whose
central-difference step (damping on the lagged half-step velocity) is stable for

    dt <= dt_j = 2 (sqrt(1 + zeta^2) - zeta) / omega_j.

Row groups. A spatial joint's rows are lengths (point coincidence, a . d: m) and then
dimensionless perpendicularity rows (a . u, about the misalignment angle in rad); one kp for both
would compare N/m with N m/rad. Each group has its own block of W_j and so its own effective mass:
m_eff (kg) from the translational rows, I_eff (kg m^2) from the rotational ones, and its own
kp (N/m, N m/rad) and cp. Planned from dt, both groups of every joint start at the same penalty
frequency (kp = m_eff omega^2, kp_rot = I_eff omega^2); given kp (N/m), the rotational rows get
kp_rot = kp I_eff / m_eff (the same frequency) unless a pair (kp, kp_rot) is given for the joint.

The model. Joints that share a body couple (three joints meet at E on the squeezer's K3), so the
critical step is that of the whole linearized model at t0: M x'' + (C_p + C_d) x' + K x = 0
(velocity coordinates; spatial bodies: (rdot_W, w_B), M with their full inertia blocks) with K the
penalty stiffness kp G^T G plus its geometric term plus the springs' stiffness, C_p the penalty
damping cp G^T G (the isotropic bound of eq. 6's radial damping: more damping lowers the limit) and
C_d the physical dampers (the springs' damping; the scene has no other damping element).

The scheme as it is stepped (explicit.hpp): the penalty dampers see the half-step velocity
v_{n+1/2}, the physical ones the predicted full step v_{n+1/2} + dt/2 a_n, so the linearized one-step
map acts on (x_n, v_{n-1/2}, a_n):

    v_{n+1/2} = v_{n-1/2} + dt a_n,   x_{n+1} = x_n + dt v_{n+1/2},
    M a_{n+1} = -K x_{n+1} - C_p v_{n+1/2} - C_d (v_{n+1/2} + dt/2 a_n).

Its eigenvalues lambda (the amplification matrix's; x_n = lambda^n X) solve

    2 lambda (lambda - 1)^2 M + 2 dt^2 lambda^2 K + 2 dt lambda (lambda - 1) C_p + dt (lambda - 1)(3 lambda - 1) C_d = 0.

On the unit circle, lambda = e^(i th), X^H (...) X / (2 lambda^2) has the imaginary part
dt sin(th) (X^H C_p X + (2 - cos th) X^H C_d X): with symmetric positive semi-definite dampers an
eigenvalue leaves the unit circle only at lambda = +1 (K X = 0, whatever dt: rigid motion) or
lambda = -1, and as dt -> 0 they all lie in the closed unit disc (0 and the pairs near 1). The
first instability as dt grows is therefore where lambda = -1 is an eigenvalue:

    (4 mu^2 M - 2 mu (C_p + 2 C_d) - K) X = 0,   critical dt = 1 / mu_max,

mu_max the largest real root: a physical damper counts twice, as the predicted velocity doubles
its feedback at the highest frequency. A single oscillator (mass m, stiffness k, damper c,
omega^2 = k/m, zeta = c / (2 sqrt(k m))) is stable under the scheme for

    omega dt <= 2 (sqrt(1 + 4 zeta^2) - 2 zeta)   (physical damper; dt <= m/c for k = 0),
    omega dt <= 2 (sqrt(1 + zeta^2) - zeta)       (penalty damper; dt <= 2 m/c for k = 0),

the first the bound the undamped frequency alone overestimates by 2x at high damping (a 1 kg
particle on a 1000 N s/m damper: 1e-3 s, not 2e-3 s).

Solving for mu_max. Models with up to DENSE_MAX_DOFS velocity coordinates: the companion form of
the quadratic eigenproblem, densely. Larger ones: mu_max is the largest root of
4 mu^2 = theta(mu), theta(mu) the largest eigenvalue of M^-1/2 (K + 2 mu C_e) M^-1/2 with
C_e = C_p + 2 C_d, and for any vector x the positive root p(x) of x^T (4 mu^2 M - 2 mu C_e - K) x = 0
is a lower bound of mu_max (the matrix is positive definite for mu > mu_max, and p(x) makes it
not). The safeguarded iteration x_k = top eigenvector at mu_k (Lanczos, from the previous x),
mu_{k+1} = p(x_k) increases monotonically to mu_max; it converges in a few steps (one when the
damping is classical) and needs no modal damping assumption, so a damper with no stiffness of its
own (a mode only the damping limits) is found as the dense solution finds it.
The element (joint or spring) that holds the largest share of the critical mode's
x^T (K + 2 mu C_e) x is the one that limits the step; its damping limits it when its share of
2 mu x^T C_e x is larger than that of x^T K x.

Policies:
* given dt: every joint first gets omega_j = safety * 2 (sqrt(1 + zeta^2) - zeta) / dt, i.e. the
  largest kp it could have alone; then all kp are scaled by one factor alpha (cp by sqrt(alpha),
  keeping each joint's damping ratio) until the model's critical step is dt / safety;
* given kp: cp = 2 zeta sqrt(kp m_eff) per joint; the critical step follows, and dt = safety x it
  unless dt is given (then dt must not exceed it).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import SolverError
from ..linalg import start_vector

# The dense companion-form eigenproblem costs (2n)^3: 0.36 s at n = 300 (chain-100) against 0.017 s
# for Lanczos: dense only for small models (tests/test_thresholds.py: both sides agree to 1e-10).
DENSE_MAX_DOFS = 120
ITERATION_RTOL = 1e-13  # the safeguarded iteration stops when mu grows by less than this (relative)
ITERATION_MAX = 60
# ARPACK's relative accuracy of the top eigenvalue (its Ritz vector's p(x) is then as accurate: it
# is stationary there), with 40 Lanczos vectors: chain-1000's clustered penalty modes converge in
# 0.6 s (1.0 s at tol = 0 and 20 vectors, the same mu to 1e-16)
EIGSH_TOL = 1e-10
_SMALL = 16            # the iteration's eigenproblems below this size: dense (ARPACK needs k < n)


def stable_omega_dt(zeta: float) -> float:
    """Largest omega dt of a damped oscillator under central differences with lagged damping."""
    return 2.0 * (math.sqrt(1.0 + zeta * zeta) - zeta)


def solo_dt(m: float, k: float, c_eff: float) -> float:
    """Critical step of one oscillator (mass m, stiffness k) under the scheme: the root of
    4 mu^2 m - 2 mu c_eff - k = 0, with c_eff = c for a penalty damper and 2 c for a physical one
    (module docstring); inf without stiffness and damping."""
    if not (k > 0 or c_eff > 0) or not math.isfinite(m):
        return math.inf
    return 4.0 * m / (c_eff + math.sqrt(c_eff * c_eff + 4.0 * m * k))


@dataclass
class CriticalStep:
    dt: float                 # critical time step of the linearized model (s)
    mode: np.ndarray          # displacement shape of the critical mode (nv)
    mu: float                 # 1 / dt
    method: str               # "quadratic eigenproblem (dense)" or "... (Lanczos, safeguarded iteration)"


@dataclass
class PenaltyPlan:
    """The FE path's penalty parameters and time step, with what they were derived from."""
    policy: str                       # "dt" (kp from dt) or "kp" (dt from kp)
    dt: float
    kp: np.ndarray                    # per joint, translational rows, N/m
    cp: np.ndarray                    # per joint, translational rows, N s/m
    offset: np.ndarray                # per row, m or rad (equilibrium start: -lambda0 / kp)
    damping_ratio: float
    safety: float
    critical_dt: float                # of the whole model with these kp, cp (s)
    method: str
    limiting: str                     # e.g. "joint 'B'" or "spring 'spring'"
    limiting_share: float             # its share of the critical mode's energy
    limited_by: str = "stiffness"     # "stiffness" or "damping": which term of the element dominates
    shares: dict = field(default_factory=dict)
    m_eff: np.ndarray = None          # per joint, kg
    joint_dt: np.ndarray = None       # per joint alone: its own stable step (s)
    spring_m_eff: np.ndarray = None   # per spring, kg
    spring_dt: np.ndarray = None      # per spring alone (s), with its damper; inf with neither
    scale: float = 1.0                # policy "dt": the common factor applied to the solo kp
    joint_names: list = field(default_factory=list)
    spring_names: list = field(default_factory=list)
    kp_rot: np.ndarray = None         # per joint, rotational rows, N m/rad (nan: the joint has none)
    cp_rot: np.ndarray = None         # per joint, N m s/rad
    i_eff: np.ndarray = None          # per joint, kg m^2 (nan: no rotational rows)
    kp_rows: np.ndarray = None        # per row: what the stepper takes
    cp_rows: np.ndarray = None
    spring_k: np.ndarray = None       # per spring, N/m and N s/m: df/dL, df/dLd at t0 (a law's tangents)
    spring_c: np.ndarray = None

    def as_stats(self) -> dict:
        """The plan in a Result's stats: a new dict (of new dicts) each call, made from the one
        built at the first (a plan is not changed once made: explicit._Setup shares it)."""
        made = self.__dict__.get("_stats")
        if made is None:
            made = self.__dict__["_stats"] = self._stats()
        return {k: dict(v) if isinstance(v, dict) else v for k, v in made.items()}

    def _stats(self) -> dict:
        rot = [k for k, x in enumerate(self.kp_rot) if np.isfinite(x)] if self.kp_rot is not None else []
        out = dict(policy=self.policy, dt=self.dt, critical_dt=self.critical_dt, limiting=self.limiting,
                   limiting_share=self.limiting_share, limited_by=self.limited_by, damping_ratio=self.damping_ratio, safety=self.safety,
                   critical_step_method=self.method, kp_scale=self.scale,
                   kp=dict(zip(self.joint_names, map(float, self.kp))),
                   cp=dict(zip(self.joint_names, map(float, self.cp))),
                   m_eff=dict(zip(self.joint_names, map(float, self.m_eff))),
                    joint_dt=dict(zip(self.joint_names, map(float, self.joint_dt))),
                   spring_m_eff=dict(zip(self.spring_names, map(float, self.spring_m_eff))),
                   spring_dt=dict(zip(self.spring_names, map(float, self.spring_dt))))
        if rot:  # spatial joints with rotational rows
            out.update(kp_rotation={self.joint_names[k]: float(self.kp_rot[k]) for k in rot},
                       cp_rotation={self.joint_names[k]: float(self.cp_rot[k]) for k in rot},
                       i_eff={self.joint_names[k]: float(self.i_eff[k]) for k in rot})
        return out

    @property
    def limit_text(self) -> str:
        """ "joint 'B' limits it" or "spring 'd' limits it by its damping", for messages."""
        return f"{self.limiting} limits it" + (" by its damping" if self.limited_by == "damping" else "")


def row_groups(sys) -> list[tuple[int, int]]:
    """Per joint: (translational rows, rotational rows); the rotational ones come last."""
    return [(n - nr, nr) for n, _np, nr in sys.row_groups()]


def effective_masses(sys, cs, q, *, rotational: bool = False):
    """m_eff per joint (its stiffest translational row direction) and per spring (along the
    spring), kg; with ``rotational`` also I_eff per joint (kg m^2, from its rotational rows; nan
    where it has none)."""
    W, ws = sys.inverse_effective_masses(q)
    groups = row_groups(sys)
    m_eff = np.empty(len(W))
    i_eff = np.full(len(W), np.nan)

    def inv_lmax(Wb):
        return float(np.linalg.eigvalsh(0.5 * (Wb + Wb.T)).max()) if Wb.size else 0.0

    for j, Wj in enumerate(W):
        nt, nr = groups[j]
        lmax = inv_lmax(Wj[:nt, :nt])
        if nt == 0:  # rotational rows only (a rotation motion): no translational group
            m_eff[j] = np.nan
        elif not lmax > 0:
            raise SolverError(f"{cs.element_label(j)} connects no moving body: it has no effective mass")
        else:
            m_eff[j] = 1.0 / lmax
        if nr:
            lr = inv_lmax(Wj[nt:, nt:])
            if not lr > 0:
                raise SolverError(f"{cs.element_label(j)}: its rotational rows move no body")
            i_eff[j] = 1.0 / lr
    with np.errstate(divide="ignore"):
        m_s = np.where(ws > 0, 1.0 / np.where(ws > 0, ws, 1.0), np.inf)
    return (m_eff, m_s, i_eff) if rotational else (m_eff, m_s)


def _matrices(sys, t, q, v, kp, cp, offset, *, dense: bool):
    """K and C_e = C_p + 2 C_d of the linearization (module docstring), symmetric, dense or sparse.
    C_d, the physical dampers, is the damping of the linearization without the penalty dampers."""
    (Kr, Kc, Kv, n), (Cr, Cc, Cv, _) = sys.linearization(t, q, v, kp, cp, offset)
    _, (Dr, Dc, Dv, _) = sys.linearization(t, q, v, kp, np.zeros_like(np.asarray(cp, float)), offset)
    rows = [np.asarray(Kr), np.asarray(Cr), np.asarray(Dr)]
    cols = [np.asarray(Kc), np.asarray(Cc), np.asarray(Dc)]
    vals = [np.asarray(Kv), np.asarray(Cv), np.asarray(Dv)]
    if dense:
        K = np.bincount(rows[0] * n + cols[0], weights=vals[0], minlength=n * n).reshape(n, n)
        Ce = np.bincount(np.concatenate(rows[1:]) * n + np.concatenate(cols[1:]), weights=np.concatenate(vals[1:]),
                         minlength=n * n).reshape(n, n)
        return 0.5 * (K + K.T), 0.5 * (Ce + Ce.T)
    import scipy.sparse as sp

    K = sp.csr_matrix((vals[0], (rows[0], cols[0])), shape=(n, n))
    Ce = sp.csr_matrix((np.concatenate(vals[1:]), (np.concatenate(rows[1:]), np.concatenate(cols[1:]))), shape=(n, n))
    return 0.5 * (K + K.T), 0.5 * (Ce + Ce.T)


def _dense_mass(sys) -> np.ndarray:
    M = np.diag(np.asarray(sys.mass(), float))
    for i0, J in sys.inertia_blocks():
        M[i0:i0 + 3, i0:i0 + 3] = np.asarray(J)
    return M


def critical_step(sys, t, q, v, kp, cp, offset, *, method: str | None = None) -> CriticalStep:
    """Critical step of the scheme linearized at (t, q, v) with these penalties (module docstring):
    ``method`` "dense" (companion form) or "lanczos" (safeguarded iteration); default by size."""
    m = np.asarray(sys.mass(), float)
    n = len(m)
    if method is None:
        method = "dense" if n <= DENSE_MAX_DOFS else "lanczos"
    if method == "dense":
        return _critical_dense(sys, t, q, v, kp, cp, offset)
    if method == "lanczos":
        return _critical_iterative(sys, t, q, v, kp, cp, offset)
    raise SolverError(f"critical_method must be 'dense' or 'lanczos' (default: dense up to {DENSE_MAX_DOFS} "
                      f"velocity coordinates), got {method!r}")


def _critical_dense(sys, t, q, v, kp, cp, offset) -> CriticalStep:
    """(4 mu^2 M - 2 mu C_e - K) x = 0 as mu z = A z, z = (x, mu x): its largest real root."""
    n = sys.nv
    K, Ce = _matrices(sys, t, q, v, kp, cp, offset, dense=True)
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    if sys.inertia_blocks():  # spatial bodies: M^-1 with the full inertia blocks
        Minv = np.linalg.inv(_dense_mass(sys))
        A[n:, :n] = Minv @ K / 4.0
        A[n:, n:] = Minv @ Ce / 2.0
    else:
        m = np.asarray(sys.mass(), float)
        A[n:, :n] = K / (4.0 * m[:, None])
        A[n:, n:] = Ce / (2.0 * m[:, None])
    w, V = np.linalg.eig(A)
    scale = max(float(np.max(np.abs(w))), 1e-300)
    real = np.flatnonzero((np.abs(w.imag) <= 1e-7 * scale) & (w.real > 0))
    name = "quadratic eigenproblem (dense)"
    if len(real) == 0:
        return CriticalStep(math.inf, np.zeros(n), 0.0, name)
    i = real[np.argmax(w.real[real])]
    x = np.real(V[:n, i])
    mu = float(w.real[i])
    return CriticalStep(1.0 / mu, x / (np.linalg.norm(x) or 1.0), mu, name)


def _inv_sqrt_mass(sys):
    """M^-1/2 (sparse, block diagonal): 1/sqrt(m) on the diagonal, J^-1/2 on the inertia blocks."""
    import scipy.sparse as sp

    d = 1.0 / np.sqrt(np.asarray(sys.mass(), float))
    blocks = sys.inertia_blocks()
    if not blocks:
        return sp.diags(d).tocsr()
    S = sp.lil_matrix((sys.nv, sys.nv))
    S.setdiag(d)
    for i0, J in blocks:
        w, V = np.linalg.eigh(np.asarray(J))
        S[i0:i0 + 3, i0:i0 + 3] = (V / np.sqrt(w)) @ V.T
    return S.tocsr()


def _top_eigenpair(A, x0):
    """Largest eigenvalue of the symmetric A and its unit eigenvector: Lanczos (ARPACK) from x0,
    or dense for small A."""
    n = A.shape[0]
    if not np.any(A.data):  # nothing couples (no springs, dampers or penalties): no positive eigenvalue
        return 0.0, x0 / np.linalg.norm(x0)
    if n < _SMALL:
        w, V = np.linalg.eigh(A.toarray())
        return float(w[-1]), V[:, -1]
    from scipy.sparse.linalg import eigsh

    w, V = eigsh(A, k=1, which="LA", v0=x0, tol=EIGSH_TOL, ncv=min(n, 40))
    x = V[:, 0]
    return float(w[0]), x / np.linalg.norm(x)


def _critical_iterative(sys, t, q, v, kp, cp, offset) -> CriticalStep:
    """mu_max by the safeguarded iteration (module docstring): x_k the top eigenvector of
    M^-1/2 (K + 2 mu_k C_e) M^-1/2, mu_{k+1} = p(x_k), from mu_0 = 0 and the fixed start vector."""
    n = sys.nv
    K, Ce = _matrices(sys, t, q, v, kp, cp, offset, dense=False)
    S = _inv_sqrt_mass(sys)
    Ks, Cs = (S @ K @ S).tocsc(), (S @ Ce @ S).tocsc()
    name = "quadratic eigenproblem (Lanczos, safeguarded iteration)"
    x, mu = start_vector(n), 0.0
    for _ in range(ITERATION_MAX):
        _, x = _top_eigenpair(Ks + (2.0 * mu) * Cs, x)
        k, c = float(x @ (Ks @ x)), float(x @ (Cs @ x))
        disc = c * c + 4.0 * k
        mu_new = 0.25 * (c + math.sqrt(disc)) if disc >= 0 and (c > 0 or k > 0) else 0.0
        if mu_new <= mu * (1.0 + ITERATION_RTOL):
            break
        mu = mu_new
    else:
        raise SolverError(f"the critical step did not converge in {ITERATION_MAX} safeguarded iterations "
                          f"(mu = {mu:.6g} 1/s); use critical_method='dense'")
    if not mu > 0:
        return CriticalStep(math.inf, np.zeros(n), 0.0, name)
    y = S @ x
    return CriticalStep(1.0 / mu, y / (np.linalg.norm(y) or 1.0), mu, name)


def energy_shares(sys, cs, q, x, kp, cp, mu, springs) -> tuple[dict[str, float], dict[str, float]]:
    """Share of each joint and spring in the mode x's x^T (K + 2 mu C_e) x (penalty and spring terms;
    a spring's damper counts twice in C_e), and the fraction of each element's term that is damping;
    kp, cp per row; springs: their stiffness and damping (tangents at t0)."""
    _, Gx, Ld = sys.joint_values(q, x)
    stiff, damp = {}, {}
    for j, (r0, nr) in enumerate(cs.element_rows):
        sl = slice(r0, r0 + nr)
        stiff[cs.element_label(j)] = float(np.sum(kp[sl] * Gx[sl] ** 2))
        damp[cs.element_label(j)] = float(np.sum(2 * mu * cp[sl] * Gx[sl] ** 2))
    for i, name in enumerate(cs.spring_names):
        stiff[f"spring {name!r}"] = springs[0][i] * float(Ld[i]) ** 2
        damp[f"spring {name!r}"] = 4 * mu * springs[1][i] * float(Ld[i]) ** 2
    tot = sum(stiff.values()) + sum(damp.values()) or 1.0
    shares = {k: (stiff[k] + damp[k]) / tot for k in stiff}
    damping = {k: damp[k] / ((stiff[k] + damp[k]) or 1.0) for k in stiff}
    return shares, damping


def _limiting(sys, cs, q, crit: CriticalStep, kp_rows, cp_rows, springs) -> tuple[str, float, str, dict]:
    """(element, its share, "stiffness" or "damping", all shares) of the critical mode."""
    if not math.isfinite(crit.dt):
        return "-", 0.0, "stiffness", {}
    shares, damping = energy_shares(sys, cs, q, crit.mode, kp_rows, cp_rows, crit.mu, springs)
    if not shares:
        return "-", 0.0, "stiffness", {}
    lim, share = max(shares.items(), key=lambda kv: kv[1])
    return lim, share, "damping" if damping[lim] > 0.5 else "stiffness", shares


def _fit_scale(crit_of, target: float, floor_dt: float):
    """The factor alpha with crit_of(alpha).dt = target (relative 1e-10): the critical step falls
    as alpha grows (stiffer, more damped penalties), from floor_dt (the physical elements alone,
    > target) at alpha = 0; secant steps on log dt against log alpha (slope -1/2 when the
    penalties alone set the step: one step then), kept inside the bracket found so far."""
    lo, hi = 0.0, math.inf
    a, prev = 1.0, None
    for _ in range(80):
        crit = crit_of(a)
        if not math.isfinite(crit.dt):
            return a, crit
        ratio = crit.dt / target
        if abs(ratio - 1.0) < 1e-10:
            return a, crit
        if ratio > 1.0:
            lo = a
        else:
            hi = a
        slope = -0.5
        if prev is not None and prev[0] != a:
            sl = (math.log(crit.dt) - math.log(prev[1])) / (math.log(a) - math.log(prev[0]))
            if -10.0 < sl < -1e-3:
                slope = sl
        prev = (a, crit.dt)
        nxt = a * math.exp(math.log(ratio) / -slope)
        if not (lo < nxt < hi):
            nxt = math.sqrt(lo * hi) if lo > 0 and math.isfinite(hi) else (a * 16.0 if ratio > 1 else a / 16.0)
        a = nxt
    raise SolverError(f"could not fit the penalties to the critical step {target:g} s (iteration did not converge; "
                      f"the physical elements alone allow {floor_dt:.4g} s); give kp= instead")


def plan_penalties(sys, cs, q0, v0, *, dt=None, kp=None, damping_ratio: float, safety: float,
                   lam0=None, t0: float = 0.0, method: str | None = None) -> PenaltyPlan:
    """Penalty parameters and time step by one of the two policies (module docstring).

    ``lam0`` (the MBD multipliers at t0) turns on the equilibrium start: offsets -lam0 / kp."""
    zeta = float(damping_ratio)
    if not (zeta >= 0 and math.isfinite(zeta)):
        raise SolverError(f"damping_ratio must be a number >= 0 (fraction of critical damping), got {damping_ratio!r}")
    if not (0 < safety <= 1):
        raise SolverError(f"safety must be in (0, 1] (the fraction of the critical step to use), got {safety!r}")
    if dt is None and kp is None:
        raise SolverError("the FE path needs dt= (the penalties then follow from it) or kp= (then dt follows "
                          "from the critical step); e.g. dt=4e-6 for the squeezer")
    if dt is not None and not (dt > 0 and math.isfinite(dt)):
        raise SolverError(f"dt must be a positive number of seconds, got {dt!r}")
    nj = len(cs.element_names)
    m_eff, m_s, i_eff = effective_masses(sys, cs, q0, rotational=True)
    rows = cs.element_rows
    groups = row_groups(sys)
    has_rot = np.array([nr > 0 for _, nr in groups], bool)

    def per_row(trans, rot):
        out = np.zeros(sys.nc)
        for j, ((r0, n), (nt, nr)) in enumerate(zip(rows, groups)):
            out[r0:r0 + nt] = trans[j]
            out[r0 + nt:r0 + n] = rot[j]
        return out

    def offsets(kp_rows):
        off = np.zeros(sys.nc)
        if lam0 is not None:
            off[:] = -np.asarray(lam0[:sys.nc]) / kp_rows
        return off

    i_eff0 = np.where(has_rot, i_eff, 0.0)
    springs = tuple(np.asarray(a, float) for a in sys.spring_tangents(q0, v0, t0))  # linear: (k, c)
    spring_dt = np.array([solo_dt(m_s[i], springs[0][i], 2.0 * springs[1][i]) for i in range(len(cs.spring_names))])
    if kp is None:
        policy = "dt"
        om = safety * stable_omega_dt(zeta) / dt
        kp0 = per_row(m_eff * om ** 2, i_eff0 * om ** 2)
        cp0 = per_row(2.0 * zeta * m_eff * om, 2.0 * zeta * i_eff0 * om)
        zero = np.zeros(sys.nc)
        phys = critical_step(sys, t0, q0, v0, zero, zero, zero, method=method)  # springs and dampers alone
        if nj == 0:
            alpha, crit = 1.0, phys
            if dt > crit.dt:
                lim, _, by, _ = _limiting(sys, cs, q0, crit, zero, zero, springs)
                raise SolverError(f"dt = {dt:g} s is above the critical time step {crit.dt:.4g} s of scene "
                                  f"{cs.scene.name!r} ({_element_text(lim, by, cs, spring_dt)}; the scene has no "
                                  "joints to soften: its springs and dampers set the step); use a smaller dt")
        else:
            if not phys.dt * safety > dt:
                lim, _, by, _ = _limiting(sys, cs, q0, phys, zero, zero, springs)
                raise SolverError(
                    f"dt = {dt:g} s cannot be met with any penalty stiffness in scene {cs.scene.name!r}: without "
                    f"the joints the critical step is already {phys.dt:.4g} s ({_element_text(lim, by, cs, spring_dt)}), "
                    f"and with the safety factor {safety:g} the step must stay below {safety * phys.dt:.4g} s "
                    f"whatever kp is. Use dt < {safety * phys.dt:.4g} s, or less "
                    f"{'damping' if by == 'damping' else 'stiffness'} in {lim}.")
            alpha, crit = _fit_scale(lambda a: critical_step(sys, t0, q0, v0, a * kp0, math.sqrt(a) * cp0,
                                                             offsets(a * kp0), method=method), dt / safety, phys.dt)
        kpr, cpr = alpha * kp0, math.sqrt(alpha) * cp0
        kpv, cpv = alpha * m_eff * om ** 2, math.sqrt(alpha) * 2.0 * zeta * m_eff * om
        kprot = np.where(has_rot, alpha * i_eff0 * om ** 2, np.nan)
        cprot = np.where(has_rot, math.sqrt(alpha) * 2.0 * zeta * i_eff0 * om, np.nan)
        dt_run = float(dt)
    else:
        policy = "kp"
        alpha = 1.0
        kpv, kprot = _given_kp(kp, cs, m_eff, i_eff, has_rot)
        cpv = 2.0 * zeta * np.sqrt(kpv * m_eff)
        cprot = np.where(has_rot, 2.0 * zeta * np.sqrt(np.where(has_rot, kprot, 0.0) * i_eff0), np.nan)
        kpr, cpr = per_row(kpv, np.nan_to_num(kprot)), per_row(cpv, np.nan_to_num(cprot))
        crit = critical_step(sys, t0, q0, v0, kpr, cpr, offsets(kpr), method=method)
        dt_run = safety * crit.dt if dt is None else float(dt)
    lim, share, by, shares = _limiting(sys, cs, q0, crit, kpr, cpr, springs)
    joint_dt = np.array([solo_dt(m_eff[j], kpv[j], cpv[j]) if np.isfinite(m_eff[j]) else np.inf for j in range(nj)])
    for j in np.flatnonzero(has_rot):  # a joint's own step: the smaller of its two groups'
        joint_dt[j] = min(joint_dt[j], solo_dt(i_eff[j], kprot[j], cprot[j]))
    return PenaltyPlan(policy, dt_run, kpv, cpv, offsets(kpr), zeta, float(safety), crit.dt, crit.method, lim,
                       share, by, shares, m_eff, joint_dt, m_s, spring_dt, alpha,
                       list(cs.element_names), list(cs.spring_names), kprot, cprot, i_eff, kpr, cpr, *springs)


def _element_text(lim: str, by: str, cs, spring_dt) -> str:
    """ "spring 'd' limits it by its damping; that spring-damper alone allows 0.001 s" """
    text = f"{lim} limits it" + (" by its damping" if by == "damping" else "")
    if lim.startswith("spring "):
        i = [f"spring {n!r}" for n in cs.spring_names].index(lim)
        text += f"; {'that damper' if by == 'damping' else 'that spring'} alone allows {spring_dt[i]:.4g} s"
    return text


def _driven_m_eff(cs, m_eff, j: int) -> float:
    """m_eff of the joint a rotation motion (element j, rotational rows only) drives: a kp given in
    N/m reaches the motion's row at that joint's penalty frequency."""
    motion = cs.scene.motions[j - len(cs.joint_names)]
    return float(m_eff[cs.joint_names.index(motion.joint)])


def _given_kp(kp, cs, m_eff, i_eff, has_rot):
    """kp given by the user: one number, or a dict per joint of numbers or (kp, kp_rot) pairs
    (N/m, N m/rad); a number alone gives the rotational rows kp I_eff / m_eff (the same frequency).
    Motions are penalty rows too: a dict names them beside the joints."""
    names = cs.element_names
    if isinstance(kp, dict):
        unknown = set(kp) - set(names)
        if unknown:
            raise SolverError(f"kp given for unknown joints {sorted(unknown)}; joints: {names}")
        missing = [n for n in names if n not in kp]
        if missing:
            raise SolverError(f"kp must be given for every joint (missing {missing}) or as one number")
        vals = [kp[n] for n in names]
    else:
        vals = [kp] * len(names)
    kpv, kprot = np.empty(len(names)), np.full(len(names), np.nan)
    for j, x in enumerate(vals):
        try:
            pair = isinstance(x, (tuple, list))
            kt = float(x[0] if pair else x)
            m_ref = m_eff[j] if np.isfinite(m_eff[j]) else _driven_m_eff(cs, m_eff, j)
            kr = (float(x[1]) if pair else kt * i_eff[j] / m_ref) if has_rot[j] else np.nan
        except (TypeError, ValueError, IndexError):
            raise SolverError(f"kp for joint {names[j]!r} must be a number (N/m) or a pair (N/m, N m/rad), "
                              f"got {x!r}") from None
        if not (kt > 0 and math.isfinite(kt)) or (has_rot[j] and not (kr > 0 and math.isfinite(kr))):
            raise SolverError(f"kp must be positive numbers (N/m, N m/rad), got {kp!r}")
        kpv[j], kprot[j] = kt, kr
    return kpv, kprot
