// The FE path's stepper for spatial scenes (explicit.hpp): bodies with a unit quaternion and a
// body-frame angular momentum, the rotation split as NO_SQUISH (kick: applied torque only; drift:
// the free rigid body by exact rotations about the principal axes 1, 2, 3, 2, 1), penalty joints
// as compositions of three row kinds (point coincidence with eq. 6, a . d, a . u), springs,
// torques, point forces and joint actuators. Forces are accumulated in the world frame. The set-up
// (principal axes, the fast-path joint structs) is in explicit_spatial_setup.cpp.
#include <algorithm>
#include <cmath>

#include "twinbody/explicit.hpp"
#include "twinbody/forces/spring.hpp"
#include "twinbody/penalty.hpp"

namespace twinbody {

namespace {

// ---- small fixed-size helpers (row-major 3x3) --------------------------------------------------
inline void mul(const double* R, const double* x, double* y) {  // y = R x
  y[0] = R[0] * x[0] + R[1] * x[1] + R[2] * x[2];
  y[1] = R[3] * x[0] + R[4] * x[1] + R[5] * x[2];
  y[2] = R[6] * x[0] + R[7] * x[1] + R[8] * x[2];
}
inline void mul_t(const double* R, const double* x, double* y) {  // y = R^T x
  y[0] = R[0] * x[0] + R[3] * x[1] + R[6] * x[2];
  y[1] = R[1] * x[0] + R[4] * x[1] + R[7] * x[2];
  y[2] = R[2] * x[0] + R[5] * x[1] + R[8] * x[2];
}
inline void cross(const double* a, const double* b, double* c) {
  c[0] = a[1] * b[2] - a[2] * b[1];
  c[1] = a[2] * b[0] - a[0] * b[2];
  c[2] = a[0] * b[1] - a[1] * b[0];
}
inline double dot(const double* a, const double* b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

// R(e), body (principal) to world, spatial.hpp's formula
inline void rotation(const double* e, double* R) {
  const double e0 = e[0], e1 = e[1], e2 = e[2], e3 = e[3];
  const double d = e0 * e0 - e1 * e1 - e2 * e2 - e3 * e3;
  R[0] = d + 2 * e1 * e1;
  R[1] = 2 * (e1 * e2 - e0 * e3);
  R[2] = 2 * (e1 * e3 + e0 * e2);
  R[3] = 2 * (e1 * e2 + e0 * e3);
  R[4] = d + 2 * e2 * e2;
  R[5] = 2 * (e2 * e3 - e0 * e1);
  R[6] = 2 * (e1 * e3 - e0 * e2);
  R[7] = 2 * (e2 * e3 + e0 * e1);
  R[8] = d + 2 * e3 * e3;
}

// Hamilton product c = a * b (R(a * b) = R(a) R(b))
inline void qmul(const double* a, const double* b, double* c) {
  c[0] = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3];
  c[1] = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2];
  c[2] = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1];
  c[3] = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0];
}

// cos and sin of a half angle b without a libm call where b is small: Taylor to b^2 / b^3 below
// 1e-4 (next terms < 5e-18 of 1, 1e-22), to b^4 / b^5 below 1e-3 (< 2e-21), to b^8 / b^9 below
// 0.05 (< 3e-20)
inline void half_cos_sin(double b, double& c, double& s) {
  const double b2 = b * b, ab = std::abs(b);
  if (ab < 1e-4) {
    c = 1.0 - 0.5 * b2;
    s = b * (1.0 - b2 * (1.0 / 6.0));
  } else if (ab < 1e-3) {
    c = 1.0 - b2 * (0.5 - b2 * (1.0 / 24.0));
    s = b * (1.0 - b2 * ((1.0 / 6.0) - b2 * (1.0 / 120.0)));
  } else if (ab < 0.05) {
    c = 1.0 - b2 * (1.0 / 2) * (1.0 - b2 * (1.0 / 12) * (1.0 - b2 * (1.0 / 30) * (1.0 - b2 * (1.0 / 56))));
    s = b * (1.0 - b2 * (1.0 / 6) * (1.0 - b2 * (1.0 / 20) * (1.0 - b2 * (1.0 / 42) * (1.0 - b2 * (1.0 / 72)))));
  } else {
    c = std::cos(b);
    s = std::sin(b);
  }
}

// The exact flow of Pi_k^2 / (2 I_k) for time tau: rotation about the principal axis k by
// a = tau w_k; Pi turns about e_k by -a (body frame), e <- e * (cos a/2, sin a/2 e_k).
template <int K>
inline void axis_flow(double* p, double* e, const double* iI, double tau) {
  constexpr int I = (K + 1) % 3, J = (K + 2) % 3;
  const double a = tau * p[K] * iI[K];
  double c2, s2;
  half_cos_sin(0.5 * a, c2, s2);
  const double c = c2 * c2 - s2 * s2, s = 2.0 * s2 * c2;
  const double pi = p[I], pj = p[J];
  p[I] = c * pi + s * pj;
  p[J] = -s * pi + c * pj;
  const double e0 = e[0], ek = e[1 + K], ei = e[1 + I], ej = e[1 + J];
  e[0] = c2 * e0 - s2 * ek;
  e[1 + K] = c2 * ek + s2 * e0;
  e[1 + I] = c2 * ei + s2 * ej;
  e[1 + J] = c2 * ej - s2 * ei;
}

struct SpatialRigid {
  // kick: v += dt F/m, Pi += dt R^T T (applied torque only); returns F_drive . v_n, F_damp . v_n
  static inline void kick(ExBody3& B, double dt, double& drive_power, double& damp_power) {
    const double h = 0.5 * dt;
    double TB[3];
    mul_t(B.R, B.t, TB);
    double vm[3], wm[3], wWm[3];
    for (int i = 0; i < 3; ++i) {
      vm[i] = B.v[i] + h * B.im * B.f[i];
      wm[i] = B.iI[i] * (B.p[i] + h * TB[i]);
    }
    mul(B.R, wm, wWm);
    drive_power += dot(B.pf, vm) + dot(B.pt, wWm);
    damp_power += dot(B.df, vm) + dot(B.dt, wWm);
    for (int i = 0; i < 3; ++i) {
      B.v[i] += dt * B.im * B.f[i];
      B.p[i] += dt * TB[i];
      B.pv[i] = B.v[i] + h * B.im * B.f[i];  // v~_{n+1} for the physical dampers of F_{n+1}
      B.dp[i] = h * TB[i];
    }
  }
  // drift: r += dt v; the free rigid body for dt (symmetric splitting 1, 2, 3, 2, 1); R and wW at q_{n+1}
  static inline void drift(ExBody3& B, double dt) {
    for (int i = 0; i < 3; ++i) B.r[i] += dt * B.v[i];
    const double h = 0.5 * dt;
    axis_flow<0>(B.p, B.e, B.iI, h);
    axis_flow<1>(B.p, B.e, B.iI, h);
    axis_flow<2>(B.p, B.e, B.iI, dt);
    axis_flow<1>(B.p, B.e, B.iI, h);
    axis_flow<0>(B.p, B.e, B.iI, h);
    const double n2 = B.e[0] * B.e[0] + B.e[1] * B.e[1] + B.e[2] * B.e[2] + B.e[3] * B.e[3];
    const double sc = 1.5 - 0.5 * n2;  // 1/sqrt(n2) to O((n2 - 1)^2): n2 - 1 is rounding
    for (int i = 0; i < 4; ++i) B.e[i] *= sc;
    rotation(B.e, B.R);
    const double w[3] = {B.iI[0] * B.p[0], B.iI[1] * B.p[1], B.iI[2] * B.p[2]};
    mul(B.R, w, B.wW);
    // predicted w_{n+1} (physical dampers): half a kick of the torque further (dp in the frame
    // before the drift's rotation: an O(dt^2) difference)
    const double wp[3] = {B.iI[0] * (B.p[0] + B.dp[0]), B.iI[1] * (B.p[1] + B.dp[1]), B.iI[2] * (B.p[2] + B.dp[2])};
    mul(B.R, wp, B.pwW);
  }
};

// add a world force F at world offset P (from the centre) to a body's total, with part accumulators
inline void add_at(double* f, double* t, const double* P, const double* F) {
  double m[3];
  cross(P, F, m);
  for (int i = 0; i < 3; ++i) {
    f[i] += F[i];
    t[i] += m[i];
  }
}

struct Flags {
  double eps2, lim2, ang2;
  int flag = -1;
  double flag_val = 0.0;
};

// One spatial penalty joint: rows, multipliers, forces on both bodies (explicit.hpp, ExJoint3).
// G0: body 0 is the ground (identity, at rest: its vectors are the world ones).
//   point rows:  e = d - c, lambda = kp e + cp (e . d_dot) e / (|e|^2 + eps^2)     (eq. 6)
//   a . d rows:  C_dot = a . (d_dot + d x w0)  (since (w0 x a) . d = a . (d x w0))
//   a . u rows:  C_dot = (w0 - w1) . (a x u)
// Forces: -lambda (G^T) gives, on body 1, F = -sum lambda_r (point and a . d directions) at p1 and
// the couples +lambda (a x u); on body 0, -F_point at p0, -F_ad at p1 (the a . d rows' force acts
// where the rows measure, hence the couple), and -lambda (a x u).
template <int NP, int ND, int NR, bool G0, bool kRecord>
inline void penalty3(const ExJoint3& J, ExBody3* B, Flags& fl, double* lam, double* e, double& vpen) {
  ExBody3& A = B[J.b0];
  ExBody3& C = B[J.b1];
  double P0[3] = {0, 0, 0}, P1[3] = {0, 0, 0}, d[3], dd[3];
  double w1[3] = {0, 0, 0};
  if (!J.z1) {
    mul(C.R, J.s1, P1);
    cross(C.wW, P1, w1);
  }
  if constexpr (G0) {
    for (int i = 0; i < 3; ++i) {
      P0[i] = J.s0[i];
      d[i] = C.r[i] + P1[i] - P0[i];
      dd[i] = C.v[i] + w1[i];
    }
  } else {
    double w0[3] = {0, 0, 0};
    if (!J.z0) {
      mul(A.R, J.s0, P0);
      cross(A.wW, P0, w0);
    }
    for (int i = 0; i < 3; ++i) {
      d[i] = C.r[i] + P1[i] - A.r[i] - P0[i];
      dd[i] = C.v[i] + w1[i] - A.v[i] - w0[i];
    }
  }
  double aw[ExJoint3::kMaxVectors][3];  // the body-0 vectors a, world
  if constexpr (ND > 0 || NR > 0) {
    for (int k = 0; k < J.na; ++k) {
      if constexpr (G0) {
        for (int i = 0; i < 3; ++i) aw[k][i] = J.va[k][i];
      } else {
        mul(A.R, J.va[k], aw[k]);
      }
    }
  }
  double Fp[3] = {0, 0, 0}, Fpd[3] = {0, 0, 0};  // point rows: on body 1 at p1, minus on body 0 at p0
  double Fa[3] = {0, 0, 0}, Fad[3] = {0, 0, 0};  // a . d rows: on body 1, minus on body 0, both at p1
  double Tc[3] = {0, 0, 0}, Tcd[3] = {0, 0, 0};  // a . u rows: couple on body 1, minus on body 0
  double et2 = 0.0, er2 = 0.0;
  int r = 0;
  if constexpr (NP == 3) {
    double ee[3];
    for (int i = 0; i < 3; ++i) ee[i] = d[i] - J.off[i];
    const double n2 = dot(ee, ee);
    const double g = penalty::point_gain(J.cp[0], n2, dot(ee, dd), fl.eps2);
    for (int i = 0; i < 3; ++i) {
      double ld;
      const double l = penalty::point_row(J.kp[0], g, ee[i], ld);
      Fp[i] = -l;
      Fpd[i] = -ld;
      if constexpr (kRecord) {
        lam[J.row + i] = l;
        e[J.row + i] = ee[i];
      }
    }
    et2 += n2;
    if constexpr (kRecord) vpen += penalty::energy(J.kp[0], n2);
    r = 3;
  }
  if constexpr (ND > 0) {
    double vr[3];
    if constexpr (G0) {
      for (int i = 0; i < 3; ++i) vr[i] = dd[i];
    } else {
      cross(d, A.wW, vr);
      for (int i = 0; i < 3; ++i) vr[i] += dd[i];
    }
    for (int k = 0; k < ND; ++k, ++r) {
      const double* av = aw[J.ia[r]];
      const double ee = dot(av, d) - J.off[r];
      double ld;
      const double l = penalty::row(J.kp[r], J.cp[r], ee, dot(av, vr), ld);
      for (int i = 0; i < 3; ++i) {
        Fa[i] -= l * av[i];
        Fad[i] -= ld * av[i];
      }
      et2 += ee * ee;
      if constexpr (kRecord) {
        lam[J.row + r] = l;
        e[J.row + r] = ee;
        vpen += penalty::row_energy(J.kp[r], ee);
      }
    }
  }
  if constexpr (NR > 0) {
    double uw[ExJoint3::kMaxVectors][3];  // the body-1 vectors u, world
    for (int k = 0; k < J.nu; ++k) mul(C.R, J.vu[k], uw[k]);
    double dw[3];
    for (int i = 0; i < 3; ++i) dw[i] = G0 ? -C.wW[i] : A.wW[i] - C.wW[i];
    for (int k = 0; k < NR; ++k, ++r) {
      const double *av = aw[J.ia[r]], *uv = uw[J.iu[r]];
      double axu[3];
      cross(av, uv, axu);
      const double ee = dot(av, uv) - J.off[r];
      double ld;
      const double l = penalty::row(J.kp[r], J.cp[r], ee, dot(dw, axu), ld);
      for (int i = 0; i < 3; ++i) {
        Tc[i] += l * axu[i];
        Tcd[i] += ld * axu[i];
      }
      er2 += ee * ee;
      if constexpr (kRecord) {
        lam[J.row + r] = l;
        e[J.row + r] = ee;
        vpen += penalty::row_energy(J.kp[r], ee);
      }
    }
  }
  // body 1: F = Fp + Fa at P1 plus Tc; body 0: -Fp at P0, -Fa at P0 + d, -Tc
  double F[3], Fd[3];
  for (int i = 0; i < 3; ++i) {
    F[i] = Fp[i] + Fa[i];
    Fd[i] = Fpd[i] + Fad[i];
  }
  double m1[3] = {0, 0, 0}, md1[3] = {0, 0, 0};
  if (!J.z1) {
    cross(P1, F, m1);
    cross(P1, Fd, md1);
  }
  for (int i = 0; i < 3; ++i) {
    C.f[i] += F[i];
    C.t[i] += m1[i] + Tc[i];
    C.df[i] += Fd[i];
    C.dt[i] += md1[i] + Tcd[i];
  }
  if constexpr (!G0) {
    double Q[3], m0[3] = {0, 0, 0}, md0[3] = {0, 0, 0};
    for (int i = 0; i < 3; ++i) Q[i] = P0[i] + d[i];  // p1 relative to body 0's centre
    if (NP > 0 && !J.z0) {
      cross(P0, Fp, m0);
      cross(P0, Fpd, md0);
    }
    double ma[3] = {0, 0, 0}, mad[3] = {0, 0, 0};
    if constexpr (ND > 0) {
      cross(Q, Fa, ma);
      cross(Q, Fad, mad);
    }
    for (int i = 0; i < 3; ++i) {
      A.f[i] -= F[i];
      A.t[i] -= m0[i] + ma[i] + Tc[i];
      A.df[i] -= Fd[i];
      A.dt[i] -= md0[i] + mad[i] + Tcd[i];
    }
  }
  if (!(et2 <= fl.lim2) || !(er2 <= fl.ang2)) {
    const double v = std::max(et2 / fl.lim2, er2 / fl.ang2);
    if (!(v <= fl.flag_val)) fl.flag_val = v;
    fl.flag = J.j;
  }
}

// the kernel of a composition (np, nd, nr): every one the set-up may choose (np 0 or 3, nd <= 2,
// nr <= 3; explicit_spatial_setup.cpp row_kinds), compiled once each
template <bool kRecord, bool G0, int NP, int ND>
inline void penalty3_nr(const ExJoint3& J, ExBody3* B, Flags& fl, double* lam, double* e, double& vpen) {
  switch (J.nr) {
    case 0: return penalty3<NP, ND, 0, G0, kRecord>(J, B, fl, lam, e, vpen);
    case 1: return penalty3<NP, ND, 1, G0, kRecord>(J, B, fl, lam, e, vpen);
    case 2: return penalty3<NP, ND, 2, G0, kRecord>(J, B, fl, lam, e, vpen);
    default: return penalty3<NP, ND, 3, G0, kRecord>(J, B, fl, lam, e, vpen);
  }
}
template <bool kRecord, bool G0, int NP>
inline void penalty3_nd(const ExJoint3& J, ExBody3* B, Flags& fl, double* lam, double* e, double& vpen) {
  switch (J.nd) {
    case 0: return penalty3_nr<kRecord, G0, NP, 0>(J, B, fl, lam, e, vpen);
    case 1: return penalty3_nr<kRecord, G0, NP, 1>(J, B, fl, lam, e, vpen);
    default: return penalty3_nr<kRecord, G0, NP, 2>(J, B, fl, lam, e, vpen);
  }
}
template <bool kRecord, bool G0>
inline void penalty3_shape(const ExJoint3& J, ExBody3* B, Flags& fl, double* lam, double* e, double& vpen) {
  if (J.np == 3)
    penalty3_nd<kRecord, G0, 3>(J, B, fl, lam, e, vpen);
  else
    penalty3_nd<kRecord, G0, 0>(J, B, fl, lam, e, vpen);
}

template <bool kRecord>
inline void penalty3_dispatch(const ExJoint3& J, ExBody3* B, Flags& fl, double* lam, double* e, double& vpen) {
  if (J.g0)
    penalty3_shape<kRecord, true>(J, B, fl, lam, e, vpen);
  else
    penalty3_shape<kRecord, false>(J, B, fl, lam, e, vpen);
}

}  // namespace

// ---- forces ----------------------------------------------------------------------------------

template <bool kRecord>
void ExplicitStepper::eval_forces3(double t, double* lam, double* e, ExTotals* tot) {
  if (!m_.probes.empty()) state_probes();
  ExBody3* B = b3_.data();
  const int nb1 = ground_ + 1;
  for (int i = 0; i < nb1; ++i) {
    ExBody3& b = B[i];
    for (int k = 0; k < 3; ++k) {
      b.f[k] = b.mg[k];
      b.t[k] = b.df[k] = b.dt[k] = b.pf[k] = b.pt[k] = 0.0;
    }
  }
  double vpen = 0.0;
  Flags fl{eps2_, max_sep2_, max_ang2_};
  for (const ExJoint3& J : j3_) penalty3_dispatch<kRecord>(J, B, fl, lam, e, vpen);
  int flag = fl.flag;
  double flag_val = fl.flag_val;
  if (!generic_.empty()) {
    double vg = 0.0;
    eval_generic3(t, lam, e, vg, kRecord, flag, flag_val);
    vpen += vg;
  }
  double V = 0.0;
  for (ExSpring& s : springs_) {
    ExBody3& A = B[s.b0];
    ExBody3& C = B[s.b1];
    double P0[3], P1[3], w0[3], w1[3], dv[3], dd[3];
    mul(A.R, s.s03, P0);
    mul(C.R, s.s13, P1);
    cross(A.pwW, P0, w0);  // the predicted full-step velocities
    cross(C.pwW, P1, w1);
    for (int i = 0; i < 3; ++i) {
      dv[i] = C.r[i] + P1[i] - A.r[i] - P0[i];
      dd[i] = C.pv[i] + w1[i] - A.pv[i] - w0[i];
    }
    const double L = std::sqrt(dot(dv, dv));
    double u[3] = {1.0, 0.0, 0.0};
    if (L > 0.0)
      for (int i = 0; i < 3; ++i) u[i] = dv[i] / L;
    const double Ld = dot(u, dd);
    double L0 = s.L0;
    if (s.law >= 0) {
      L0 = m_.laws[s.law].eval(t);
      if constexpr (!kRecord) {  // work of the free-length actuator over the last step, at q_{n+1}
        work_ += 0.5 * s.k * ((L - L0) * (L - L0) - (L - s.L0_prev) * (L - s.L0_prev));
        s.L0_prev = L0;
      }
    }
    const double f = spring_tension<double>(m_, m_.springs[s.i], d_.probe.data(), L, Ld, L0, t), fd = s.c * Ld;
    // tension pulls point 1 towards point 0: +f u on body 0, -f u on body 1
    const double F[3] = {f * u[0], f * u[1], f * u[2]}, mF[3] = {-F[0], -F[1], -F[2]};
    const double D[3] = {fd * u[0], fd * u[1], fd * u[2]}, mD[3] = {-D[0], -D[1], -D[2]};
    add_at(A.f, A.t, P0, F);
    add_at(C.f, C.t, P1, mF);
    add_at(A.df, A.dt, P0, D);
    add_at(C.df, C.dt, P1, mD);
    if (s.applied) {  // a tension law's force is drive work
      add_at(A.pf, A.pt, P0, F);
      add_at(C.pf, C.pt, P1, mF);
    }
    if constexpr (kRecord) V += 0.5 * s.k * (L - L0) * (L - L0);
  }
  const double h = 0.5 * dt_;
  for (const ExTorque& tq : torques_) {
    const double T = drive(tq.law, t, h);
    for (int i = 0; i < 3; ++i) {
      const double x = T * tq.axis[i];
      B[tq.b].t[i] += x;
      B[tq.b].pt[i] += x;
      B[tq.r].t[i] -= x;
      B[tq.r].pt[i] -= x;
    }
  }
  for (const ExForce& pf : forces_) {
    ExBody3& A = B[pf.b];
    const double F[3] = {drive(pf.law[0], t, h), drive(pf.law[1], t, h), drive(pf.law[2], t, h)};
    double P[3];
    mul(A.R, pf.s3, P);
    add_at(A.f, A.t, P, F);
    add_at(A.pf, A.pt, P, F);
  }
  for (const ExActuator3& a : act3_) {
    ExBody3& A = B[a.b0];
    ExBody3& C = B[a.b1];
    const double val = drive(a.law, t, h);
    double u[3];
    if (a.g0)
      for (int i = 0; i < 3; ++i) u[i] = a.u0[i];
    else
      mul(A.R, a.u0, u);
    const double X[3] = {val * u[0], val * u[1], val * u[2]}, mX[3] = {-X[0], -X[1], -X[2]};
    if (a.kind == 0) {  // force along u: on body 1 at its joint point, the reaction on body 0 at its
      if (a.z1) {
        for (int i = 0; i < 3; ++i) C.f[i] += X[i], C.pf[i] += X[i];
      } else {
        double P1[3];
        mul(C.R, a.s1, P1);
        add_at(C.f, C.t, P1, X);
        add_at(C.pf, C.pt, P1, X);
      }
      if (a.z0 || a.g0) {  // the ground's point: no torque to account for
        for (int i = 0; i < 3; ++i) A.f[i] += mX[i], A.pf[i] += mX[i];
      } else {
        double P0[3];
        mul(A.R, a.s0, P0);
        add_at(A.f, A.t, P0, mX);
        add_at(A.pf, A.pt, P0, mX);
      }
    } else {  // torque about u
      for (int i = 0; i < 3; ++i) {
        C.t[i] += X[i];
        C.pt[i] += X[i];
        A.t[i] -= X[i];
        A.pt[i] -= X[i];
      }
    }
  }
  sep_flag_ = flag;
  sep_val_ = flag_val;
  if constexpr (kRecord) {
    double Vg = 0.0;
    for (int i = 0; i < ground_; ++i) Vg -= dot(B[i].mg, B[i].r);
    tot->potential = V + Vg;
    tot->gravity = Vg;
    tot->penalty_energy = vpen;
  }
}

// Every joint type through the core: eval_joints() (C, G blocks in (rdot, w_B), G v) and -G^T lambda.
void ExplicitStepper::eval_generic3(double t, double* lam, double* e, double& vpen, bool record, int& flag, double& flag_val) {
  sync_frames();
  eval_joints(m_, d_, t);
  anchor_power_ = 0.0;
  for (int j : generic_) {
    const JointDef& def = m_.joints[j];
    const JointEval& ev = d_.joints[j];
    const int nt = def.rows - nrot_[j];
    double l[kMaxJointRows], ld[kMaxJointRows], ee[kMaxJointRows];
    generic_rows(j, t, ee, l, ld);
    double et2 = 0.0, er2 = 0.0;
    for (int r = 0; r < def.rows; ++r) (r < nt ? et2 : er2) += ee[r] * ee[r];
    if (!(et2 <= max_sep2_) || !(er2 <= max_ang2_)) {
      const double v = std::max(et2 / max_sep2_, er2 / max_ang2_);
      if (!(v <= flag_val)) flag_val = v;
      flag = j;
    }
    for (int k = 0; k < 2; ++k) {
      if (def.body[k] == kGround) continue;
      ExBody3& B = b3_[def.body[k]];
      const JointBlock& G = ev.G[k];
      double f[6] = {0, 0, 0, 0, 0, 0}, fd[6] = {0, 0, 0, 0, 0, 0};  // a particle's block: 3 columns
      for (int c = 0; c < G.cols(); ++c)
        for (int r = 0; r < def.rows; ++r) {
          f[c] -= G(r, c) * l[r];
          fd[c] -= G(r, c) * ld[r];
        }
      // body-frame generalized torque tau_B (conjugate to w_B) is the world torque R tau_B
      const Eigen::Matrix3d& R = d_.frames3[def.body[k]].R;
      const Vec3 tw = R * Vec3(f[3], f[4], f[5]), tdw = R * Vec3(fd[3], fd[4], fd[5]);
      for (int i = 0; i < 3; ++i) {
        B.f[i] += f[i];
        B.t[i] += tw[i];
        B.df[i] += fd[i];
        B.dt[i] += tdw[i];
      }
    }
    if (record) generic_record(j, ee, l, lam, e, vpen);
  }
}

template void ExplicitStepper::eval_forces3<true>(double, double*, double*, ExTotals*);
template void ExplicitStepper::eval_forces3<false>(double, double*, double*, ExTotals*);

// ---- reset, steps, records -------------------------------------------------------------------

void ExplicitStepper::reset3(const double* q, const double* v, double h) {
  const int nb = ground_;
  v0_.assign(6 * nb, 0.0);
  for (int i = 0; i < nb; ++i) {
    const Body& body = m_.bodies[i];
    ExBody3& B = b3_[i];
    const double* qb = q + body.iq;
    const double* vb = v + body.iv;
    if (!body.rigid()) {  // a particle: identity orientation, no angular momentum
      for (int k = 0; k < 3; ++k) {
        B.r[k] = qb[k];
        B.v[k] = B.pv[k] = vb[k];
        v0_[6 * i + k] = B.v[k];
      }
      continue;
    }
    double eb[4] = {qb[3], qb[4], qb[5], qb[6]};
    const double n = std::sqrt(eb[0] * eb[0] + eb[1] * eb[1] + eb[2] * eb[2] + eb[3] * eb[3]);
    for (double& x : eb) x /= n;
    const double pq[4] = {pq_[i][0], pq_[i][1], pq_[i][2], pq_[i][3]};
    qmul(eb, pq, B.e);
    rotation(B.e, B.R);
    const Vec3 wp = P_[i].transpose() * Vec3(vb[3], vb[4], vb[5]);
    for (int k = 0; k < 3; ++k) {
      B.r[k] = qb[k];
      B.v[k] = vb[k];
      B.p[k] = B.I[k] * wp[k];
      v0_[6 * i + k] = B.v[k];
      v0_[6 * i + 3 + k] = B.p[k];
    }
    const double w[3] = {wp[0], wp[1], wp[2]};
    mul(B.R, w, B.wW);
    for (int k = 0; k < 3; ++k) {  // the physical dampers of F_0 see v_0
      B.pv[k] = B.v[k];
      B.pwW[k] = B.wW[k];
    }
  }
  // v_{-1/2} = v_0 - dt/2 M^-1 F(t0, q0, v_{-1/2}) (Pi: in the body frame at q0), by fixed point;
  // the drive laws of the first half kick (left mode)
  laws_.set_mode(KickLaws::Mode::Left);
  for (int it = 0; it < 100; ++it) {
    eval_forces3<false>(t0_, nullptr, nullptr, nullptr);
    double change = 0.0, size = 0.0;
    for (int i = 0; i < nb; ++i) {
      ExBody3& B = b3_[i];
      double TB[3];
      mul_t(B.R, B.t, TB);
      for (int k = 0; k < 3; ++k) {
        const double vk = v0_[6 * i + k] - h * B.im * B.f[k];
        const double pk = v0_[6 * i + 3 + k] - h * TB[k];
        change = std::max({change, std::abs(vk - B.v[k]), std::abs(B.iI[k] * (pk - B.p[k]))});
        size = std::max({size, std::abs(vk), std::abs(B.iI[k] * pk)});
        B.v[k] = vk;
        B.p[k] = pk;
      }
      const double w[3] = {B.iI[0] * B.p[0], B.iI[1] * B.p[1], B.iI[2] * B.p[2]};
      mul(B.R, w, B.wW);
    }
    if (!(change > 1e-15 * size)) break;
  }
  eval_forces3<false>(t0_, nullptr, nullptr, nullptr);  // F_0 at v_{-1/2}
  // the integrals start at minus the first half kick, dt/2 F_0 . (v_{-1/2} + v_0)/2
  double drive = 0.0, damp = 0.0;
  for (int i = 0; i < nb; ++i) {
    const ExBody3& B = b3_[i];
    double TB[3], vm[3], wm[3], wWm[3];
    mul_t(B.R, B.t, TB);
    for (int k = 0; k < 3; ++k) {
      vm[k] = B.v[k] + 0.5 * h * B.im * B.f[k];
      wm[k] = B.iI[k] * (B.p[k] + 0.5 * h * TB[k]);
    }
    mul(B.R, wm, wWm);
    drive += dot(B.pf, vm) + dot(B.pt, wWm);
    damp += dot(B.df, vm) + dot(B.dt, wWm);
  }
  work_ = -h * (drive + anchor_power_);
  diss_ = h * damp;
  laws_.set_mode(KickLaws::Mode::Kick);
  eval_forces3<false>(t0_, nullptr, nullptr, nullptr);  // F_0 of the whole kick
}

long ExplicitStepper::advance3(long nsteps) {
  return step_loop<SpatialRigid>(b3_.data(), nsteps,
                                 [this](double t) { eval_forces3<false>(t, nullptr, nullptr, nullptr); });
}

// after eval_forces3<true>: q_n, v_n, a_n in the model's coordinates (body frames, not principal),
// the kinetic energy and the integrals through the first half of kick n
ExTotals ExplicitStepper::record3(double* q, double* v, double* a) {
  ExTotals tot;
  const double h = 0.5 * dt_;
  double drive = 0.0, damp = 0.0, K = 0.0, Ks = 0.0;
  for (int i = 0; i < ground_; ++i) {
    const ExBody3& B = b3_[i];
    const Body& body = m_.bodies[i];
    double TB[3], vn[3], pn[3], wn[3], vmid[3], wmid[3], wWmid[3];
    mul_t(B.R, B.t, TB);
    for (int k = 0; k < 3; ++k) {
      vn[k] = B.v[k] + h * B.im * B.f[k];
      pn[k] = B.p[k] + h * TB[k];
      wn[k] = B.iI[k] * pn[k];
      vmid[k] = 0.5 * (B.v[k] + vn[k]);
      wmid[k] = B.iI[k] * 0.5 * (B.p[k] + pn[k]);
    }
    mul(B.R, wmid, wWmid);
    drive += dot(B.pf, vmid) + dot(B.pt, wWmid);
    damp += dot(B.df, vmid) + dot(B.dt, wWmid);
    K += 0.5 * (body.mass * dot(vn, vn) + dot(pn, wn));
    for (int k = 0; k < 3; ++k)  // 1/2 v_{n-1/2} . M v_{n+1/2}, rotation with the momenta around the kick
      Ks += 0.5 * (body.mass * B.v[k] * (B.v[k] + dt_ * B.im * B.f[k]) + B.iI[k] * B.p[k] * (B.p[k] + dt_ * TB[k]));
    if (!body.rigid()) {  // a particle: position, velocity, acceleration only
      for (int k = 0; k < 3; ++k) {
        if (q) q[body.iq + k] = B.r[k];
        if (v) v[body.iv + k] = vn[k];
        if (a) a[body.iv + k] = B.im * B.f[k];
      }
      continue;
    }
    if (q) {
      const double pc[4] = {pq_[i][0], -pq_[i][1], -pq_[i][2], -pq_[i][3]};
      double eb[4];
      qmul(B.e, pc, eb);
      for (int k = 0; k < 3; ++k) q[body.iq + k] = B.r[k];
      for (int k = 0; k < 4; ++k) q[body.iq + 3 + k] = eb[k];
    }
    if (v) {
      const Vec3 w = P_[i] * Vec3(wn[0], wn[1], wn[2]);
      for (int k = 0; k < 3; ++k) {
        v[body.iv + k] = vn[k];
        v[body.iv + 3 + k] = w[k];
      }
    }
    if (a) {  // Euler: J w' = T_B - w x J w, at v_n
      double g[3];
      cross(wn, pn, g);
      const Vec3 al = P_[i] * Vec3(B.iI[0] * (TB[0] - g[0]), B.iI[1] * (TB[1] - g[1]), B.iI[2] * (TB[2] - g[2]));
      for (int k = 0; k < 3; ++k) {
        a[body.iv + k] = B.im * B.f[k];
        a[body.iv + 3 + k] = al[k];
      }
    }
  }
  tot.kinetic = K;
  tot.kinetic_shadow = Ks;
  tot.work = work_ + h * (drive + anchor_power_);
  tot.dissipated = diss_ - h * damp;
  return tot;
}

}  // namespace twinbody
