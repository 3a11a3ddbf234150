// Set-up of the FE path (not hot): the stepper's force elements (both dimensions); for planar
// scenes the linearized penalty model and the inverse effective masses (explicit.hpp); the
// spatial ones: explicit_spatial_setup.cpp.
#include <stdexcept>

#include "twinbody/explicit.hpp"
#include "twinbody/forces_jacobian.hpp"

namespace twinbody {

// Springs, torques, point forces and actuators as the stepper holds them. Spatial scenes: body
// points and axes in the bodies' principal frames (P_, set by init_spatial() before).
void ExplicitStepper::init_elements() {
  const Model& m = m_;
  auto slot = [this](int b) { return b == kGround ? ground_ : b; };
  auto prin = [this](int b, const Vec3& x) -> Vec3 {
    return !spatial_ || b == kGround ? x : Vec3(P_[b].transpose() * x);
  };
  auto set3 = [](double* dst, const Vec3& x) {
    for (int k = 0; k < 3; ++k) dst[k] = x[k];
  };
  for (const Spring& sp : m.springs) {
    if (sp.law < 0 && sp.c != 0.0) physical_dampers_ = true;  // a law's force is an applied one
    ExSpring s;
    s.i = static_cast<int>(&sp - m.springs.data());
    s.applied = sp.law >= 0;
    s.b0 = slot(sp.body[0]);
    s.b1 = slot(sp.body[1]);
    s.law = sp.length_law;
    s.s0x = sp.s[0].x();
    s.s0y = sp.s[0].y();
    s.s1x = sp.s[1].x();
    s.s1y = sp.s[1].y();
    set3(s.s03, prin(sp.body[0], sp.s[0]));
    set3(s.s13, prin(sp.body[1], sp.s[1]));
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
    f.sx = pf.s.x();
    f.sy = pf.s.y();
    set3(f.s3, prin(pf.body, pf.s));
    forces_.push_back(f);
  }
  for (const Actuator& a : m.actuators) {
    const JointDef& j = m.joints[a.joint];
    if (!spatial_) {  // planar: a torque about a revolute joint, body[0] on body[1]
      if (a.kind != 1)
        throw std::invalid_argument("planar actuator '" + a.name + "': only torques about a revolute joint");
      ExTorque t;
      t.b = slot(j.body[1]);
      t.r = slot(j.body[0]);
      t.law = a.law;
      torques_.push_back(t);
      continue;
    }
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

void inverse_effective_masses(const Model& m, Data& d, const double* q, std::vector<double>& W,
                              std::vector<double>& ws) {
  if (m.dim == 3) return inverse_effective_masses3(m, d, q, W, ws);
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

}  // namespace twinbody
