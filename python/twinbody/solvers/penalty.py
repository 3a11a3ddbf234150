"""Penalty parameters and the critical time step of the FE path.

Effective masses. Joint j's rows have Jacobian blocks G_a, G_b on its two bodies; the inverse
effective mass matrix of its rows is W_j = G_a M_a^-1 G_a^T + G_b M_b^-1 G_b^T (rotational inertia
included). Its stiffest direction has the smallest mass, m_eff,j = 1 / lambda_max(W_j). A joint alone,
with kp and cp = 2 zeta sqrt(kp m_eff), is a damped oscillator of omega_j = sqrt(kp / m_eff) whose
central-difference step (damping on the lagged half-step velocity) is stable for

    dt <= dt_j = 2 (sqrt(1 + zeta^2) - zeta) / omega_j.

The model. Joints that share a body couple (three joints meet at E on the squeezer's K3), so the
critical step is that of the whole linearized model at t0: M x'' + C x' + K x = 0 with K the
penalty stiffness kp G^T G plus its geometric term plus the springs' stiffness, and C the penalty
damping cp G^T G (the isotropic bound of eq. 6's radial damping: more damping lowers the limit) plus
the springs' dampers. For the half-step scheme the amplification matrix reaches the eigenvalue -1,
the first instability as dt grows, exactly when (dt^2 K + 2 dt C - 4 M) x = 0, so

    critical dt = 1 / mu_max,   mu_max the largest real root of (4 mu^2 M - 2 mu C - K) x = 0,

a quadratic eigenvalue problem, solved densely (companion form) for models with up to
DENSE_MAX_DOFS velocity coordinates. Larger models use the largest eigenvalues of M^-1/2 K M^-1/2
(Lanczos) with each mode's damping ratio from its Rayleigh quotient (exact for classical damping).
The element (joint or spring) that holds the largest share of the critical mode's
x^T (K + 2 mu C) x is the one that limits the step.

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

DENSE_MAX_DOFS = 400


def stable_omega_dt(zeta: float) -> float:
    """Largest omega dt of a damped oscillator under central differences with lagged damping."""
    return 2.0 * (math.sqrt(1.0 + zeta * zeta) - zeta)


@dataclass
class CriticalStep:
    dt: float                 # critical time step of the linearized model (s)
    mode: np.ndarray          # displacement shape of the critical mode (nv)
    mu: float                 # 1 / dt
    method: str               # "quadratic eigenproblem (dense)" or "modal (Lanczos)"


@dataclass
class PenaltyPlan:
    """The FE path's penalty parameters and time step, with what they were derived from."""
    policy: str                       # "dt" (kp from dt) or "kp" (dt from kp)
    dt: float
    kp: np.ndarray                    # per joint, N/m
    cp: np.ndarray                    # per joint, N s/m
    offset: np.ndarray                # per row, m (equilibrium start: -lambda0 / kp)
    damping_ratio: float
    safety: float
    critical_dt: float                # of the whole model with these kp, cp (s)
    method: str
    limiting: str                     # e.g. "joint 'B'" or "spring 'spring'"
    limiting_share: float             # its share of the critical mode's energy
    shares: dict = field(default_factory=dict)
    m_eff: np.ndarray = None          # per joint, kg
    joint_dt: np.ndarray = None       # per joint alone: its own stable step (s)
    spring_m_eff: np.ndarray = None   # per spring, kg
    spring_dt: np.ndarray = None      # per spring alone (s), inf without stiffness
    scale: float = 1.0                # policy "dt": the common factor applied to the solo kp
    joint_names: list = field(default_factory=list)
    spring_names: list = field(default_factory=list)

    def as_stats(self) -> dict:
        return dict(policy=self.policy, dt=self.dt, critical_dt=self.critical_dt, limiting=self.limiting,
                    limiting_share=self.limiting_share, damping_ratio=self.damping_ratio, safety=self.safety,
                    critical_step_method=self.method, kp_scale=self.scale,
                    kp=dict(zip(self.joint_names, map(float, self.kp))),
                    cp=dict(zip(self.joint_names, map(float, self.cp))),
                    m_eff=dict(zip(self.joint_names, map(float, self.m_eff))),
                    joint_dt=dict(zip(self.joint_names, map(float, self.joint_dt))),
                    spring_m_eff=dict(zip(self.spring_names, map(float, self.spring_m_eff))),
                    spring_dt=dict(zip(self.spring_names, map(float, self.spring_dt))))


def effective_masses(sys, cs, q) -> tuple[np.ndarray, np.ndarray]:
    """m_eff per joint (its stiffest row direction) and per spring (along the spring), kg."""
    W, ws = sys.inverse_effective_masses(q)
    m_eff = np.empty(len(W))
    for j, Wj in enumerate(W):
        lmax = float(np.linalg.eigvalsh(0.5 * (Wj + Wj.T)).max()) if Wj.size else 0.0
        if not lmax > 0:
            raise SolverError(f"joint {cs.joint_names[j]!r} connects no moving body: it has no effective mass")
        m_eff[j] = 1.0 / lmax
    with np.errstate(divide="ignore"):
        m_s = np.where(ws > 0, 1.0 / np.where(ws > 0, ws, 1.0), np.inf)
    return m_eff, m_s


def _matrices(sys, t, q, v, kp, cp, offset):
    import scipy.sparse as sp

    (Kr, Kc, Kv, n), (Cr, Cc, Cv, _) = sys.linearization(t, q, v, kp, cp, offset)
    K = sp.csr_matrix((Kv, (Kr, Kc)), shape=(n, n))
    C = sp.csr_matrix((Cv, (Cr, Cc)), shape=(n, n))
    return 0.5 * (K + K.T), 0.5 * (C + C.T)


def critical_step(sys, t, q, v, kp, cp, offset, *, method: str | None = None) -> CriticalStep:
    """Critical step of the linearized model at (t, q, v) with these penalties (module docstring)."""
    K, C = _matrices(sys, t, q, v, kp, cp, offset)
    m = np.asarray(sys.mass(), float)
    n = len(m)
    if method is None:
        method = "dense" if n <= DENSE_MAX_DOFS else "modal"
    if method == "dense":
        Kd, Cd = K.toarray(), C.toarray()
        A = np.zeros((2 * n, 2 * n))
        A[:n, n:] = np.eye(n)
        A[n:, :n] = Kd / (4.0 * m[:, None])
        A[n:, n:] = Cd / (2.0 * m[:, None])
        w, V = np.linalg.eig(A)
        scale = max(float(np.max(np.abs(w))), 1e-300)
        real = np.flatnonzero((np.abs(w.imag) <= 1e-7 * scale) & (w.real > 0))
        if len(real) == 0:
            return CriticalStep(math.inf, np.zeros(n), 0.0, "quadratic eigenproblem (dense)")
        i = real[np.argmax(w.real[real])]
        x = np.real(V[:n, i])
        mu = float(w.real[i])
        return CriticalStep(1.0 / mu, x / (np.linalg.norm(x) or 1.0), mu, "quadratic eigenproblem (dense)")
    import scipy.sparse as sp
    from scipy.sparse.linalg import eigsh

    s = sp.diags(1.0 / np.sqrt(m))
    Ks = (s @ K @ s).tocsc()
    Cs = (s @ C @ s).tocsc()
    k = min(8, n - 1)
    lam, phi = eigsh(Ks, k=k, which="LA", tol=1e-8)
    best = (math.inf, None, 0.0)
    for i in range(len(lam)):
        if lam[i] <= 0:
            continue
        om = math.sqrt(lam[i])
        zeta = float(phi[:, i] @ (Cs @ phi[:, i])) / (2.0 * om)
        dti = stable_omega_dt(zeta) / om
        if dti < best[0]:
            best = (dti, phi[:, i] / np.sqrt(m), 1.0 / dti)
    x = best[1] if best[1] is not None else np.zeros(n)
    return CriticalStep(best[0], x / (np.linalg.norm(x) or 1.0), best[2], "modal (Lanczos)")


def energy_shares(sys, cs, q, x, kp, cp, mu) -> dict[str, float]:
    """Share of each joint and spring in the mode x's x^T (K + 2 mu C) x (penalty and spring terms)."""
    model = cs.model
    _, Gx, Ld = sys.joint_values(q, x)
    out = {}
    for j, (name, (r0, nr)) in enumerate(zip(cs.joint_names, cs.joint_rows)):
        g2 = float(np.sum(Gx[r0:r0 + nr] ** 2))
        out[f"joint {name!r}"] = (kp[j] + 2 * mu * cp[j]) * g2
    for i, name in enumerate(cs.spring_names):
        sp = model["springs"][i]
        out[f"spring {name!r}"] = (sp["k"] + 2 * mu * sp["c"]) * float(Ld[i]) ** 2
    tot = sum(out.values()) or 1.0
    return {k: v / tot for k, v in out.items()}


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
    nj = len(cs.joint_names)
    m_eff, m_s = effective_masses(sys, cs, q0)
    rows = cs.joint_rows

    def offsets(kpv):
        off = np.zeros(sys.nc)
        if lam0 is not None:
            for j, (r0, nr) in enumerate(rows):
                off[r0:r0 + nr] = -np.asarray(lam0[r0:r0 + nr]) / kpv[j]
        return off

    if kp is None:
        policy = "dt"
        om = safety * stable_omega_dt(zeta) / dt
        kp0 = m_eff * om ** 2
        cp0 = 2.0 * zeta * m_eff * om
        alpha = 1.0
        for _ in range(30):
            kpv, cpv = alpha * kp0, math.sqrt(alpha) * cp0
            crit = critical_step(sys, t0, q0, v0, kpv, cpv, offsets(kpv), method=method)
            ratio = crit.dt * safety / dt
            if abs(ratio - 1.0) < 1e-10 or nj == 0 or not math.isfinite(crit.dt):
                break  # (no joints: nothing to fit; dt is checked against the springs' step below)
            alpha *= ratio ** 2
        else:
            raise SolverError(f"could not fit the penalties to dt = {dt:g} s (critical-step iteration did not "
                              "converge); give kp= instead")
        dt_run = float(dt)
        if nj == 0 and dt_run > crit.dt:
            raise SolverError(f"dt = {dt_run:g} s is above the critical time step {crit.dt:.4g} s of this model "
                              "(it has no joints to soften: its springs set the step); use a smaller dt")
    else:
        policy = "kp"
        alpha = 1.0
        if isinstance(kp, dict):
            unknown = set(kp) - set(cs.joint_names)
            if unknown:
                raise SolverError(f"kp given for unknown joints {sorted(unknown)}; joints: {cs.joint_names}")
            missing = [n for n in cs.joint_names if n not in kp]
            if missing:
                raise SolverError(f"kp must be given for every joint (missing {missing}) or as one number")
            kpv = np.array([float(kp[n]) for n in cs.joint_names])
        else:
            kpv = np.full(nj, float(kp))
        if not np.all((kpv > 0) & np.isfinite(kpv)):
            raise SolverError(f"kp must be positive numbers (N/m), got {kp!r}")
        cpv = 2.0 * zeta * np.sqrt(kpv * m_eff)
        crit = critical_step(sys, t0, q0, v0, kpv, cpv, offsets(kpv), method=method)
        dt_run = safety * crit.dt if dt is None else float(dt)
    shares = energy_shares(sys, cs, q0, crit.mode, kpv, cpv, crit.mu) if math.isfinite(crit.dt) else {}
    lim, share = max(shares.items(), key=lambda kv: kv[1]) if shares else ("-", 0.0)
    om_j = np.sqrt(kpv / m_eff)
    zeta_j = cpv / (2.0 * np.sqrt(kpv * m_eff))
    joint_dt = np.array([stable_omega_dt(z) for z in zeta_j]) / om_j
    spring_dt = []
    for i, sp in enumerate(cs.model["springs"]):
        if sp["k"] > 0 and math.isfinite(m_s[i]):
            om_s = math.sqrt(sp["k"] / m_s[i])
            spring_dt.append(stable_omega_dt(sp["c"] / (2 * math.sqrt(sp["k"] * m_s[i]))) / om_s)
        else:
            spring_dt.append(math.inf)
    return PenaltyPlan(policy, dt_run, kpv, cpv, offsets(kpv), zeta, float(safety), crit.dt, crit.method, lim,
                       share, shares, m_eff, joint_dt, m_s, np.array(spring_dt), alpha,
                       list(cs.joint_names), list(cs.spring_names))
