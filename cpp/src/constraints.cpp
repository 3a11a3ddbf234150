// Joint rows: the only switch on joint type lives here, generated from the joint list.
#include <stdexcept>

#include "twinbody/joint_list.hpp"
#include "twinbody/kernels.hpp"

namespace twinbody {

using namespace joints;

// (frames) => C, G, G v, gamma of every joint
void eval_joints(const Model& m, Data& d) {
  for (size_t j = 0; j < m.joints.size(); ++j) {
    const JointDef& def = m.joints[j];
    const BodyFrame& f0 = d.frame(def.body[0]);
    const BodyFrame& f1 = d.frame(def.body[1]);
    JointEval& e = d.joints[j];
    switch (def.type) {
#define TB_JOINT_EVAL(id, T, kw, dim) \
  case id:                             \
    T::eval(def, f0, f1, e);           \
    break;
      TWINBODY_JOINT_TYPES(TB_JOINT_EVAL)
#undef TB_JOINT_EVAL
      default:
        break;
    }
  }
}

void joint_second(const Model& m, const Data& d, int j, const double* w, const double* u, JointSecond& o) {
  const JointDef& def = m.joints[j];
  const double* u0 = (u && def.body[0] != kGround) ? u + m.bodies[def.body[0]].iv : nullptr;
  const double* u1 = (u && def.body[1] != kGround) ? u + m.bodies[def.body[1]].iv : nullptr;
  const BodyFrame& f0 = d.frame(def.body[0]);
  const BodyFrame& f1 = d.frame(def.body[1]);
  for (int k = 0; k < 2; ++k) {
    const int nvk = def.body[k] == kGround ? 0 : m.bodies[def.body[k]].nv;
    for (int l = 0; l < 2; ++l) {
      const int nql = def.body[l] == kGround ? 0 : m.bodies[def.body[l]].nq;
      o.Hw[k][l].setZero(nvk, nql);
    }
    o.Du[k].setZero(def.rows, nvk);
    o.Dgq[k].setZero(def.rows, nvk);
    o.Dgv[k].setZero(def.rows, nvk);
  }
  switch (def.type) {
#define TB_JOINT_SECOND(id, T, kw, dim)     \
  case id:                                   \
    T::second(def, f0, f1, w, u0, u1, o);    \
    break;
    TWINBODY_JOINT_TYPES(TB_JOINT_SECOND)
#undef TB_JOINT_SECOND
    default:
      break;
  }
}

void add_GT(const Model& m, const Data& d, const double* w, double scale, double* out) {
  for (size_t j = 0; j < m.joints.size(); ++j) {
    const JointDef& def = m.joints[j];
    const JointEval& e = d.joints[j];
    for (int k = 0; k < 2; ++k) {
      if (def.body[k] == kGround) continue;
      double* o = out + m.bodies[def.body[k]].iv;
      const JointBlock& G = e.G[k];
      for (int c = 0; c < G.cols(); ++c) {
        double acc = 0.0;
        for (int r = 0; r < def.rows; ++r) acc += G(r, c) * w[def.row + r];
        o[c] += scale * acc;
      }
    }
  }
}

void apply_G(const Model& m, const Data& d, const double* u, double* out) {
  for (size_t j = 0; j < m.joints.size(); ++j) {
    const JointDef& def = m.joints[j];
    const JointEval& e = d.joints[j];
    for (int r = 0; r < def.rows; ++r) out[def.row + r] = 0.0;
    for (int k = 0; k < 2; ++k) {
      if (def.body[k] == kGround) continue;
      const double* uk = u + m.bodies[def.body[k]].iv;
      const JointBlock& G = e.G[k];
      for (int r = 0; r < def.rows; ++r) {
        double acc = 0.0;
        for (int c = 0; c < G.cols(); ++c) acc += G(r, c) * uk[c];
        out[def.row + r] += acc;
      }
    }
  }
}

}  // namespace twinbody
