// Data: every buffer a kernel writes, sized once from a Model (nothing is allocated after that).
#pragma once
#include <vector>

#include "model.hpp"
#include "spatial.hpp"

namespace twinbody {

// Kinematic state of one planar body, cached once per evaluation: p_W = r + R(theta) s_B.
// Templated on the scalar so that planar joint types written as templates get their second-order
// terms by automatic differentiation (constraints.cpp); the kernels use PlanarFrame<double>.
// A planar particle is a frame with c = 1, s = 0, w = 0.
template <class T>
struct PlanarFrame {
  using V2 = Eigen::Matrix<T, 2, 1>;
  V2 r = V2::Zero();      // centre of mass, world
  T c = T(1), s = T(0);   // cos, sin of the body angle
  V2 v = V2::Zero();      // velocity of the centre of mass, world
  T w = T(0);             // angular velocity
  // world offset of a body-frame point: R s
  V2 offset(const Vec3& sB) const { return V2(c * sB.x() - s * sB.y(), s * sB.x() + c * sB.y()); }
};
using BodyFrame = PlanarFrame<double>;

// What a planar joint type's eval() writes: rows, and Jacobian blocks with all three columns
// (x, y, theta) of each body; the dispatcher (constraints.cpp) copies the columns a body has
// (a particle has no theta column).
template <class T>
struct PlanarRows {
  T C[kMaxJointRows], Cd[kMaxJointRows], gamma[kMaxJointRows];
  Eigen::Matrix<T, kMaxJointRows, 3, Eigen::RowMajor> G0, G1;
};

// What a joint type writes for one joint at one state: rows, Jacobian blocks per body, -Gdot v.
struct JointEval {
  double C[kMaxJointRows] = {0};
  double Cd[kMaxJointRows] = {0};     // G v
  double gamma[kMaxJointRows] = {0};  // -Gdot v, so that G a = gamma on the constraint manifold
  JointBlock G[2];                    // dC/dv of body[0] and body[1] (rows x nv of that body)
};

// Second-order terms of a joint's rows, for the IDA Jacobian (all blocks rows|nv x nq of a body).
struct JointSecond {
  JointBlock Hw[2][2];  // d(G_k^T w)/dq_l
  JointBlock Du[2];     // d(G u)/dq_l
  JointBlock Dgq[2];    // d(gamma)/dq_l
  JointBlock Dgv[2];    // d(gamma)/dv_l
};

struct Data {
  std::vector<BodyFrame> frames;  // one per body (planar bodies)
  BodyFrame ground;               // identity frame at rest
  std::vector<spatial::Frame<double>> frames3;  // one per body (spatial bodies)
  spatial::Frame<double> ground3;
  std::vector<JointEval> joints;  // one per joint
  Vec Q;                          // generalized applied forces (nv)
  double power = 0.0;             // power of drives (torques, point forces): d(work)/dt
  double dissipation = 0.0;       // power dissipated by dampers
  Vec tmp_v;                      // nv scratch
  std::vector<double> probe;      // values of the Model's probes at the current state (eval_probes)
  std::vector<double> input;      // the inputs' values, as last set (Model::input0 at first)

  explicit Data(const Model& m)
      : frames(m.bodies.size()),
        frames3(m.bodies.size()),
        joints(m.joints.size()),
        Q(Vec::Zero(m.nv)),
        tmp_v(Vec::Zero(m.nv)),
        probe(m.probes.size(), 0.0),
        input(m.input0) {
    for (size_t j = 0; j < m.joints.size(); ++j) {
      const auto& def = m.joints[j];
      for (int k = 0; k < 2; ++k) {
        int nv = def.body[k] == kGround ? 0 : m.bodies[def.body[k]].nv;
        joints[j].G[k].setZero(def.rows, nv);
      }
    }
  }
  const BodyFrame& frame(int body) const { return body == kGround ? ground : frames[body]; }
  const spatial::Frame<double>& frame3(int body) const { return body == kGround ? ground3 : frames3[body]; }
};

}  // namespace twinbody
