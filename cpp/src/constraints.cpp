// Joint rows: the only switch on joint type lives here, generated from the joint list.
#include <stdexcept>

#include "twinbody/joint_list.hpp"
#include "twinbody/kernels.hpp"

namespace twinbody {

using namespace joints;

template <class J>
static void eval_one(const JointDef& def, const Data& d, JointEval& e) {
  if constexpr (J::kDim == 2) {
    J::eval(def, d.frame(def.body[0]), d.frame(def.body[1]), e);
  } else {
    spatial::Rows<double> o;
    J::eval(def, d.frame3(def.body[0]), d.frame3(def.body[1]), o);
    for (int i = 0; i < J::kRows; ++i) {
      e.C[i] = o.C[i];
      e.Cd[i] = o.Cd[i];
      e.gamma[i] = o.gamma[i];
    }
    if (e.G[0].cols()) e.G[0] = o.G0.topRows(J::kRows);
    if (e.G[1].cols()) e.G[1] = o.G1.topRows(J::kRows);
  }
}

// (frames) => C, G, G v, gamma of every joint
void eval_joints(const Model& m, Data& d) {
  for (size_t j = 0; j < m.joints.size(); ++j) {
    const JointDef& def = m.joints[j];
    JointEval& e = d.joints[j];
    switch (def.type) {
#define TB_JOINT_EVAL(id, T, kw, dim) \
  case id:                             \
    eval_one<T>(def, d, e);            \
    break;
      TWINBODY_JOINT_TYPES(TB_JOINT_EVAL)
#undef TB_JOINT_EVAL
      default:
        break;
    }
  }
}

// planar joint types only: spatial joints get their second-order terms by automatic differentiation
template <class J>
static void second_one(const JointDef& def, const BodyFrame& f0, const BodyFrame& f1, const double* w,
                       const double* u0, const double* u1, JointSecond& o) {
  if constexpr (J::kDim == 2) J::second(def, f0, f1, w, u0, u1, o);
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
#define TB_JOINT_SECOND(id, T, kw, dim)         \
  case id:                                       \
    second_one<T>(def, f0, f1, w, u0, u1, o);    \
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
