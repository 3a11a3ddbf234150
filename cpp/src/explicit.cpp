// The FE path's stepper: penalty joints and central-difference stepping (see explicit.hpp).
#include "twinbody/explicit.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "twinbody/forces/spring.hpp"
#include "twinbody/joint_list.hpp"
#include "twinbody/penalty.hpp"

namespace twinbody {

namespace {

// Planar rigid body update rules (explicit.hpp: a spatial kind supplies the same two functions).
struct PlanarRigid {
  // v_{n+1/2} = v_{n-1/2} + dt M^-1 F_n; returns F_drive . v_n and F_damp . v_n
  static inline void kick(ExBody& B, double dt, double& drive_power, double& damp_power) {
    const double ax = B.im * B.fx, ay = B.im * B.fy, al = B.iI * B.tq;
    const double h = 0.5 * dt;
    const double vmx = B.vx + h * ax, vmy = B.vy + h * ay, wm = B.w + h * al;  // v_n
    drive_power += B.pfx * vmx + B.pfy * vmy + B.ptq * wm;
    damp_power += B.dfx * vmx + B.dfy * vmy + B.dtq * wm;
    B.vx += dt * ax;
    B.vy += dt * ay;
    B.w += dt * al;
    B.pvx = B.vx + h * ax;  // v~_{n+1} for the physical dampers of F_{n+1}
    B.pvy = B.vy + h * ay;
    B.pw = B.w + h * al;
  }
  // q_{n+1} = q_n + dt v_{n+1/2}, and the rotation at q_{n+1}
  static inline void drift(ExBody& B, double dt) {
    B.x += dt * B.vx;
    B.y += dt * B.vy;
    B.th += dt * B.w;
    B.c = std::cos(B.th);
    B.s = std::sin(B.th);
  }
};

inline void add_force(ExBody& B, double Px, double Py, double Fx, double Fy) {
  B.fx += Fx;
  B.fy += Fy;
  B.tq += Px * Fy - Py * Fx;
}

// a part f of a spring's tension (f u at P0 on A, -f u at P1 on C) into one of the bodies' parts of
// F_n (X, Y, Q: the damper's dfx, dfy, dtq or the drive's pfx, pfy, ptq)
template <double ExBody::*X, double ExBody::*Y, double ExBody::*Q>
inline void add_tension_part(ExBody& A, ExBody& C, double P0x, double P0y, double P1x, double P1y, double ux,
                             double uy, double f) {
  A.*X += f * ux;
  A.*Y += f * uy;
  A.*Q += f * (P0x * uy - P0y * ux);
  C.*X -= f * ux;
  C.*Y -= f * uy;
  C.*Q -= f * (P1x * uy - P1y * ux);
}

}  // namespace

ExplicitStepper::ExplicitStepper(const Model& m) : m_(m), d_(m) {
  laws_.init(m.laws);
  const int nb = static_cast<int>(m.bodies.size());
  ground_ = nb;
  kp_.assign(m.nc, 0.0);
  cp_.assign(m.nc, 0.0);
  off_.assign(m.nc, 0.0);
  lam_tmp_.assign(m.nc, 0.0);
  e_tmp_.assign(m.nc, 0.0);
  drive_tmp_.assign(6 * nb, 0.0);
  for (const JointDef& def : m.joints) {
    nrot_.push_back(joint_info(def.type).rot_rows);
    motion_.push_back(joint_info(def.type).motion);
  }
  if (m.dim == 3) {
    spatial_ = true;
    init_spatial();
    set_penalty(kp_.data(), cp_.data(), off_.data(), false);
    return;
  }
  b_.assign(nb + 1, ExBody{});
  for (int i = 0; i < nb; ++i) {
    const Body& body = m.bodies[i];
    if (body.kind == BodyKind::Spatial)
      throw std::invalid_argument("spatial body '" + body.name + "' in a planar scene");
    b_[i].im = 1.0 / body.mass;
    b_[i].iI = body.rigid() ? 1.0 / body.inertia : 0.0;  // a particle: no rotation (th = 0, w = 0)
    b_[i].gx = body.mass * m.gravity.x();
    b_[i].gy = body.mass * m.gravity.y();
  }
  init_elements();
  set_penalty(kp_.data(), cp_.data(), off_.data(), false);
}

void ExplicitStepper::set_penalty(const double* kp, const double* cp, const double* offset, bool generic) {
  const size_t nj = m_.joints.size();
  kp_.assign(kp, kp + m_.nc);
  cp_.assign(cp, cp + m_.nc);
  kp_set_ = kp_;
  cp_set_ = cp_;
  off_.assign(offset, offset + m_.nc);
  if (spatial_) return set_penalty3(generic);
  pts_.clear();
  generic_.clear();
  auto slot = [this](int b) { return b == kGround ? ground_ : b; };
  for (size_t j = 0; j < nj; ++j) {
    const JointDef& def = m_.joints[j];
    const bool point_only = joint_info(def.type).point_rows == 2 && def.rows == 2;
    if (generic || !point_only) {
      generic_.push_back(static_cast<int>(j));
      continue;
    }
    ExPoint p;
    p.j = static_cast<int>(j);
    p.b0 = slot(def.body[0]);
    p.b1 = slot(def.body[1]);
    p.row = def.row;
    p.s0x = def.s[0].x();
    p.s0y = def.s[0].y();
    p.s1x = def.s[1].x();
    p.s1y = def.s[1].y();
    p.ox = off_[def.row];
    p.oy = off_[def.row + 1];
    p.kp = kp_[def.row];
    p.cp = cp_[def.row];
    pts_.push_back(p);
  }
}

void ExplicitStepper::set_limits(double max_separation, double energy_growth, double direction_floor,
                                 double max_angle, double max_dissipation, double energy_floor) {
  max_diss_ = max_dissipation;
  e_floor_ = energy_floor;
  max_sep2_ = max_separation * max_separation;
  max_ang2_ = max_angle * max_angle;
  energy_growth_ = energy_growth;
  eps2_ = direction_floor * direction_floor;
}

// (t, bodies) => forces F_n with their damper and drive parts; in record mode also lambda, e and
// the energies. Springs with a free-length law add their actuator work (hot mode only).
template <bool kRecord>
void ExplicitStepper::eval_forces(double t, double* lam, double* e, ExTotals* tot) {
  if (spatial_) return eval_forces3<kRecord>(t, lam, e, tot);
  if (!m_.probes.empty()) state_probes();
  ExBody* B = b_.data();
  const int nb1 = static_cast<int>(b_.size());
  for (int i = 0; i < nb1; ++i) {
    B[i].fx = B[i].gx;
    B[i].fy = B[i].gy;
    B[i].tq = 0.0;
    B[i].dfx = B[i].dfy = B[i].dtq = 0.0;
    B[i].pfx = B[i].pfy = B[i].ptq = 0.0;
  }
  double vpen = 0.0;
  int flag = -1;
  double flag_val = 0.0;
  const double lim2 = max_sep2_, eps2 = eps2_;
  for (const ExPoint& p : pts_) {
    ExBody& A = B[p.b0];
    ExBody& C = B[p.b1];
    const double P0x = A.c * p.s0x - A.s * p.s0y, P0y = A.s * p.s0x + A.c * p.s0y;
    const double P1x = C.c * p.s1x - C.s * p.s1y, P1y = C.s * p.s1x + C.c * p.s1y;
    const double ex = C.x + P1x - A.x - P0x - p.ox;
    const double ey = C.y + P1y - A.y - P0y - p.oy;
    const double ddx = C.vx - C.w * P1y - A.vx + A.w * P0y;
    const double ddy = C.vy + C.w * P1x - A.vy - A.w * P0x;
    const double e2 = ex * ex + ey * ey;
    if (!(e2 <= lim2)) {
      if (!(e2 <= flag_val)) flag_val = e2;
      flag = p.j;
    }
    // eq. 6: lambda = kp e + cp (e_hat . d_dot) e_hat
    const double g = penalty::point_gain(p.cp, e2, ex * ddx + ey * ddy, eps2);
    double ldx, ldy;
    const double lx = penalty::point_row(p.kp, g, ex, ldx), ly = penalty::point_row(p.kp, g, ey, ldy);
    // -G^T lambda: -lambda at P1 on body 1, +lambda at P0 on body 0
    C.fx -= lx;
    C.fy -= ly;
    C.tq -= P1x * ly - P1y * lx;
    A.fx += lx;
    A.fy += ly;
    A.tq += P0x * ly - P0y * lx;
    C.dfx -= ldx;
    C.dfy -= ldy;
    C.dtq -= P1x * ldy - P1y * ldx;
    A.dfx += ldx;
    A.dfy += ldy;
    A.dtq += P0x * ldy - P0y * ldx;
    if constexpr (kRecord) {
      lam[p.row] = lx;
      lam[p.row + 1] = ly;
      e[p.row] = ex;
      e[p.row + 1] = ey;
      vpen += penalty::energy(p.kp, e2);
    }
  }
  if (!generic_.empty()) {
    double vg = 0.0;
    eval_generic(t, lam, e, vg, kRecord, flag, flag_val);
    vpen += vg;
  }
  double V = 0.0;
  for (ExSpring& s : springs_) {
    ExBody& A = B[s.b0];
    ExBody& C = B[s.b1];
    const double P0x = A.c * s.s0x - A.s * s.s0y, P0y = A.s * s.s0x + A.c * s.s0y;
    const double P1x = C.c * s.s1x - C.s * s.s1y, P1y = C.s * s.s1x + C.c * s.s1y;
    const double dx = C.x + P1x - A.x - P0x, dy = C.y + P1y - A.y - P0y;
    const double ddx = C.pvx - C.pw * P1y - A.pvx + A.pw * P0y;  // the predicted full-step velocities
    const double ddy = C.pvy + C.pw * P1x - A.pvy - A.pw * P0x;
    const double L = std::sqrt(dx * dx + dy * dy);
    const double ux = L > 0.0 ? dx / L : 1.0, uy = L > 0.0 ? dy / L : 0.0;
    const double Ld = ux * ddx + uy * ddy;
    double L0 = s.L0;
    if (s.law >= 0) {
      L0 = m_.laws[s.law].eval(t);
      if constexpr (!kRecord) {  // work of the free-length actuator over the last step, at q_{n+1}
        work_ += 0.5 * s.k * ((L - L0) * (L - L0) - (L - s.L0_prev) * (L - s.L0_prev));
        s.L0_prev = L0;
      }
    }
    const double f = spring_tension<double>(m_, m_.springs[s.i], d_.probe.data(), L, Ld, L0, t);  // tension
    const double fd = s.c * Ld;
    // tension pulls point 1 towards point 0: +f u on body 0, -f u on body 1
    add_force(A, P0x, P0y, f * ux, f * uy);
    add_force(C, P1x, P1y, -f * ux, -f * uy);
    if (s.applied)  // a tension law's force is drive work
      add_tension_part<&ExBody::pfx, &ExBody::pfy, &ExBody::ptq>(A, C, P0x, P0y, P1x, P1y, ux, uy, f);
    add_tension_part<&ExBody::dfx, &ExBody::dfy, &ExBody::dtq>(A, C, P0x, P0y, P1x, P1y, ux, uy, fd);
    if constexpr (kRecord) V += 0.5 * s.k * (L - L0) * (L - L0);
  }
  const double h = 0.5 * dt_;
  for (const ExTorque& tq : torques_) {
    const double T = drive(tq.law, t, h);
    B[tq.b].tq += T;
    B[tq.b].ptq += T;
    B[tq.r].tq -= T;
    B[tq.r].ptq -= T;
  }
  for (const ExForce& pf : forces_) {
    ExBody& A = B[pf.b];
    const double Fx = drive(pf.law[0], t, h), Fy = drive(pf.law[1], t, h);
    const double Px = A.c * pf.sx - A.s * pf.sy, Py = A.s * pf.sx + A.c * pf.sy;
    add_force(A, Px, Py, Fx, Fy);
    A.pfx += Fx;
    A.pfy += Fy;
    A.ptq += Px * Fy - Py * Fx;
  }
  sep_flag_ = flag;
  sep_val_ = flag_val;
  if constexpr (kRecord) {
    double Vg = 0.0;
    for (int i = 0; i < ground_; ++i) Vg -= B[i].gx * B[i].x + B[i].gy * B[i].y;
    tot->potential = V + Vg;
    tot->gravity = Vg;
    tot->penalty_energy = vpen;
  }
}

// A joint on the generic path (both body kinds), from its rows in d_.joints (eval_joints): the
// deflections ee = C - c, the multipliers l and their damper parts ld (penalty.hpp), the motions'
// anchor power
void ExplicitStepper::generic_rows(int j, double t, double* ee, double* l, double* ld) {
  const JointDef& def = m_.joints[j];
  const JointEval& ev = d_.joints[j];
  const double* kp = kp_.data() + def.row;
  const double* cp = cp_.data() + def.row;
  const int pr = joint_info(def.type).point_rows;
  for (int r = 0; r < def.rows; ++r) ee[r] = ev.C[r] - off_[def.row + r];
  if (motion_[j]) anchor_power_ += anchor_power(m_, def, kp[0], ee[0], t);
  if (m_.dim == 3)
    penalty::joint_rows<3>(def.rows, pr, kp, cp, ee, ev.Cd, eps2_, l, ld);
  else
    penalty::joint_rows<2>(def.rows, pr, kp, cp, ee, ev.Cd, eps2_, l, ld);
}

// record mode: a generic joint's multipliers, deflections and penalty energy
void ExplicitStepper::generic_record(int j, const double* ee, const double* l, double* lam, double* e, double& vpen) const {
  const JointDef& def = m_.joints[j];
  for (int r = 0; r < def.rows; ++r) {
    lam[def.row + r] = l[r];
    e[def.row + r] = ee[r];
    vpen += penalty::row_energy(kp_[def.row + r], ee[r]);
  }
}

// Every joint type through the core: eval_joints() (C, G blocks, G v) and -G^T lambda.
void ExplicitStepper::eval_generic(double t, double* lam, double* e, double& vpen, bool record, int& flag, double& flag_val) {
  sync_frames();
  eval_joints(m_, d_, t);
  anchor_power_ = 0.0;
  for (int j : generic_) {
    const JointDef& def = m_.joints[j];
    const JointEval& ev = d_.joints[j];
    double l[kMaxJointRows], ld[kMaxJointRows], ee[kMaxJointRows];
    generic_rows(j, t, ee, l, ld);
    double e2 = 0.0;
    for (int r = 0; r < def.rows; ++r) e2 += ee[r] * ee[r];
    if (!(e2 <= max_sep2_)) {
      if (!(e2 <= flag_val)) flag_val = e2;
      flag = j;
    }
    for (int k = 0; k < 2; ++k) {
      if (def.body[k] == kGround) continue;
      ExBody& B = b_[def.body[k]];
      const JointBlock& G = ev.G[k];
      double f[3] = {0, 0, 0}, fd[3] = {0, 0, 0};  // a particle's block has 2 columns: no torque
      for (int c = 0; c < G.cols(); ++c)
        for (int r = 0; r < def.rows; ++r) {
          f[c] -= G(r, c) * l[r];
          fd[c] -= G(r, c) * ld[r];
        }
      B.fx += f[0];
      B.fy += f[1];
      B.tq += f[2];
      B.dfx += fd[0];
      B.dfy += fd[1];
      B.dtq += fd[2];
    }
    if (record) generic_record(j, ee, l, lam, e, vpen);
  }
}

void ExplicitStepper::reset(double t0, const double* q, const double* v, double dt) {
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
  if (spatial_) {
    reset3(q, v, h);
  } else {
    for (int i = 0; i < ground_; ++i) {
      const Body& body = m_.bodies[i];
      ExBody& B = b_[i];
      const bool rigid = body.rigid();
      B.x = q[body.iq];
      B.y = q[body.iq + 1];
      B.th = rigid ? q[body.iq + 2] : 0.0;
      B.c = std::cos(B.th);
      B.s = std::sin(B.th);
      B.vx = v[body.iv];
      B.vy = v[body.iv + 1];
      B.w = rigid ? v[body.iv + 2] : 0.0;
      B.pvx = B.vx;  // the physical dampers of F_0 see v_0
      B.pvy = B.vy;
      B.pw = B.w;
    }
    // v_{-1/2} = v_0 - dt/2 M^-1 F(t0, q0, v_{-1/2}): fixed point, a contraction while the dampers
    // are stable (dt/2 c/m < 1); the first pass has v_0 in the dampers
    v0_.assign(3 * ground_, 0.0);
    for (int i = 0; i < ground_; ++i) {
      v0_[3 * i] = b_[i].vx;
      v0_[3 * i + 1] = b_[i].vy;
      v0_[3 * i + 2] = b_[i].w;
    }
    laws_.set_mode(KickLaws::Mode::Left);  // the first half of kick 0: v_0 = v_{-1/2} + dt/2 M^-1 F_0 (left mode)
    for (int it = 0; it < 100; ++it) {
      eval_forces<false>(t0, nullptr, nullptr, nullptr);
      double change = 0.0, size = 0.0;
      for (int i = 0; i < ground_; ++i) {
        ExBody& B = b_[i];
        const double vv[3] = {v0_[3 * i] - h * B.im * B.fx, v0_[3 * i + 1] - h * B.im * B.fy,
                              v0_[3 * i + 2] - h * B.iI * B.tq};
        change = std::max({change, std::abs(vv[0] - B.vx), std::abs(vv[1] - B.vy), std::abs(vv[2] - B.w)});
        size = std::max({size, std::abs(vv[0]), std::abs(vv[1]), std::abs(vv[2])});
        B.vx = vv[0];
        B.vy = vv[1];
        B.w = vv[2];
      }
      if (!(change > 1e-15 * size)) break;
    }
    eval_forces<false>(t0, nullptr, nullptr, nullptr);  // F_0 at v_{-1/2}
    // the integrals start at minus the first half kick, dt/2 F_0 . (v_{-1/2} + v_0)/2
    double drive = 0.0, damp = 0.0;
    for (int i = 0; i < ground_; ++i) {
      ExBody& B = b_[i];
      const double vmx = B.vx + 0.5 * h * B.im * B.fx;
      const double vmy = B.vy + 0.5 * h * B.im * B.fy;
      const double wm = B.w + 0.5 * h * B.iI * B.tq;
      drive += B.pfx * vmx + B.pfy * vmy + B.ptq * wm;
      damp += B.dfx * vmx + B.dfy * vmy + B.dtq * wm;
    }
    work_ = -h * (drive + anchor_power_);
    diss_ = h * damp;  // dissipated = - damper work
    laws_.set_mode(KickLaws::Mode::Kick);
    eval_forces<false>(t0, nullptr, nullptr, nullptr);  // F_0 of the whole kick
  }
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

void ExplicitStepper::set_input(int k, double value) {
  if (k < 0 || k >= static_cast<int>(d_.input.size())) throw std::invalid_argument("input index out of range");
  d_.input[k] = value;
  eval_forces<false>(time(), nullptr, nullptr, nullptr);
}

long ExplicitStepper::advance(long nsteps) {
  if (status_ != ExStatus::Ok) return 0;
  if (spatial_) return advance3(nsteps);
  return step_loop<PlanarRigid>(b_.data(), nsteps,
                                [this](double t) { eval_forces<false>(t, nullptr, nullptr, nullptr); });
}

ExTotals ExplicitStepper::record(double* q, double* v, double* a, double* lam, double* e) {
  ExTotals tot;
  laws_.set_mode(KickLaws::Mode::Left);
  eval_forces<true>(time(), lam ? lam : lam_tmp_.data(), e ? e : e_tmp_.data(), &tot);
  laws_.set_mode(KickLaws::Mode::Kick);
  struct Restore {  // a_n with the drive laws' right limits; F_n of the whole kick for the next kick
    ExplicitStepper& s;
    double* a;
    ~Restore() {
      if (a) s.right_accelerations(a);
      s.eval_forces<false>(s.time(), nullptr, nullptr, nullptr);
    }
  } restore{*this, a};
  if (spatial_) {
    const ExTotals b = record3(q, v, a);
    tot.kinetic = b.kinetic;
    tot.kinetic_shadow = b.kinetic_shadow;
    tot.work = b.work;
    tot.dissipated = b.dissipated;
    return tot;
  }
  const double h = 0.5 * dt_;
  double drive = 0.0, damp = 0.0, K = 0.0, Ks = 0.0;
  for (int i = 0; i < ground_; ++i) {
    const ExBody& B = b_[i];
    const Body& body = m_.bodies[i];
    const double ax = B.im * B.fx, ay = B.im * B.fy, al = B.iI * B.tq;
    const double vx = B.vx + h * ax, vy = B.vy + h * ay, w = B.w + h * al;  // v_n
    const double mx = 0.5 * (B.vx + vx), my = 0.5 * (B.vy + vy), mw = 0.5 * (B.w + w);
    drive += B.pfx * mx + B.pfy * my + B.ptq * mw;
    damp += B.dfx * mx + B.dfy * my + B.dtq * mw;
    K += 0.5 * (body.mass * (vx * vx + vy * vy) + body.inertia * w * w);
    Ks += 0.5 * (body.mass * (B.vx * (B.vx + dt_ * ax) + B.vy * (B.vy + dt_ * ay)) +
                 body.inertia * B.w * (B.w + dt_ * al));
    const bool rigid = body.rigid();  // a particle has no angle, rate or angular acceleration
    if (q) {
      q[body.iq] = B.x;
      q[body.iq + 1] = B.y;
      if (rigid) q[body.iq + 2] = B.th;
    }
    if (v) {
      v[body.iv] = vx;
      v[body.iv + 1] = vy;
      if (rigid) v[body.iv + 2] = w;
    }
    if (a) {
      a[body.iv] = ax;
      a[body.iv + 1] = ay;
      if (rigid) a[body.iv + 2] = al;
    }
  }
  tot.kinetic = K;
  tot.kinetic_shadow = Ks;
  tot.work = work_ + h * (drive + anchor_power_);
  tot.dissipated = diss_ - h * damp;
  return tot;
}

// a (from the left-mode forces) += M^-1 (drive forces of the right mode - of the left mode)
void ExplicitStepper::right_accelerations(double* a) {
  const int nb = ground_;
  drive_tmp_.resize(6 * nb);  // sized once (reset), no allocation here after that
  for (int i = 0; i < nb; ++i) {
    double* d = drive_tmp_.data() + 6 * i;
    if (spatial_) {
      for (int k = 0; k < 3; ++k) d[k] = b3_[i].pf[k], d[3 + k] = b3_[i].pt[k];
    } else {
      d[0] = b_[i].pfx, d[1] = b_[i].pfy, d[2] = b_[i].ptq;
    }
  }
  laws_.set_mode(KickLaws::Mode::Right);
  eval_forces<false>(time(), nullptr, nullptr, nullptr);
  laws_.set_mode(KickLaws::Mode::Kick);
  for (int i = 0; i < nb; ++i) {
    const double* d = drive_tmp_.data() + 6 * i;
    const Body& body = m_.bodies[i];
    if (spatial_) {
      const ExBody3& B = b3_[i];
      const Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> R(B.R);
      const Vec3 dT = R.transpose() * Vec3(B.pt[0] - d[3], B.pt[1] - d[4], B.pt[2] - d[5]);
      const Vec3 al = P_[i] * Vec3(B.iI[0] * dT[0], B.iI[1] * dT[1], B.iI[2] * dT[2]);
      for (int k = 0; k < 3; ++k) {
        a[body.iv + k] += B.im * (B.pf[k] - d[k]);
        if (body.rigid()) a[body.iv + 3 + k] += al[k];
      }
    } else {
      const ExBody& B = b_[i];
      a[body.iv] += B.im * (B.pfx - d[0]);
      a[body.iv + 1] += B.im * (B.pfy - d[1]);
      if (body.rigid()) a[body.iv + 2] += B.iI * (B.ptq - d[2]);
    }
  }
}

double ExplicitStepper::energy_balance() {
  const ExTotals t = record(nullptr, nullptr, nullptr, nullptr, nullptr);
  return t.kinetic + t.potential + t.penalty_energy - t.work + t.dissipated;
}

void ExplicitStepper::check_energy() { check_totals(record(nullptr, nullptr, nullptr, nullptr, nullptr)); }

void ExplicitStepper::check_output(const ExTotals& t, const double* q, const double* v) {
  bool finite = true;
  for (int i = 0; i < m_.nq; ++i) finite = finite && std::isfinite(q[i]);
  for (int i = 0; i < m_.nv; ++i) finite = finite && std::isfinite(v[i]);
  if (!finite) {
    status_ = ExStatus::NotFinite;
    fail_joint_ = worst_joint(&fail_value_);
    return;
  }
  check_totals(t);
}

void ExplicitStepper::check_totals(const ExTotals& t) {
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
int ExplicitStepper::worst_joint(double* value) {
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

template void ExplicitStepper::eval_forces<true>(double, double*, double*, ExTotals*);
template void ExplicitStepper::eval_forces<false>(double, double*, double*, ExTotals*);

}  // namespace twinbody
