// Set-up kernels of the FE path for planar scenes (not hot): the linearized penalty model and the
// inverse effective masses (explicit.hpp); spatial scenes: explicit_spatial_setup.cpp.
#include "twinbody/explicit.hpp"
#include "twinbody/forces_jacobian.hpp"

namespace twinbody {

namespace {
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
}  // namespace

void penalty_linearization(const Model& m, Data& d, double t, const double* q, const double* v, const double* kp,
                           const double* cp, const double* offset, Triplets& K, Triplets& C) {
  if (m.dim == 3) return penalty_linearization3(m, d, t, q, v, kp, cp, offset, K, C);
  update_frames(m, d, q, v);
  eval_joints(m, d);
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

void inverse_effective_masses(const Model& m, Data& d, const double* q, std::vector<double>& W,
                              std::vector<double>& ws) {
  if (m.dim == 3) return inverse_effective_masses3(m, d, q, W, ws);
  update_frames(m, d, q, nullptr);
  eval_joints(m, d);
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

}  // namespace twinbody
