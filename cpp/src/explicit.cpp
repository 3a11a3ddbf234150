// The FE path's stepper, one copy over the body kind (explicit_stepper.hpp): penalty joints and
// central-difference stepping (the scheme: explicit.hpp, docs/fe-path.md).
#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "twinbody/explicit_stepper.hpp"
#include "twinbody/forces/spring.hpp"
#include "twinbody/penalty.hpp"

namespace twinbody {

namespace {

using namespace fe;

// One spatial penalty joint: rows, multipliers, forces on both bodies (ExJoint3).
// G0: body 0 is the ground (identity, at rest: its vectors are the world ones).
//   point rows:  e = d - c, lambda = kp e + cp (e . d_dot) e / (|e|^2 + eps^2)     (eq. 6)
//   a . d rows:  C_dot = a . (d_dot + d x w0)  (since (w0 x a) . d = a . (d x w0))
//   a . u rows:  C_dot = (w0 - w1) . (a x u)
// Forces: -lambda (G^T) gives, on body 1, F = -sum lambda_r (point and a . d directions) at p1 and
// the couples +lambda (a x u); on body 0, -F_point at p0, -F_ad at p1 (the a . d rows' force acts
// where the rows measure, hence the couple), and -lambda (a x u).
template <int NP, int ND, int NR, bool G0, bool kRecord>
void penalty3(const ExJoint3& J, ExBody3* B, ExFlags& fl, double* lam, double* e, double& vpen) {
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
    const double n2 = dot3(ee, ee);
    const double g = penalty::point_gain(J.cp[0], n2, dot3(ee, dd), fl.eps2);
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
      const double ee = dot3(av, d) - J.off[r];
      double ld;
      const double l = penalty::row(J.kp[r], J.cp[r], ee, dot3(av, vr), ld);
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
      const double ee = dot3(av, uv) - J.off[r];
      double ld;
      const double l = penalty::row(J.kp[r], J.cp[r], ee, dot3(dw, axu), ld);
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
  if constexpr (kRecord) fl.reaction(J.j, F[0] * F[0] + F[1] * F[1] + F[2] * F[2]);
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
  fl.check(J.j, et2, er2);
}

// the kernel of a composition (np, nd, nr): every one the set-up may choose (np 0 or 3, nd <= 2,
// nr <= 3, np + nd + nr = the joint's rows <= kMaxJointRows; RowKinds::composition), compiled once
// each; the compositions with more rows than a joint has are not compiled (their rows would index
// past ExJoint3's arrays)
template <bool kRecord, bool G0, int NP, int ND, int NR>
void penalty3_fit(const ExJoint3& J, ExBody3* B, ExFlags& fl, double* lam, double* e, double& vpen) {
  if constexpr (NP + ND + NR <= kMaxJointRows) penalty3<NP, ND, NR, G0, kRecord>(J, B, fl, lam, e, vpen);
}
template <bool kRecord, bool G0, int NP, int ND>
void penalty3_nr(const ExJoint3& J, ExBody3* B, ExFlags& fl, double* lam, double* e, double& vpen) {
  switch (J.nr) {
    case 0: return penalty3_fit<kRecord, G0, NP, ND, 0>(J, B, fl, lam, e, vpen);
    case 1: return penalty3_fit<kRecord, G0, NP, ND, 1>(J, B, fl, lam, e, vpen);
    case 2: return penalty3_fit<kRecord, G0, NP, ND, 2>(J, B, fl, lam, e, vpen);
    default: return penalty3_fit<kRecord, G0, NP, ND, 3>(J, B, fl, lam, e, vpen);
  }
}
template <bool kRecord, bool G0, int NP>
void penalty3_nd(const ExJoint3& J, ExBody3* B, ExFlags& fl, double* lam, double* e, double& vpen) {
  switch (J.nd) {
    case 0: return penalty3_nr<kRecord, G0, NP, 0>(J, B, fl, lam, e, vpen);
    case 1: return penalty3_nr<kRecord, G0, NP, 1>(J, B, fl, lam, e, vpen);
    default: return penalty3_nr<kRecord, G0, NP, 2>(J, B, fl, lam, e, vpen);
  }
}
template <bool kRecord, bool G0>
void penalty3_shape(const ExJoint3& J, ExBody3* B, ExFlags& fl, double* lam, double* e, double& vpen) {
  if (J.np == 3)
    penalty3_nd<kRecord, G0, 3>(J, B, fl, lam, e, vpen);
  else
    penalty3_nd<kRecord, G0, 0>(J, B, fl, lam, e, vpen);
}

}  // namespace

template <bool kRecord>
void SpatialKind::penalty(const Joint& J, Body* B, ExFlags& fl, double* lam, double* e, double& vpen) {
  if (J.g0)
    penalty3_shape<kRecord, true>(J, B, fl, lam, e, vpen);
  else
    penalty3_shape<kRecord, false>(J, B, fl, lam, e, vpen);
}

std::unique_ptr<ExplicitStepper> make_explicit_stepper(const Model& m) {
  if (m.dim == 3) return std::make_unique<FeStepper<SpatialKind>>(m);
  return std::make_unique<FeStepper<PlanarKind>>(m);
}

// (t, bodies) => F_n = gravity + penalties (fast kernels, then the generic rows) + springs +
// drives; in record mode also lambda, e and the energies. Springs with a free-length law add
// their actuator work (hot mode only).
template <class Kind>
template <bool kRecord, bool kStep>
void FeStepper<Kind>::eval_forces(double t, double* lam, double* e, ExTotals* tot) {
  constexpr int D = Kind::kDim;
  if (!m_.probes.empty()) Kind::probes(m_, d_, b_.data(), ground_, pr_);
  Body* B = b_.data();
  const int nb1 = ground_ + 1;
  for (int i = 0; i < nb1; ++i) Kind::clear(B[i]);
  double vpen = 0.0;
  ExFlags fl{eps2_, max_sep2_, max_ang2_};
  if constexpr (kRecord) fl.nj = m_.scene_joints();
  for (const Joint& J : fast_) Kind::template penalty<kRecord>(J, B, fl, lam, e, vpen);
  if (!generic_.empty()) {
    double vg = 0.0;
    eval_generic(t, lam, e, vg, kRecord, fl);
    vpen += vg;
  }
  double V = 0.0;
  for (ExSpring& s : springs_) {
    Body& A = B[s.b0];
    Body& C = B[s.b1];
    double P0[D], P1[D], d[D], dd[D];
    Kind::spring_points(A, C, s, P0, P1, d, dd);  // dd at the predicted full-step velocities
    const double L = std::sqrt(fe::dot<D>(d, d));
    double u[D] = {1.0};
    if (L > 0.0)
      for (int i = 0; i < D; ++i) u[i] = d[i] / L;
    const double Ld = fe::dot<D>(u, dd);
    double L0 = s.L0;
    if (s.law >= 0) {
      L0 = m_.laws[s.law].eval(t);
      if constexpr (kStep) {  // work of the free-length actuator over the last step, at q_{n+1}
        work_ += 0.5 * s.k * ((L - L0) * (L - L0) - (L - s.L0_prev) * (L - s.L0_prev));
        s.L0_prev = L0;
      }
    }
    const double f = spring_tension<double>(m_, m_.springs[s.i], d_.probe.data(), L, Ld, L0, t);  // tension
    // tension pulls point 1 towards point 0: +f u on body 0, -f u on body 1
    Kind::add_tension(A, C, P0, P1, u, f, s.c * Ld, s.applied);  // a tension law's force is drive work
    if constexpr (kRecord) V += 0.5 * s.k * (L - L0) * (L - L0);
  }
  const double h = 0.5 * dt_;
  for (const ExTorque& tq : torques_) Kind::add_torque(B[tq.b], B[tq.r], drive(tq.law, t, h), tq.axis);
  for (const ExForce& pf : forces_) {
    double F[D];
    for (int k = 0; k < D; ++k) F[k] = drive(pf.law[k], t, h);
    Kind::add_point_force(B[pf.b], pf.s, F);
  }
  if constexpr (D == 3)
    for (const ExActuator3& a : act3_) Kind::add_actuator(B[a.b0], B[a.b1], a, drive(a.law, t, h));
  sep_flag_ = fl.flag;
  sep_val_ = fl.flag_val;
  if constexpr (!kRecord) rec_n_ = -1;  // F_n changed (or may have): a record evaluates again
  if constexpr (kRecord && kStep) rec_n_ = n_;
  if constexpr (kRecord) {
    double Vg = 0.0;
    for (int i = 0; i < ground_; ++i) Vg -= Kind::gravity_potential(B[i]);
    tot->potential = V + Vg;
    tot->gravity = Vg;
    tot->penalty_energy = vpen;
    tot->reaction = std::sqrt(fl.react2);
  }
}

// Every joint type through the core: eval_joints() (C, G blocks, G v), the deflections ee = C - c,
// the multipliers l and their damper parts ld (penalty.hpp), -G^T lambda on the bodies (spatial:
// G in (rdot, w_B)), the motions' anchor power
template <class Kind>
void FeStepper<Kind>::eval_generic(double t, double* lam, double* e, double& vpen, bool record, ExFlags& fl) {
  sync_frames();
  eval_joints(m_, d_, t);
  anchor_power_ = 0.0;
  for (int j : generic_) {
    const JointDef& def = m_.joints[j];
    const JointEval& ev = d_.joints[j];
    const double* kp = kp_.data() + def.row;
    const double* cp = cp_.data() + def.row;
    double l[kMaxJointRows], ld[kMaxJointRows], ee[kMaxJointRows];
    for (int r = 0; r < def.rows; ++r) ee[r] = ev.C[r] - off_[def.row + r];
    if (motion_[j]) anchor_power_ += anchor_power(m_, def, kp[0], ee[0], t);
    penalty::joint_rows<Kind::kDim>(def.rows, joint_info(def.type).point_rows, kp, cp, ee, ev.Cd, eps2_, l, ld);
    const int nt = Kind::kAngleLimit ? def.rows - nrot_[j] : def.rows;
    double et2 = 0.0, er2 = 0.0;
    for (int r = 0; r < def.rows; ++r) (r < nt ? et2 : er2) += ee[r] * ee[r];
    fl.check(j, et2, er2);
    const int kr = def.body[1] != kGround ? 1 : 0;  // the body the reaction is reported on (outputs.cpp)
    for (int k = 0; k < 2; ++k) {
      if (def.body[k] == kGround) continue;
      const JointBlock& G = ev.G[k];
      double f[Kind::kNv] = {}, fd[Kind::kNv] = {};  // a particle's block has kDim columns: no torque
      for (int c = 0; c < G.cols(); ++c)
        for (int r = 0; r < def.rows; ++r) {
          f[c] -= G(r, c) * l[r];
          fd[c] -= G(r, c) * ld[r];
        }
      if (record && k == kr) fl.reaction(j, fe::dot<Kind::kDim>(f, f));  // (the leading kDim: the force)
      Kind::add_generalized(b_[def.body[k]], d_, def.body[k], f, fd);
    }
    if (record)
      for (int r = 0; r < def.rows; ++r) {
        lam[def.row + r] = l[r];
        e[def.row + r] = ee[r];
        vpen += penalty::row_energy(kp_[def.row + r], ee[r]);
      }
  }
}

template <class Kind>
void FeStepper<Kind>::reset(double t0, const double* q, const double* v, double dt) {
  if (!(dt > 0.0) || !std::isfinite(dt)) throw std::invalid_argument("dt must be a positive finite number");
  t0_ = t0;
  dt_ = dt;
  n_ = 0;
  status_ = ExStatus::Ok;
  fail_joint_ = -1;
  fail_value_ = 0.0;
  laws_.rewind();
  for (ExSpring& s : springs_) s.L0_prev = s.law >= 0 ? m_.laws[s.law].eval(t0) : s.L0;
  work_ = diss_ = 0.0;
  const double h = 0.5 * dt;
  kp_ = kp_set_;
  cp_ = cp_set_;
  push_penalty();
  const int nb = ground_;
  constexpr int n0 = Kind::kV0;
  v0_.assign(n0 * nb, 0.0);
  for (int i = 0; i < nb; ++i) Kind::load(b_[i], m_.bodies[i], q, v, pr_, i, v0_.data() + n0 * i);
  // v_{-1/2} = v_0 - dt/2 M^-1 F(t0, q0, v_{-1/2}): fixed point, a contraction while the dampers
  // are stable (dt/2 c/m < 1); the first pass has v_0 in the dampers; the drive laws of the first
  // half of kick 0 (left mode: v_0 = v_{-1/2} + dt/2 M^-1 F_0)
  laws_.set_mode(KickLaws::Mode::Left);
  for (int it = 0; it < 100; ++it) {
    eval_forces<false>(t0, nullptr, nullptr, nullptr);
    double change = 0.0, size = 0.0;
    for (int i = 0; i < nb; ++i) Kind::start_update(b_[i], v0_.data() + n0 * i, h, change, size);
    if (!(change > 1e-15 * size)) break;
  }
  eval_forces<false>(t0, nullptr, nullptr, nullptr);  // F_0 at v_{-1/2}
  // the integrals start at minus the first half kick, dt/2 F_0 . (v_{-1/2} + v_0)/2
  double drive = 0.0, damp = 0.0;
  for (int i = 0; i < nb; ++i) Kind::start_power(b_[i], h, drive, damp);
  work_ = -h * (drive + anchor_power_);
  diss_ = h * damp;  // dissipated = - damper work
  laws_.set_mode(KickLaws::Mode::Kick);
  eval_forces<false>(t0, nullptr, nullptr, nullptr);  // F_0 of the whole kick
  if (follow_) {
    m_ref_.assign(2 * m_.joints.size(), 0.0);
    m_now_.assign(2 * m_.joints.size(), 0.0);
    group_masses(m_ref_.data(), m_ref_.data() + m_.joints.size());
  }
  const ExTotals tot = record(nullptr, nullptr, nullptr, nullptr, nullptr);
  e_ref_ = tot.kinetic_shadow + tot.potential + tot.penalty_energy - tot.work + tot.dissipated;
  e_scale_ = std::abs(tot.kinetic) + std::abs(tot.potential) + tot.penalty_energy;
  v_grav0_ = tot.gravity;
  e_peak_ = 0.0;
}

template <class Kind>
void FeStepper<Kind>::set_input(int k, double value) {
  if (k < 0 || k >= static_cast<int>(d_.input.size())) throw std::invalid_argument("input index out of range");
  d_.input[k] = value;
  eval_forces<false>(time(), nullptr, nullptr, nullptr);
}

// the stepping loop: kick and drift every body, forces at t_{n+1}, checks
template <class Kind>
long FeStepper<Kind>::advance(long nsteps) {
  if (status_ != ExStatus::Ok) return 0;
  const int nb = ground_;
  const double dt = dt_;
  Body* B = b_.data();
  for (long k = 0; k < nsteps; ++k) {
    double drive = 0.0, damp = 0.0;
    for (int i = 0; i < nb; ++i) {
      Kind::kick(B[i], dt, drive, damp);
      Kind::drift(B[i], dt);
    }
    work_ += dt * (drive + anchor_power_);  // anchor_power_: of F_n (eval_forces below makes F_{n+1})
    diss_ -= dt * damp;
    ++n_;
    const double t = t0_ + static_cast<double>(n_) * dt;
    if (k + 1 < nsteps)
      eval_forces<false>(t, nullptr, nullptr, nullptr);
    else  // the last step: also lambda, e and the energies, for the record that usually follows
      eval_forces<true, true>(t, lam_tmp_.data(), e_tmp_.data(), &rec_tot_);
    if (sep_flag_ >= 0) {
      status_ = ExStatus::Separation;
      fail_joint_ = worst_joint(&fail_value_);
      if (fail_joint_ < 0) fail_joint_ = sep_flag_;
      return k + 1;
    }
    if (n_ % kCheckEvery == 0) {
      if (follow_) follow_masses();
      check_energy();
      if (status_ != ExStatus::Ok) return k + 1;
    }
  }
  return nsteps;
}

// No force evaluation where no drive-law boundary falls in the kick interval (KickLaws::smooth:
// the left mode's F_n, the right mode's a_n and the kick's F_n are then the same forces, those of
// the step) and the step kept its lambda, e and energies (rec_n_; one evaluation where it did
// not), else three: the left mode (v_n, the work through t_n, lambda_n), the right mode (a_n)
// and the kick mode again (F_n for the next kick).
template <class Kind>
ExTotals FeStepper<Kind>::record(double* q, double* v, double* a, double* lam, double* e) {
  ExTotals tot;
  const double h = 0.5 * dt_;
  if (laws_.smooth(time(), h)) {
    if (rec_n_ == n_) {  // the step's own evaluation (advance)
      if (lam) std::copy(lam_tmp_.begin(), lam_tmp_.end(), lam);
      if (e) std::copy(e_tmp_.begin(), e_tmp_.end(), e);
      tot = rec_tot_;
    } else {
      eval_forces<true>(time(), lam ? lam : lam_tmp_.data(), e ? e : e_tmp_.data(), &tot);
    }
    record_bodies(q, v, a, tot);
    return tot;
  }
  laws_.set_mode(KickLaws::Mode::Left);
  eval_forces<true>(time(), lam ? lam : lam_tmp_.data(), e ? e : e_tmp_.data(), &tot);
  laws_.set_mode(KickLaws::Mode::Kick);
  struct Restore {  // a_n with the drive laws' right limits; F_n of the whole kick for the next kick
    FeStepper& s;
    double* a;
    ~Restore() {
      if (a) s.right_accelerations(a);
      s.eval_forces<false>(s.time(), nullptr, nullptr, nullptr);
    }
  } restore{*this, a};
  record_bodies(q, v, a, tot);
  return tot;
}

// after a record-mode force evaluation: q_n, v_n, a_n, the kinetic energies and the integrals
// through the first half of kick n
template <class Kind>
void FeStepper<Kind>::record_bodies(double* q, double* v, double* a, ExTotals& tot) const {
  const double h = 0.5 * dt_;
  double drive = 0.0, damp = 0.0, K = 0.0, Ks = 0.0;
  for (int i = 0; i < ground_; ++i)
    Kind::record_body(b_[i], m_.bodies[i], pr_, i, h, dt_, q, v, a, drive, damp, K, Ks);
  tot.kinetic = K;
  tot.kinetic_shadow = Ks;
  tot.work = work_ + h * (drive + anchor_power_);
  tot.dissipated = diss_ - h * damp;
}

// a (from the left-mode forces) += M^-1 (drive forces of the right mode - of the left mode)
template <class Kind>
void FeStepper<Kind>::right_accelerations(double* a) {
  const int nb = ground_;
  drive_tmp_.resize(6 * nb);  // sized once (constructor), no allocation here after that
  for (int i = 0; i < nb; ++i) Kind::drive_part(b_[i], drive_tmp_.data() + 6 * i);
  laws_.set_mode(KickLaws::Mode::Right);
  eval_forces<false>(time(), nullptr, nullptr, nullptr);
  laws_.set_mode(KickLaws::Mode::Kick);
  for (int i = 0; i < nb; ++i) Kind::add_right(b_[i], m_.bodies[i], pr_, i, drive_tmp_.data() + 6 * i, a);
}

template <class Kind>
double FeStepper<Kind>::energy_balance() {
  const ExTotals t = record(nullptr, nullptr, nullptr, nullptr, nullptr);
  return t.kinetic + t.potential + t.penalty_energy - t.work + t.dissipated;
}

template <class Kind>
void FeStepper<Kind>::check_energy() {
  check_totals(record(nullptr, nullptr, nullptr, nullptr, nullptr));
}

// x * 0 is NaN for an infinite or NaN x, else 0: the sums are NaN iff one is not finite. No branch
// per value, and eight sums side by side (one sum's additions wait for each other: 3-4 cycles each)
static bool all_finite(const double* x, int n) {
  double z[8] = {0, 0, 0, 0, 0, 0, 0, 0};
  int i = 0;
  for (; i + 8 <= n; i += 8)
    for (int k = 0; k < 8; ++k) z[k] += x[i + k] * 0.0;
  for (int k = 0; i < n; ++i, ++k) z[k] += x[i] * 0.0;
  const double s = ((z[0] + z[1]) + (z[2] + z[3])) + ((z[4] + z[5]) + (z[6] + z[7]));
  return s == s;
}

template <class Kind>
void FeStepper<Kind>::check_output(const ExTotals& t, const double* q, const double* v) {
  if (!all_finite(q, m_.nq) || !all_finite(v, m_.nv)) {
    status_ = ExStatus::NotFinite;
    fail_joint_ = worst_joint(&fail_value_);
    return;
  }
  check_totals(t);
}

template <class Kind>
void FeStepper<Kind>::check_totals(const ExTotals& t) {
  const double eb = t.kinetic_shadow + t.potential + t.penalty_energy - t.work + t.dissipated;
  const double now = std::abs(t.kinetic) + std::abs(t.potential) + t.penalty_energy;
  const double scale = e_scale_ + std::abs(t.work) + std::abs(t.dissipated) + now;
  const double supplied = e_scale_ + std::abs(t.work) + std::abs(t.dissipated) + std::abs(t.gravity - v_grav0_) + e_floor_;
  if (!std::isfinite(eb)) {
    status_ = ExStatus::NotFinite;
  } else if (!(std::abs(eb - e_ref_) <= energy_growth_ * scale) ||
             !(t.kinetic + t.penalty_energy + (t.potential - t.gravity) <= kRunaway * supplied)) {
    status_ = ExStatus::Energy;
  } else if (!(t.dissipated >= -energy_growth_ * (e_scale_ + std::abs(t.work) + std::max(e_peak_, now)))) {
    status_ = ExStatus::Injection;  // dampers feeding the motion: the balance holds, the energy runs away
  } else {
    e_peak_ = std::max(e_peak_, now);
    if (!physical_dampers_ && !(t.dissipated <= max_diss_ * (e_scale_ + std::abs(t.work) + e_peak_)))
      status_ = ExStatus::Dissipation;
  }
  if (status_ != ExStatus::Ok) {
    fail_joint_ = worst_joint(&fail_value_);
    if (status_ == ExStatus::Energy) fail_value_ = eb - e_ref_;
    if (status_ == ExStatus::Dissipation || status_ == ExStatus::Injection) fail_value_ = t.dissipated;
  }
}

// the joint with the largest penalty deflection |e| at the current step (value: |e|)
template <class Kind>
int FeStepper<Kind>::worst_joint(double* value) {
  ExTotals tot;
  const int keep = sep_flag_;
  const double keep_val = sep_val_;
  eval_forces<true>(time(), lam_tmp_.data(), e_tmp_.data(), &tot);
  sep_flag_ = keep;
  sep_val_ = keep_val;
  // the largest deflection relative to its limit (translational rows: max_separation, rotational
  // rows: max_angle); value: the translational deflection (m), or the angle for a rotational one
  const bool lim = max_sep2_ < 1e299 && max_ang2_ < 1e299;
  int best = -1;
  double bv = -1.0, val = 0.0;
  for (size_t j = 0; j < m_.joints.size(); ++j) {
    const JointDef& def = m_.joints[j];
    const int nt = def.rows - nrot_[j];
    double et = 0.0, er = 0.0;
    for (int r = 0; r < def.rows; ++r) (r < nt ? et : er) += e_tmp_[def.row + r] * e_tmp_[def.row + r];
    double score = lim ? std::max(et / max_sep2_, er / max_ang2_) : et + er;
    if (!std::isfinite(score)) score = HUGE_VAL;
    if (score > bv) {
      bv = score;
      best = static_cast<int>(j);
      val = std::sqrt((lim ? et / max_sep2_ >= er / max_ang2_ : et >= er) ? et : er);
    }
  }
  *value = val;
  return best;
}

#define TB_FE_INSTANTIATE(K)                                                   \
  template class FeStepper<K>;                                                 \
  template void FeStepper<K>::eval_forces<true, false>(double, double*, double*, ExTotals*); \
  template void FeStepper<K>::eval_forces<true, true>(double, double*, double*, ExTotals*); \
  template void FeStepper<K>::eval_forces<false, true>(double, double*, double*, ExTotals*);
TWINBODY_FE_KINDS(TB_FE_INSTANTIATE)
#undef TB_FE_INSTANTIATE

}  // namespace twinbody
