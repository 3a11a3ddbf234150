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
critical step is that of the whole linearized model at t0: M x'' + C x' + K x = 0 (velocity
coordinates; spatial bodies: (rdot_W, w_B), M with their full inertia blocks) with K the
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
from ..linalg import start_vector

# The dense companion-form eigenproblem costs (2n)^3: 0.36 s at n = 300 (chain-100) against 0.017 s
# for Lanczos, which gave the same critical step to 1e-15 on chain-30/100, the four-bar chain and
# Bricard (classically damped penalties): dense only for small models.
DENSE_MAX_DOFS = 120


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
    kp: np.ndarray                    # per joint, translational rows, N/m
    cp: np.ndarray                    # per joint, translational rows, N s/m
    offset: np.ndarray                # per row, m or rad (equilibrium start: -lambda0 / kp)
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
    kp_rot: np.ndarray = None         # per joint, rotational rows, N m/rad (nan: the joint has none)
    cp_rot: np.ndarray = None         # per joint, N m s/rad
    i_eff: np.ndarray = None          # per joint, kg m^2 (nan: no rotational rows)
    kp_rows: np.ndarray = None        # per row: what the stepper takes
    cp_rows: np.ndarray = None

    def as_stats(self) -> dict:
        rot = [k for k, x in enumerate(self.kp_rot) if np.isfinite(x)] if self.kp_rot is not None else []
        out = dict(policy=self.policy, dt=self.dt, critical_dt=self.critical_dt, limiting=self.limiting,
                   limiting_share=self.limiting_share, damping_ratio=self.damping_ratio, safety=self.safety,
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
        if not lmax > 0:
            raise SolverError(f"joint {cs.joint_names[j]!r} connects no moving body: it has no effective mass")
        m_eff[j] = 1.0 / lmax
        if nr:
            lr = inv_lmax(Wj[nt:, nt:])
            if not lr > 0:
                raise SolverError(f"joint {cs.joint_names[j]!r}: its rotational rows move no body")
            i_eff[j] = 1.0 / lr
    with np.errstate(divide="ignore"):
        m_s = np.where(ws > 0, 1.0 / np.where(ws > 0, ws, 1.0), np.inf)
    return (m_eff, m_s, i_eff) if rotational else (m_eff, m_s)


def _inv_sqrt_mass(sys):
    """M^-1/2 (sparse, block diagonal): 1/sqrt(m) on the diagonal, J^-1/2 on the inertia blocks."""
    import scipy.sparse as sp

    d = 1.0 / np.sqrt(np.asarray(sys.mass(), float))
    S = sp.lil_matrix((sys.nv, sys.nv))
    S.setdiag(d)
    for i0, J in sys.inertia_blocks():
        w, V = np.linalg.eigh(np.asarray(J))
        S[i0:i0 + 3, i0:i0 + 3] = (V / np.sqrt(w)) @ V.T
    return S.tocsr()


def _dense_matrices(sys, t, q, v, kp, cp, offset):
    """K, C of the linearization as symmetric dense arrays (small models: no sparse overhead)."""
    (Kr, Kc, Kv, n), (Cr, Cc, Cv, _) = sys.linearization(t, q, v, kp, cp, offset)
    K = np.bincount(np.asarray(Kr) * n + np.asarray(Kc), weights=Kv, minlength=n * n).reshape(n, n)
    C = np.bincount(np.asarray(Cr) * n + np.asarray(Cc), weights=Cv, minlength=n * n).reshape(n, n)
    return 0.5 * (K + K.T), 0.5 * (C + C.T)


def _dense_mass(sys) -> np.ndarray:
    M = np.diag(np.asarray(sys.mass(), float))
    for i0, J in sys.inertia_blocks():
        M[i0:i0 + 3, i0:i0 + 3] = np.asarray(J)
    return M


def _matrices(sys, t, q, v, kp, cp, offset):
    import scipy.sparse as sp

    (Kr, Kc, Kv, n), (Cr, Cc, Cv, _) = sys.linearization(t, q, v, kp, cp, offset)
    K = sp.csr_matrix((Kv, (Kr, Kc)), shape=(n, n))
    C = sp.csr_matrix((Cv, (Cr, Cc)), shape=(n, n))
    return 0.5 * (K + K.T), 0.5 * (C + C.T)


def critical_step(sys, t, q, v, kp, cp, offset, *, method: str | None = None) -> CriticalStep:
    """Critical step of the linearized model at (t, q, v) with these penalties (module docstring)."""
    m = np.asarray(sys.mass(), float)
    n = len(m)
    blocks = sys.inertia_blocks()
    if method is None:
        method = "dense" if n <= DENSE_MAX_DOFS else "modal"
    if method == "dense":
        Kd, Cd = _dense_matrices(sys, t, q, v, kp, cp, offset)
        A = np.zeros((2 * n, 2 * n))
        A[:n, n:] = np.eye(n)
        if blocks:  # spatial bodies: M^-1 with the full inertia blocks
            Minv = np.linalg.inv(_dense_mass(sys))
            A[n:, :n] = Minv @ Kd / 4.0
            A[n:, n:] = Minv @ Cd / 2.0
        else:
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

    K, C = _matrices(sys, t, q, v, kp, cp, offset)
    s = _inv_sqrt_mass(sys) if blocks else sp.diags(1.0 / np.sqrt(m))
    Ks = (s @ K @ s).tocsc()
    Cs = (s @ C @ s).tocsc()
    k = min(8, n - 1)
    lam, phi = eigsh(Ks, k=k, which="LA", tol=1e-8, v0=start_vector(n))
    best = (math.inf, None, 0.0)
    for i in range(len(lam)):
        if lam[i] <= 0:
            continue
        om = math.sqrt(lam[i])
        zeta = float(phi[:, i] @ (Cs @ phi[:, i])) / (2.0 * om)
        dti = stable_omega_dt(zeta) / om
        if dti < best[0]:
            best = (dti, s @ phi[:, i], 1.0 / dti)
    x = best[1] if best[1] is not None else np.zeros(n)
    return CriticalStep(best[0], x / (np.linalg.norm(x) or 1.0), best[2], "modal (Lanczos)")


def energy_shares(sys, cs, q, x, kp, cp, mu) -> dict[str, float]:
    """Share of each joint and spring in the mode x's x^T (K + 2 mu C) x (penalty and spring terms);
    kp, cp per row."""
    model = cs.model
    _, Gx, Ld = sys.joint_values(q, x)
    out = {}
    for j, (name, (r0, nr)) in enumerate(zip(cs.joint_names, cs.joint_rows)):
        sl = slice(r0, r0 + nr)
        out[f"joint {name!r}"] = float(np.sum((kp[sl] + 2 * mu * cp[sl]) * Gx[sl] ** 2))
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
    m_eff, m_s, i_eff = effective_masses(sys, cs, q0, rotational=True)
    rows = cs.joint_rows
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
    if kp is None:
        policy = "dt"
        om = safety * stable_omega_dt(zeta) / dt
        kp0 = per_row(m_eff * om ** 2, i_eff0 * om ** 2)
        cp0 = per_row(2.0 * zeta * m_eff * om, 2.0 * zeta * i_eff0 * om)
        alpha = 1.0
        for _ in range(30):
            kpr, cpr = alpha * kp0, math.sqrt(alpha) * cp0
            crit = critical_step(sys, t0, q0, v0, kpr, cpr, offsets(kpr), method=method)
            ratio = crit.dt * safety / dt
            if abs(ratio - 1.0) < 1e-10 or nj == 0 or not math.isfinite(crit.dt):
                break  # (no joints: nothing to fit; dt is checked against the springs' step below)
            alpha *= ratio ** 2
        else:
            raise SolverError(f"could not fit the penalties to dt = {dt:g} s (critical-step iteration did not "
                              "converge); give kp= instead")
        kpv, cpv = alpha * m_eff * om ** 2, math.sqrt(alpha) * 2.0 * zeta * m_eff * om
        kprot = np.where(has_rot, alpha * i_eff0 * om ** 2, np.nan)
        cprot = np.where(has_rot, math.sqrt(alpha) * 2.0 * zeta * i_eff0 * om, np.nan)
        dt_run = float(dt)
        if nj == 0 and dt_run > crit.dt:
            raise SolverError(f"dt = {dt_run:g} s is above the critical time step {crit.dt:.4g} s of this model "
                              "(it has no joints to soften: its springs set the step); use a smaller dt")
    else:
        policy = "kp"
        alpha = 1.0
        kpv, kprot = _given_kp(kp, cs, m_eff, i_eff, has_rot)
        cpv = 2.0 * zeta * np.sqrt(kpv * m_eff)
        cprot = np.where(has_rot, 2.0 * zeta * np.sqrt(np.where(has_rot, kprot, 0.0) * i_eff0), np.nan)
        kpr, cpr = per_row(kpv, np.nan_to_num(kprot)), per_row(cpv, np.nan_to_num(cprot))
        crit = critical_step(sys, t0, q0, v0, kpr, cpr, offsets(kpr), method=method)
        dt_run = safety * crit.dt if dt is None else float(dt)
    shares = energy_shares(sys, cs, q0, crit.mode, kpr, cpr, crit.mu) if math.isfinite(crit.dt) else {}
    lim, share = max(shares.items(), key=lambda kv: kv[1]) if shares else ("-", 0.0)
    om_j = np.sqrt(kpv / m_eff)
    zeta_j = cpv / (2.0 * np.sqrt(kpv * m_eff))
    joint_dt = np.array([stable_omega_dt(z) for z in zeta_j]) / om_j
    for j in np.flatnonzero(has_rot):  # a joint's own step: the smaller of its two groups'
        om_r = math.sqrt(kprot[j] / i_eff[j])
        joint_dt[j] = min(joint_dt[j], stable_omega_dt(cprot[j] / (2.0 * math.sqrt(kprot[j] * i_eff[j]))) / om_r)
    spring_dt = []
    for i, sp in enumerate(cs.model["springs"]):
        if sp["k"] > 0 and math.isfinite(m_s[i]):
            om_s = math.sqrt(sp["k"] / m_s[i])
            spring_dt.append(stable_omega_dt(sp["c"] / (2 * math.sqrt(sp["k"] * m_s[i]))) / om_s)
        else:
            spring_dt.append(math.inf)
    return PenaltyPlan(policy, dt_run, kpv, cpv, offsets(kpr), zeta, float(safety), crit.dt, crit.method, lim,
                       share, shares, m_eff, joint_dt, m_s, np.array(spring_dt), alpha,
                       list(cs.joint_names), list(cs.spring_names), kprot, cprot, i_eff, kpr, cpr)


def _given_kp(kp, cs, m_eff, i_eff, has_rot):
    """kp given by the user: one number, or a dict per joint of numbers or (kp, kp_rot) pairs
    (N/m, N m/rad); a number alone gives the rotational rows kp I_eff / m_eff (the same frequency)."""
    names = cs.joint_names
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
            kr = (float(x[1]) if pair else kt * i_eff[j] / m_eff[j]) if has_rot[j] else np.nan
        except (TypeError, ValueError, IndexError):
            raise SolverError(f"kp for joint {names[j]!r} must be a number (N/m) or a pair (N/m, N m/rad), "
                              f"got {x!r}") from None
        if not (kt > 0 and math.isfinite(kt)) or (has_rot[j] and not (kr > 0 and math.isfinite(kr))):
            raise SolverError(f"kp must be positive numbers (N/m, N m/rad), got {kp!r}")
        kpv[j], kprot[j] = kt, kr
    return kpv, kprot
