#include "twinbody/outputs.hpp"

#include <algorithm>
#include <cmath>

namespace twinbody {

void eval_outputs(const Model& m, Data& d, double t, const double* q, const double* v, const double* lambda,
                  OutputRow& out) {
  update_frames(m, d, q, v);
  eval_joints(m, d);
  eval_forces(m, d, t);
  for (size_t j = 0; j < m.joints.size(); ++j) {
    const JointDef& def = m.joints[j];
    const JointEval& e = d.joints[j];
    // generalized constraint force on body k is -G_k^T lambda; report body[0] on body[1]
    const int k = def.body[1] != kGround ? 1 : 0;
    const double sign = k == 1 ? -1.0 : 1.0;
    const JointBlock& G = e.G[k];
    double R[3] = {0, 0, 0};
    for (int c = 0; c < 3; ++c)
      for (int r = 0; r < def.rows; ++r) R[c] += sign * G(r, c) * lambda[def.row + r];
    const Vec2 P = d.frame(def.body[k]).offset(def.s[k]);
    out.reaction_force[2 * j] = R[0];
    out.reaction_force[2 * j + 1] = R[1];
    out.reaction_torque[j] = R[2] - (P.x() * R[1] - P.y() * R[0]);
    double vmax = 0.0, vdmax = 0.0;
    for (int r = 0; r < def.rows; ++r) {
      vmax = std::max(vmax, std::abs(e.C[r]));
      vdmax = std::max(vdmax, std::abs(e.Cd[r]));
    }
    out.violation[j] = vmax;
    out.velocity_violation[j] = vdmax;
  }
  for (size_t i = 0; i < m.springs.size(); ++i) {
    const SpringState s = spring_state(m, d, static_cast<int>(i), t);
    out.spring[4 * i] = s.L;
    out.spring[4 * i + 1] = s.Ld;
    out.spring[4 * i + 2] = s.f;
    out.spring[4 * i + 3] = s.L0;
  }
  for (size_t i = 0; i < m.torques.size(); ++i) out.drive[i] = m.law(m.torques[i].law, t);
  out.energy[0] = kinetic_energy(m, d);
  out.energy[1] = potential_energy(m, d, t);
  out.energy[2] = d.power;
  out.energy[3] = d.dissipation;
}

}  // namespace twinbody
