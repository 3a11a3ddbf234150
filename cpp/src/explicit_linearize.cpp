// The FE path's set-up kernels outside the stepper (not hot; explicit.hpp): the linearized penalty
// model and the inverse effective masses that solvers/penalty.py plans the penalties from, in the
// velocity coordinates of each body kind (planar: (xdot, ydot, w); spatial: (rdot_W, w_B)).
//
// Spatial linearization. Each element (joint, spring, torque, point force, actuator) is evaluated
// with forward-mode dual numbers whose 24 seeds are, per body of the element, the position and
// rotation perturbations (dr_W, dtheta_B) with R <- R (I + [dtheta_B]x) (first order of
// R exp([dtheta_B]x): exact for first derivatives) and the velocity perturbations (drdot_W, dw_B).
// With Q the generalized force of the element (world force, body-frame torque):
//   joints: K = -dQ/d(dr, dtheta) of Q = -G^T kp (C - c)   (= G^T kp G + the geometric term)
//           C = -dQ/d(drdot, dw)  of Q = -G^T cp C_dot     (= G^T cp G, the isotropic bound of eq. 6)
//   force elements: K and C of their Q as written in spatial_forces.hpp.
// The free body's gyroscopic term is not linearized: the drift integrates it exactly (NO_SQUISH),
// it sets no stability limit. Planar: the penalty rows' G^T kp G plus joint_second's geometric
// term, the force elements through add_force_jacobian.
#include <Eigen/Dense>
#include <algorithm>
#include <type_traits>

#include "twinbody/dual.hpp"
#include "twinbody/explicit.hpp"
#include "twinbody/forces_jacobian.hpp"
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

// splits add_force_jacobian's columns: [0, nv) are q-derivatives (K), [nv, 2nv) v-derivatives (C)
struct SplitAcc {
  Triplets& K;
  Triplets& C;
  int nv;
  void add(int r, int c, double v) {
    if (c < nv)
      K.add(r, c, v);
    else
      C.add(r, c - nv, v);
  }
};

void linearization_planar(const Model& m, Data& d, double t, const double* q, const double* v, const double* kp,
                           const double* cp, const double* offset, Triplets& K, Triplets& C) {
  update_frames(m, d, q, v);
  eval_joints(m, d, t);
  JointSecond o;
  for (size_t j = 0; j < m.joints.size(); ++j) {
    const JointDef& def = m.joints[j];
    const JointEval& e = d.joints[j];
    double w[kMaxJointRows];
    for (int r = 0; r < def.rows; ++r) w[r] = kp[def.row + r] * (e.C[r] - offset[def.row + r]);
    joint_second(m, d, static_cast<int>(j), w, nullptr, o);
    for (int k = 0; k < 2; ++k) {
      if (def.body[k] == kGround) continue;
      const Body& bk = m.bodies[def.body[k]];
      for (int l = 0; l < 2; ++l) {
        if (def.body[l] == kGround) continue;
        const Body& bl = m.bodies[def.body[l]];
        const JointBlock& Gk = e.G[k];
        const JointBlock& Gl = e.G[l];
        for (int a = 0; a < Gk.cols(); ++a)
          for (int b = 0; b < Gl.cols(); ++b) {
            double gk = 0.0, gc = 0.0;
            for (int r = 0; r < def.rows; ++r) {
              gk += kp[def.row + r] * Gk(r, a) * Gl(r, b);
              gc += cp[def.row + r] * Gk(r, a) * Gl(r, b);
            }
            K.add(bk.iv + a, bl.iv + b, gk + o.Hw[k][l](a, b));
            C.add(bk.iv + a, bl.iv + b, gc);
          }
      }
    }
  }
  SplitAcc acc{K, C, m.nv};
  add_force_jacobian(m, d, t, 0, 0, m.nv, -1, -1, -1.0, acc);
}

void linearization_spatial(const Model& m, Data& d, double t, const double* q, const double* v, const double* kp,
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

void effective_masses_planar(const Model& m, Data& d, const double* q, std::vector<double>& W,
                              std::vector<double>& ws) {
  update_frames(m, d, q, nullptr);
  eval_joints(m, d, 0.0);  // G only
  W.clear();
  for (size_t j = 0; j < m.joints.size(); ++j) {
    const JointDef& def = m.joints[j];
    const JointEval& e = d.joints[j];
    for (int r = 0; r < def.rows; ++r)
      for (int s = 0; s < def.rows; ++s) {
        double acc = 0.0;
        for (int k = 0; k < 2; ++k) {
          if (def.body[k] == kGround) continue;
          const int iv = m.bodies[def.body[k]].iv;
          const JointBlock& G = e.G[k];
          for (int c = 0; c < G.cols(); ++c) acc += G(r, c) * G(s, c) / m.mass[iv + c];
        }
        W.push_back(acc);
      }
  }
  ws.clear();
  for (size_t i = 0; i < m.springs.size(); ++i) {
    const SpringState s = spring_state(m, d, static_cast<int>(i), 0.0);
    const Vec2 P[2] = {s.P0, s.P1};
    double w = 0.0;
    for (int k = 0; k < 2; ++k) {
      const int b = m.springs[i].body[k];
      if (b == kGround) continue;
      w += 1.0 / m.bodies[b].mass;
      if (!m.bodies[b].rigid()) continue;  // a particle: its point is its centre
      const double uq = s.u.dot(Vec2(-P[k].y(), P[k].x()));
      w += uq * uq / m.bodies[b].inertia;
    }
    ws.push_back(w);
  }
}

void effective_masses_spatial(const Model& m, Data& d, const double* q, std::vector<double>& W,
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

}  // namespace

void penalty_linearization(const Model& m, Data& d, double t, const double* q, const double* v, const double* kp,
                           const double* cp, const double* offset, Triplets& K, Triplets& C) {
  if (m.dim == 3)
    linearization_spatial(m, d, t, q, v, kp, cp, offset, K, C);
  else
    linearization_planar(m, d, t, q, v, kp, cp, offset, K, C);
}

void inverse_effective_masses(const Model& m, Data& d, const double* q, std::vector<double>& W,
                              std::vector<double>& ws) {
  if (m.dim == 3)
    effective_masses_spatial(m, d, q, W, ws);
  else
    effective_masses_planar(m, d, q, W, ws);
}

std::vector<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> joint_blocks(
    const Model& m, const std::vector<double>& W) {
  std::vector<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> out;
  size_t at = 0;  // W_j's first entry: the blocks before it, concatenated
  for (const JointDef& j : m.joints) {
    out.emplace_back(j.rows, j.rows);
    std::copy(W.begin() + at, W.begin() + at + j.rows * j.rows, out.back().data());
    at += j.rows * j.rows;
  }
  return out;
}

}  // namespace twinbody
