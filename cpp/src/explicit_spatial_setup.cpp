// Set-up of the FE path for spatial scenes (not hot): the stepper's bodies (principal axes), force
// elements and fast-path joint kernels; the linearized penalty model and the inverse effective
// masses, in the velocity coordinates (rdot_W, w_B) of each body.
//
// Linearization. Each element (joint, spring, torque, point force, actuator) is evaluated with
// forward-mode dual numbers whose 24 seeds are, per body of the element, the position and rotation
// perturbations (dr_W, dtheta_B) with R <- R (I + [dtheta_B]x) (first order of R exp([dtheta_B]x):
// exact for first derivatives) and the velocity perturbations (drdot_W, dw_B). With Q the
// generalized force of the element (world force, body-frame torque):
//   joints: K = -dQ/d(dr, dtheta) of Q = -G^T kp (C - c)   (= G^T kp G + the geometric term)
//           C = -dQ/d(drdot, dw)  of Q = -G^T cp C_dot     (= G^T cp G, the isotropic bound of eq. 6)
//   force elements: K and C of their Q as written in spatial_forces.hpp.
// The free body's gyroscopic term is not linearized: the drift integrates it exactly (NO_SQUISH),
// it sets no stability limit.
#include <Eigen/Eigenvalues>
#include <stdexcept>
#include <type_traits>

#include "twinbody/dual.hpp"
#include "twinbody/explicit.hpp"
#include "twinbody/joint_list.hpp"
#include "twinbody/spatial_forces.hpp"

namespace twinbody {

namespace {

namespace sp = spatial;
constexpr int kSeeds = 24;
using AD = Dual<kSeeds>;

inline AD seeded(double v, int k) { return AD(v, kSeeds, k); }

// the frame of body `b` (ground: identity, constant) with seeds 12 slot .. 12 slot + 11
sp::Frame<AD> seeded_frame(const Data& d, int b, int slot) {
  sp::Frame<AD> f;
  if (b == kGround) return f;
  const auto& f0 = d.frames3[b];
  const int o = 12 * slot;
  AD th[3];
  for (int i = 0; i < 3; ++i) {
    f.r[i] = seeded(f0.r[i], o + i);
    th[i] = seeded(0.0, o + 3 + i);
    f.v[i] = seeded(f0.v[i], o + 6 + i);
    f.w[i] = seeded(f0.w[i], o + 9 + i);
  }
  sp::M3<AD> S;
  S << AD(0.0), -th[2], th[1], th[2], AD(0.0), -th[0], -th[1], th[0], AD(0.0);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      AD x(f0.R(i, j));
      for (int k = 0; k < 3; ++k) x += f0.R(i, k) * S(k, j);
      f.R(i, j) = x;
    }
  return f;
}

template <class J>
void rows_ad(const JointDef& def, const sp::Frame<AD>& f0, const sp::Frame<AD>& f1, sp::Rows<AD>& o) {
  if constexpr (J::kDim == 3) J::eval(def, f0, f1, o);
}

void joint_rows_ad(const JointDef& def, const sp::Frame<AD>& f0, const sp::Frame<AD>& f1, sp::Rows<AD>& o) {
  switch (def.type) {
#define TB_JOINT_AD3(id, T, kw, dim)      \
  case id:                                 \
    rows_ad<joints::T>(def, f0, f1, o);    \
    break;
    TWINBODY_JOINT_TYPES(TB_JOINT_AD3)
#undef TB_JOINT_AD3
    default:
      break;
  }
}

// K -= dQ_k/dq_l, C -= dQ_k/dv_l for the element's bodies (Q: 6 per body, generalized)
void add_element(const Model& m, const int body[2], const sp::V6<AD> Q[2], bool want_K, bool want_C, Triplets& K,
                 Triplets& C) {
  for (int k = 0; k < 2; ++k) {
    if (body[k] == kGround) continue;
    const int rk = m.bodies[body[k]].iv, nk = m.bodies[body[k]].nv;  // a particle: 3 (no rotation)
    for (int l = 0; l < 2; ++l) {
      if (body[l] == kGround) continue;
      const int cl = m.bodies[body[l]].iv, nl = m.bodies[body[l]].nv;
      for (int a = 0; a < nk; ++a)
        for (int s = 0; s < nl; ++s) {
          if (want_K) K.add(rk + a, cl + s, -Q[k][a].d[12 * l + s]);
          if (want_C) C.add(rk + a, cl + s, -Q[k][a].d[12 * l + 6 + s]);
        }
    }
  }
}

// The row kinds of a spatial joint type, read from its rows() (joints/rows.hpp) run over symbolic
// handles: the FE path's fast kernel (ExJoint3) takes a joint whose rows are, in this order,
// the three components of one difference d = p1 - p0 of the joint's points (np = 3, eq. 6),
// rows a . d (a a direction of body 0), then rows a . u (a of body 0, u of body 1), the last ones
// its kRotRows dimensionless rows; a distance or angle row, a motion (its row carries a time law)
// or another composition goes through the generic rows (eval_joints, G).
struct RowKinds {
  struct Handle {
    bool point = false;
    int body = 0;
    Vec3 x = Vec3::Zero();
  };
  struct Diff {
    Vec3 s1 = Vec3::Zero(), s0 = Vec3::Zero();
  };
  enum Kind { kNone, kPoint, kAD, kAU };
  Kind kind[kMaxJointRows] = {};
  int ia[kMaxJointRows] = {}, iu[kMaxJointRows] = {};
  Vec3 va[ExJoint3::kMaxVectors], vu[ExJoint3::kMaxVectors];
  int na = 0, nu = 0;
  Diff d;
  bool have_d = false, ok = true;

  Handle point(int k, const Vec3& s) const { return {true, k, s}; }
  Handle vector(int k, const Vec3& u) const { return {false, k, u}; }
  Diff diff(const Handle& x1, const Handle& x0) {
    ok = ok && x1.point && x0.point && x1.body == 1 && x0.body == 0;
    const Diff e{x1.x, x0.x};
    if (have_d) ok = ok && e.s1 == d.s1 && e.s0 == d.s0;  // one difference per joint
    d = e;
    have_d = true;
    return e;
  }
  // index of a direction in the table of its body (the same vector once)
  int index(Vec3* v, int& n, const Vec3& x) {
    for (int k = 0; k < n; ++k)
      if (v[k] == x) return k;
    if (n == ExJoint3::kMaxVectors) {
      ok = false;
      return 0;
    }
    v[n] = x;
    return n++;
  }
  void set(int row, Kind k) {
    ok = ok && row >= 0 && row < kMaxJointRows && kind[row] == kNone;
    if (ok) kind[row] = k;
  }
  void component(int row, const Diff&, int i) {
    ok = ok && i == row;
    set(row, kPoint);
  }
  void dot(int row, const Handle& a, const Handle& u) {
    ok = ok && !a.point && !u.point && a.body == 0 && u.body == 1;
    set(row, kAU);
    if (ok) {
      ia[row] = index(va, na, a.x);
      iu[row] = index(vu, nu, u.x);
    }
  }
  void dot(int row, const Handle& a, const Diff&) {
    ok = ok && !a.point && a.body == 0;
    set(row, kAD);
    if (ok) ia[row] = index(va, na, a.x);
  }
  void distance(int, const Diff&, double) { ok = false; }
  void angle(int, const Handle&, const Handle&, const Handle&, const Handle&) { ok = false; }

  // np, nd, nr of rows in the fast kernel's order (false: another composition)
  bool composition(int rows, int rot_rows, int& np, int& nd, int& nr) const {
    if (!ok) return false;
    np = nd = nr = 0;
    int r = 0;
    while (r < rows && kind[r] == kPoint) ++np, ++r;
    while (r < rows && kind[r] == kAD) ++nd, ++r;
    while (r < rows && kind[r] == kAU) ++nr, ++r;
    return r == rows && (np == 0 || np == 3) && nd <= 2 && nr <= 3 && nr == rot_rows;
  }
};

template <class J>
bool row_kinds_of(const JointDef& def, RowKinds& k) {
  if constexpr (J::kDim == 3 && !joints::MotionOf<J>::value) {
    J::rows(def, k);
    return true;
  }
  return false;
}
bool row_kinds(const JointDef& def, RowKinds& k) {
  switch (def.type) {
#define TB_JOINT_KINDS(id, T, kw, dim) \
  case id:                              \
    return row_kinds_of<joints::T>(def, k);
    TWINBODY_JOINT_TYPES(TB_JOINT_KINDS)
#undef TB_JOINT_KINDS
    default:
      return false;
  }
}

inline void set3(double* dst, const Vec3& x) {
  dst[0] = x.x();
  dst[1] = x.y();
  dst[2] = x.z();
}

}  // namespace

// ---- the stepper's spatial set-up: bodies in principal axes, force elements, fast-path joints ---

void ExplicitStepper::init_spatial() {
  const Model& m = m_;
  const int nb = ground_;
  b3_.assign(nb + 1, ExBody3{});
  P_.assign(nb + 1, Eigen::Matrix3d::Identity());
  pq_.assign(nb + 1, Eigen::Vector4d(1, 0, 0, 0));
  for (int i = 0; i < nb; ++i) {
    const Body& body = m.bodies[i];
    if (body.kind == BodyKind::Planar)
      throw std::invalid_argument("planar body '" + body.name + "' in a spatial scene");
    ExBody3& B = b3_[i];
    B.im = 1.0 / body.mass;
    for (int k = 0; k < 3; ++k) B.mg[k] = body.mass * m.gravity[k];
    if (!body.rigid()) {  // a particle: no inertia (1/I = 0: Pi and the orientation stay as they are)
      Jinv_.push_back(Eigen::Matrix3d::Zero());
      continue;
    }
    const Eigen::Matrix3d& J = body.inertia3;
    Eigen::Vector3d Ip = J.diagonal();
    const bool diagonal = J(0, 1) == 0.0 && J(0, 2) == 0.0 && J(1, 2) == 0.0 && J(1, 0) == 0.0 && J(2, 0) == 0.0 &&
                          J(2, 1) == 0.0;
    if (!diagonal) {  // principal axes: J = P diag(Ip) P^T, det P = +1
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(0.5 * (J + J.transpose()));
      Eigen::Matrix3d P = es.eigenvectors();
      if (P.determinant() < 0) P.col(2) = -P.col(2);
      P_[i] = P;
      Ip = es.eigenvalues();
      const Eigen::Quaterniond qP(P);
      pq_[i] = Eigen::Vector4d(qP.w(), qP.x(), qP.y(), qP.z());
    }
    Jinv_.push_back(J.inverse());
    for (int k = 0; k < 3; ++k) {
      B.I[k] = Ip[k];
      B.iI[k] = 1.0 / Ip[k];
    }
  }
  init_elements();
}

void ExplicitStepper::set_penalty3(bool generic) {
  j3_.clear();
  generic_.clear();
  auto slot = [this](int b) { return b == kGround ? ground_ : b; };
  auto prin = [this](int b, const Vec3& x) -> Vec3 { return b == kGround ? x : Vec3(P_[b].transpose() * x); };
  for (size_t j = 0; j < m_.joints.size(); ++j) {
    const JointDef& def = m_.joints[j];
    RowKinds kinds;
    int np = 0, nd = 0, nr = 0;
    if (generic || !row_kinds(def, kinds) || !kinds.composition(def.rows, nrot_[j], np, nd, nr)) {
      generic_.push_back(static_cast<int>(j));
      continue;
    }
    ExJoint3 x;
    x.j = static_cast<int>(j);
    x.b0 = slot(def.body[0]);
    x.b1 = slot(def.body[1]);
    x.row = def.row;
    x.np = np;
    x.nd = nd;
    x.nr = nr;
    set3(x.s0, prin(def.body[0], kinds.d.s0));
    set3(x.s1, prin(def.body[1], kinds.d.s1));
    x.g0 = def.body[0] == kGround;
    x.z0 = kinds.d.s0.isZero(0.0);
    x.z1 = kinds.d.s1.isZero(0.0);
    x.na = kinds.na;
    x.nu = kinds.nu;
    for (int k = 0; k < kinds.na; ++k) set3(x.va[k], prin(def.body[0], kinds.va[k]));
    for (int k = 0; k < kinds.nu; ++k) set3(x.vu[k], prin(def.body[1], kinds.vu[k]));
    for (int r = 0; r < def.rows; ++r) {
      x.ia[r] = kinds.ia[r];
      x.iu[r] = kinds.iu[r];
    }
    for (int r = 0; r < def.rows; ++r) {
      x.kp[r] = kp_[def.row + r];
      x.cp[r] = cp_[def.row + r];
      x.off[r] = off_[def.row + r];
    }
    j3_.push_back(x);
  }
}


// ---- linearization and effective masses ------------------------------------------------------

void penalty_linearization3(const Model& m, Data& d, double t, const double* q, const double* v, const double* kp,
                            const double* cp, const double* offset, Triplets& K, Triplets& C) {
  update_frames(m, d, q, v);
  for (const JointDef& def : m.joints) {
    const sp::Frame<AD> f0 = seeded_frame(d, def.body[0], 0), f1 = seeded_frame(d, def.body[1], 1);
    sp::Rows<AD> o;
    joint_rows_ad(def, f0, f1, o);
    sp::V6<AD> QK[2], QC[2];
    for (int k = 0; k < 2; ++k) {
      QK[k].setZero();
      QC[k].setZero();
      const Eigen::Matrix<AD, 6, 6>& G = k == 0 ? o.G0 : o.G1;
      for (int c = 0; c < 6; ++c)
        for (int r = 0; r < def.rows; ++r) {
          QK[k][c] -= G(r, c) * (kp[def.row + r] * (o.C[r] - offset[def.row + r]));
          QC[k][c] -= G(r, c) * (cp[def.row + r] * o.Cd[r]);
        }
    }
    add_element(m, def.body, QK, true, false, K, C);
    add_element(m, def.body, QC, false, true, K, C);
  }
  auto frame = [&d](int b, int slot) { return seeded_frame(d, b, slot); };
  for (const Spring& s : m.springs) {
    sp::GenForce<AD> g;
    sp::spring_force(m, s, d.probe.data(), frame(s.body[0], 0), frame(s.body[1], 1), free_length(m, s, t), t, g);
    add_element(m, s.body, g.Q, true, true, K, C);
  }
  for (const Torque& tq : m.torques) {
    sp::GenForce<AD> g;
    sp::torque_force(tq.axis, frame(tq.body, 0), frame(tq.reaction, 1), law_value(m, d, tq.law, t), g);
    const int body[2] = {tq.body, tq.reaction};
    add_element(m, body, g.Q, true, true, K, C);
  }
  for (const PointForce& pf : m.forces) {
    sp::GenForce<AD> g;
    sp::point_force(pf.s, Vec3(law_value(m, d, pf.law[0], t), law_value(m, d, pf.law[1], t), law_value(m, d, pf.law[2], t)), frame(pf.body, 0), g);
    const int body[2] = {pf.body, kGround};
    add_element(m, body, g.Q, true, true, K, C);
  }
  for (const Actuator& a : m.actuators) {
    const JointDef& j = m.joints[a.joint];
    sp::GenForce<AD> g;
    sp::actuator_force(j, a.kind, frame(j.body[0], 0), frame(j.body[1], 1), law_value(m, d, a.law, t), g);
    add_element(m, j.body, g.Q, true, true, K, C);
  }
}

void inverse_effective_masses3(const Model& m, Data& d, const double* q, std::vector<double>& W,
                               std::vector<double>& ws) {
  update_frames(m, d, q, nullptr);
  eval_joints(m, d, 0.0);  // G only
  std::vector<Eigen::Matrix3d> Jinv(m.bodies.size(), Eigen::Matrix3d::Zero());  // particles: no rotation
  for (size_t b = 0; b < m.bodies.size(); ++b)
    if (m.bodies[b].rigid()) Jinv[b] = m.bodies[b].inertia3.inverse();
  W.clear();
  for (size_t j = 0; j < m.joints.size(); ++j) {
    const JointDef& def = m.joints[j];
    const JointEval& e = d.joints[j];
    Eigen::MatrixXd Wj = Eigen::MatrixXd::Zero(def.rows, def.rows);
    for (int k = 0; k < 2; ++k) {
      if (def.body[k] == kGround) continue;
      const Body& b = m.bodies[def.body[k]];
      const Eigen::MatrixXd G = e.G[k];
      Wj += G.leftCols(3) * G.leftCols(3).transpose() / b.mass;
      if (b.rigid()) Wj += G.rightCols(3) * Jinv[def.body[k]] * G.rightCols(3).transpose();
    }
    for (int r = 0; r < def.rows; ++r)
      for (int s = 0; s < def.rows; ++s) W.push_back(Wj(r, s));
  }
  ws.clear();
  for (const Spring& s : m.springs) {
    const auto &f0 = d.frame3(s.body[0]), &f1 = d.frame3(s.body[1]);
    const Vec3 dv = f1.r + f1.R * s.s[1] - f0.r - f0.R * s.s[0];
    const Vec3 u = dv.norm() > 0 ? Vec3(dv.normalized()) : Vec3(Vec3::UnitX());
    double w = 0.0;
    for (int k = 0; k < 2; ++k) {
      if (s.body[k] == kGround) continue;
      const auto& f = k == 0 ? f0 : f1;
      const Vec3 g = s.s[k].cross(f.R.transpose() * u);  // rotation part of u^T dp/d(w_B)
      w += 1.0 / m.bodies[s.body[k]].mass + g.dot(Jinv[s.body[k]] * g);
    }
    ws.push_back(w);
  }
}

}  // namespace twinbody
