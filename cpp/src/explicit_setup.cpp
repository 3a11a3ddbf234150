// Set-up of the FE stepper (not hot; explicit_stepper.hpp): the bodies of each kind (spatial:
// principal axes), the force elements, the joints on the fast path (planar: point coincidence;
// spatial: the row kinds of the joint type, RowKinds) and the penalties in use.
#include <Eigen/Eigenvalues>
#include <stdexcept>

#include "twinbody/explicit_stepper.hpp"
#include "twinbody/joint_list.hpp"

namespace twinbody {

namespace {

// The row kinds of a spatial joint type, read from its rows() (joints/rows.hpp) run over symbolic
// handles: the spatial fast kernel (ExJoint3, explicit_kinds.hpp) takes a joint whose rows are, in this order,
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

// ---- per kind: the bodies, a body-frame vector in the stepper's frame, a fast-path joint ----

void init_bodies(const Model& m, std::vector<ExBody>& b, PlanarKind::Principal&) {
  for (size_t i = 0; i + 1 < b.size(); ++i) {
    const Body& body = m.bodies[i];
    if (body.kind == BodyKind::Spatial)
      throw std::invalid_argument("spatial body '" + body.name + "' in a planar scene");
    b[i].im = 1.0 / body.mass;
    b[i].iI = body.rigid() ? 1.0 / body.inertia : 0.0;  // a particle: no rotation (th = 0, w = 0)
    b[i].gx = body.mass * m.gravity.x();
    b[i].gy = body.mass * m.gravity.y();
  }
}

void init_bodies(const Model& m, std::vector<ExBody3>& b, SpatialKind::Principal& pr) {
  const int nb = static_cast<int>(b.size()) - 1;
  pr.P.assign(nb + 1, Eigen::Matrix3d::Identity());
  pr.pq.assign(nb + 1, Eigen::Vector4d(1, 0, 0, 0));
  pr.axes.assign(nb + 1, 0);
  for (int i = 0; i < nb; ++i) {
    const Body& body = m.bodies[i];
    if (body.kind == BodyKind::Planar)
      throw std::invalid_argument("planar body '" + body.name + "' in a spatial scene");
    ExBody3& B = b[i];
    B.im = 1.0 / body.mass;
    for (int k = 0; k < 3; ++k) B.mg[k] = body.mass * m.gravity[k];
    if (!body.rigid()) {  // a particle: no inertia (1/I = 0: Pi and the orientation stay as they are)
      pr.Jinv.push_back(Eigen::Matrix3d::Zero());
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
      pr.P[i] = P;
      Ip = es.eigenvalues();
      const Eigen::Quaterniond qP(P);
      pr.pq[i] = Eigen::Vector4d(qP.w(), qP.x(), qP.y(), qP.z());
      pr.axes[i] = 1;
    }
    pr.Jinv.push_back(J.inverse());
    for (int k = 0; k < 3; ++k) {
      B.I[k] = Ip[k];
      B.iI[k] = 1.0 / Ip[k];
    }
  }
}

// a body-frame vector of body b as the stepper holds it (spatial: in the principal frame)
Vec3 principal(const PlanarKind::Principal&, int, const Vec3& x) { return x; }
Vec3 principal(const SpatialKind::Principal& pr, int b, const Vec3& x) {
  return b == kGround ? x : Vec3(pr.P[b].transpose() * x);
}

// joint j on the planar fast path: a point-coincidence joint (2 rows, both point rows)
bool fast_joint(const Model& m, int j, int, int ground, const PlanarKind::Principal&, const double* kp,
                const double* cp, const double* off, ExPoint& p) {
  const JointDef& def = m.joints[j];
  if (!(joint_info(def.type).point_rows == 2 && def.rows == 2)) return false;
  auto slot = [ground](int b) { return b == kGround ? ground : b; };
  p.j = j;
  p.b0 = slot(def.body[0]);
  p.b1 = slot(def.body[1]);
  p.row = def.row;
  p.s0x = def.s[0].x();
  p.s0y = def.s[0].y();
  p.s1x = def.s[1].x();
  p.s1y = def.s[1].y();
  p.ox = off[def.row];
  p.oy = off[def.row + 1];
  PlanarKind::set_gains(p, kp + def.row, cp + def.row, def.rows);
  return true;
}

// joint j on the spatial fast path: a composition of point, a . d and a . u rows (RowKinds)
bool fast_joint(const Model& m, int j, int nrot, int ground, const SpatialKind::Principal& pr, const double* kp,
                const double* cp, const double* off, ExJoint3& x) {
  const JointDef& def = m.joints[j];
  RowKinds kinds;
  int np = 0, nd = 0, nr = 0;
  if (!row_kinds(def, kinds) || !kinds.composition(def.rows, nrot, np, nd, nr)) return false;
  auto slot = [ground](int b) { return b == kGround ? ground : b; };
  x.j = j;
  x.b0 = slot(def.body[0]);
  x.b1 = slot(def.body[1]);
  x.row = def.row;
  x.np = np;
  x.nd = nd;
  x.nr = nr;
  set3(x.s0, principal(pr, def.body[0], kinds.d.s0));
  set3(x.s1, principal(pr, def.body[1], kinds.d.s1));
  x.g0 = def.body[0] == kGround;
  x.z0 = kinds.d.s0.isZero(0.0);
  x.z1 = kinds.d.s1.isZero(0.0);
  x.na = kinds.na;
  x.nu = kinds.nu;
  for (int k = 0; k < kinds.na; ++k) set3(x.va[k], principal(pr, def.body[0], kinds.va[k]));
  for (int k = 0; k < kinds.nu; ++k) set3(x.vu[k], principal(pr, def.body[1], kinds.vu[k]));
  for (int r = 0; r < def.rows; ++r) {
    x.ia[r] = kinds.ia[r];
    x.iu[r] = kinds.iu[r];
    x.off[r] = off[def.row + r];
  }
  SpatialKind::set_gains(x, kp + def.row, cp + def.row, def.rows);
  return true;
}

}  // namespace

template <class Kind>
FeStepper<Kind>::FeStepper(const Model& m) : m_(m), d_(m) {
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
  b_.assign(nb + 1, Body{});
  init_bodies(m, b_, pr_);
  init_elements();
  set_penalty(kp_.data(), cp_.data(), off_.data(), false);
}

// Springs, torques, point forces and actuators as the stepper holds them (body points and axes:
// spatial ones in the bodies' principal frames)
template <class Kind>
void FeStepper<Kind>::init_elements() {
  const Model& m = m_;
  auto slot = [this](int b) { return b == kGround ? ground_ : b; };
  auto prin = [this](int b, const Vec3& x) { return principal(pr_, b, x); };
  for (const Spring& sp : m.springs) {
    if (sp.law < 0 && sp.c != 0.0) physical_dampers_ = true;  // a law's force is an applied one
    ExSpring s;
    s.i = static_cast<int>(&sp - m.springs.data());
    s.applied = sp.law >= 0;
    s.b0 = slot(sp.body[0]);
    s.b1 = slot(sp.body[1]);
    s.law = sp.length_law;
    set3(s.s0, prin(sp.body[0], sp.s[0]));
    set3(s.s1, prin(sp.body[1], sp.s[1]));
    s.k = s.applied ? 0.0 : sp.k;  // a law has no potential and no damper part
    s.c = s.applied ? 0.0 : sp.c;
    s.L0 = s.L0_prev = sp.L0;
    springs_.push_back(s);
  }
  for (const Torque& tq : m.torques) {
    ExTorque t;
    t.b = slot(tq.body);
    t.r = slot(tq.reaction);
    t.law = tq.law;
    set3(t.axis, tq.axis);
    torques_.push_back(t);
  }
  for (const PointForce& pf : m.forces) {
    if (pf.body == kGround) continue;
    ExForce f;
    f.b = pf.body;
    for (int k = 0; k < m.dim; ++k) f.law[k] = pf.law[k];
    set3(f.s, prin(pf.body, pf.s));
    forces_.push_back(f);
  }
  for (const Actuator& a : m.actuators) {
    const JointDef& j = m.joints[a.joint];
    if constexpr (Kind::kDim == 2) {  // planar: a torque about a revolute joint, body[0] on body[1]
      if (a.kind != 1)
        throw std::invalid_argument("planar actuator '" + a.name + "': only torques about a revolute joint");
      ExTorque t;
      t.b = slot(j.body[1]);
      t.r = slot(j.body[0]);
      t.law = a.law;
      torques_.push_back(t);
    } else {
      ExActuator3 x;
      x.b0 = slot(j.body[0]);
      x.b1 = slot(j.body[1]);
      x.kind = a.kind;
      x.law = a.law;
      set3(x.u0, prin(j.body[0], j.u[0]));
      set3(x.s0, prin(j.body[0], j.s[0]));
      set3(x.s1, prin(j.body[1], j.s[1]));
      x.g0 = j.body[0] == kGround;
      x.z0 = j.s[0].isZero(0.0);
      x.z1 = j.s[1].isZero(0.0);
      act3_.push_back(x);
    }
  }
}

template <class Kind>
void FeStepper<Kind>::set_penalty(const double* kp, const double* cp, const double* offset, bool generic) {
  kp_.assign(kp, kp + m_.nc);
  cp_.assign(cp, cp + m_.nc);
  kp_set_ = kp_;
  cp_set_ = cp_;
  off_.assign(offset, offset + m_.nc);
  rec_n_ = -1;  // the kept record-mode evaluation had the old penalties
  fast_.clear();
  generic_.clear();
  for (size_t j = 0; j < m_.joints.size(); ++j) {
    const int jj = static_cast<int>(j);
    Joint x;
    if (!generic && fast_joint(m_, jj, nrot_[j], ground_, pr_, kp_.data(), cp_.data(), off_.data(), x))
      fast_.push_back(x);
    else
      generic_.push_back(jj);
  }
}

template <class Kind>
void FeStepper<Kind>::push_penalty() {
  for (Joint& x : fast_) {
    const JointDef& def = m_.joints[x.j];
    Kind::set_gains(x, kp_.data() + def.row, cp_.data() + def.row, def.rows);
  }
}

template <class Kind>
void FeStepper<Kind>::set_limits(double max_separation, double energy_growth, double direction_floor,
                                 double max_angle, double max_dissipation, double energy_floor) {
  max_diss_ = max_dissipation;
  e_floor_ = energy_floor;
  max_sep2_ = max_separation * max_separation;
  max_ang2_ = max_angle * max_angle;
  energy_growth_ = energy_growth;
  eps2_ = direction_floor * direction_floor;
}

#define TB_FE_SETUP(K)                                                                                      \
  template FeStepper<K>::FeStepper(const Model&);                                                           \
  template void FeStepper<K>::init_elements();                                                              \
  template void FeStepper<K>::set_penalty(const double*, const double*, const double*, bool);               \
  template void FeStepper<K>::push_penalty();                                                               \
  template void FeStepper<K>::set_limits(double, double, double, double, double, double);
TWINBODY_FE_KINDS(TB_FE_SETUP)
#undef TB_FE_SETUP

}  // namespace twinbody
