// Joint rows: the switch on joint type, generated from the joint list.
#include <algorithm>
#include <stdexcept>
#include <type_traits>

#include <unsupported/Eigen/AutoDiff>

#include "twinbody/joint_list.hpp"
#include "twinbody/kernels.hpp"

namespace twinbody {

using namespace joints;

// (always inlined: as a call, under link-time optimization, ~19 instructions a block)
template <int Rows, class Src>
static inline __attribute__((always_inline)) void copy_block(const Src& src, JointBlock& dst) {
  const int cols = static_cast<int>(dst.cols());
  if (cols == 6) {
    for (int r = 0; r < Rows; ++r)
      for (int c = 0; c < 6; ++c) dst.coeffRef(r, c) = src.coeff(r, c);
  } else if (cols == 3) {
    for (int r = 0; r < Rows; ++r)
      for (int c = 0; c < 3; ++c) dst.coeffRef(r, c) = src.coeff(r, c);
  } else if (cols) {
    for (int r = 0; r < Rows; ++r)
      for (int c = 0; c < cols; ++c) dst.coeffRef(r, c) = src.coeff(r, c);
  }
}

template <class J>
static void eval_one(const Model& m, const JointDef& def, const Data& d, double t, JointEval& e) {
  if constexpr (J::kDim == 2) {
    PlanarRows<double> o;
    J::eval(def, d.frame(def.body[0]), d.frame(def.body[1]), o);
    for (int i = 0; i < J::kRows; ++i) {
      e.C[i] = o.C[i];
      e.Cd[i] = o.Cd[i];
      e.gamma[i] = o.gamma[i];
    }
    // the columns each body has: 3 (x, y, theta), 2 (a particle), 0 (the ground); spatial: 6, 3 or
    // 0; the blocks are sized once (Data), so copy entry by entry with compile-time row counts
    // (an Eigen block assignment of run-time size cost ~17 % of a spatial joint's evaluation)
    copy_block<J::kRows>(o.G0, e.G[0]);
    copy_block<J::kRows>(o.G1, e.G[1]);
  } else {
    spatial::Rows<double> o;
    J::eval(def, d.frame3(def.body[0]), d.frame3(def.body[1]), o);
    for (int i = 0; i < J::kRows; ++i) {
      e.C[i] = o.C[i];
      e.Cd[i] = o.Cd[i];
      e.gamma[i] = o.gamma[i];
    }
    copy_block<J::kRows>(o.G0, e.G[0]);
    copy_block<J::kRows>(o.G1, e.G[1]);
  }
  if constexpr (MotionOf<J>::value != 0) {
    const double L[3] = {m.law(static_cast<int>(def.par[0]), t), m.law(static_cast<int>(def.par[1]), t),
                         m.law(static_cast<int>(def.par[2]), t)};
    apply_motion(MotionOf<J>::value, L, e.C[0], e.Cd[0], e.gamma[0]);
  }
}

// Does a planar joint type hand-code its G alone (a static G(), into the bodies' blocks)?
template <class J, class = void>
struct HasG : std::false_type {};
template <class J>
struct HasG<J, std::void_t<decltype(&J::G)>> : std::true_type {};

// (frames) => the G blocks of joint j alone (the passage monitor's minor, minor.cpp; the
// reactions): a planar type's own G() where it has one, else its rows evaluated into a local and
// only G kept (the inlined C, G v and gamma are dead code); spatial ones by the G-only row builder.
// G() gives eval()'s bits only without contraction: with it the compiler may fold G()'s negations
// into fused multiply-adds that eval() rounds otherwise, and a Result's reactions must not depend
// on which pass derived them (tests/test_longruns.py), so a contracting build keeps eval().
template <class J>
static void eval_one_G(const JointDef& def, const Data& d, JointEval& e) {
  if constexpr (J::kDim == 2 && HasG<J>::value && !TWINBODY_BUILD_FP_CONTRACT) {
    J::G(def, d.frame(def.body[0]), d.frame(def.body[1]), e.G[0], e.G[1]);
  } else if constexpr (J::kDim == 2) {
    PlanarRows<double> o;
    J::eval(def, d.frame(def.body[0]), d.frame(def.body[1]), o);
    copy_block<J::kRows>(o.G0, e.G[0]);
    copy_block<J::kRows>(o.G1, e.G[1]);
  } else {
    spatial::Rows<double> o;
    J::eval_G(def, d.frame3(def.body[0]), d.frame3(def.body[1]), o);  // joints/rows.hpp, RowG
    copy_block<J::kRows>(o.G0, e.G[0]);
    copy_block<J::kRows>(o.G1, e.G[1]);
  }
}

void eval_joint_G(const Model& m, Data& d, int j) {
  const JointDef& def = m.joints[j];
  switch (def.type) {
#define TB_JOINT_EVAL_G(id, T, kw, dim) \
  case id:                               \
    eval_one_G<T>(def, d, d.joints[j]);  \
    break;
    TWINBODY_JOINT_TYPES(TB_JOINT_EVAL_G)
#undef TB_JOINT_EVAL_G
    default:
      break;
  }
}

// (t, frames) => C, G, G v, gamma of every joint (t: the motions' laws)
void eval_joints(const Model& m, Data& d, double t) {
  for (size_t j = 0; j < m.joints.size(); ++j) {
    const JointDef& def = m.joints[j];
    JointEval& e = d.joints[j];
    switch (def.type) {
#define TB_JOINT_EVAL(id, T, kw, dim) \
  case id:                             \
    eval_one<T>(m, def, d, t, e);      \
    break;
      TWINBODY_JOINT_TYPES(TB_JOINT_EVAL)
#undef TB_JOINT_EVAL
      default:
        break;
    }
  }
}

// Does a planar joint type hand-code its second-order terms (a static second())?
template <class J, class = void>
struct HasSecond : std::false_type {};
template <class J>
struct HasSecond<J, std::void_t<decltype(&J::second)>> : std::true_type {};

// Second-order blocks of a templated planar joint type by forward-mode automatic differentiation
// of its eval(): 12 fixed seeds, (x, y, theta, vx, vy, w) of body 0 then of body 1 (unused for the
// ground; a particle's theta and w are constants). The frames' c = cos(theta), s = sin(theta) are
// seeded with their derivatives (-s, c), so theta itself is not needed.
using AD12 = Eigen::AutoDiffScalar<Eigen::Matrix<double, 12, 1>>;

static PlanarFrame<AD12> seeded_frame(const BodyFrame& f, int k, bool moving, bool rigid) {
  using Der = Eigen::Matrix<double, 12, 1>;
  PlanarFrame<AD12> F;
  const int o = 6 * k;
  if (!moving) {
    F.r = PlanarFrame<AD12>::V2(AD12(f.r.x()), AD12(f.r.y()));
    F.c = AD12(f.c);
    F.s = AD12(f.s);
    F.v = PlanarFrame<AD12>::V2(AD12(f.v.x()), AD12(f.v.y()));
    F.w = AD12(f.w);
    return F;
  }
  F.r = PlanarFrame<AD12>::V2(AD12(f.r.x(), 12, o), AD12(f.r.y(), 12, o + 1));
  F.v = PlanarFrame<AD12>::V2(AD12(f.v.x(), 12, o + 3), AD12(f.v.y(), 12, o + 4));
  if (rigid) {
    F.c = AD12(f.c, Der(-f.s * Der::Unit(o + 2)));
    F.s = AD12(f.s, Der(f.c * Der::Unit(o + 2)));
    F.w = AD12(f.w, 12, o + 5);
  } else {
    F.c = AD12(1.0);
    F.s = AD12(0.0);
    F.w = AD12(0.0);
  }
  return F;
}

template <class J>
static void second_ad(const Model& m, const JointDef& def, const BodyFrame& f0, const BodyFrame& f1,
                      const double* w, const double* u0, const double* u1, JointSecond& o) {
  const BodyFrame* f[2] = {&f0, &f1};
  PlanarFrame<AD12> F[2];
  for (int k = 0; k < 2; ++k) {
    const bool moving = def.body[k] != kGround;
    F[k] = seeded_frame(*f[k], k, moving, moving && m.bodies[def.body[k]].rigid());
  }
  PlanarRows<AD12> e;
  J::eval(def, F[0], F[1], e);
  const double* u[2] = {u0, u1};
  const int rows = J::kRows;
  // G u as a function of the coordinates
  Eigen::Matrix<double, 12, 1> Gu[kMaxJointRows];
  for (int r = 0; r < rows; ++r) {
    Gu[r].setZero();
    for (int l = 0; l < 2; ++l) {
      if (!u[l]) continue;
      const auto& G = l == 0 ? e.G0 : e.G1;
      for (int c = 0; c < o.Du[l].cols(); ++c) Gu[r] += G(r, c).derivatives() * u[l][c];
    }
  }
  for (int k = 0; k < 2; ++k) {
    const int nvk = o.Du[k].cols();
    const auto& Gk = k == 0 ? e.G0 : e.G1;
    for (int l = 0; l < 2; ++l) {
      const int nql = o.Hw[k][l].cols();
      for (int c = 0; c < nvk; ++c) {
        Eigen::Matrix<double, 12, 1> h = Eigen::Matrix<double, 12, 1>::Zero();
        for (int r = 0; r < rows; ++r) h += Gk(r, c).derivatives() * w[r];
        for (int i = 0; i < nql; ++i) o.Hw[k][l](c, i) = h[6 * l + i];
      }
    }
    for (int r = 0; r < rows; ++r)
      for (int i = 0; i < nvk; ++i) {
        o.Du[k](r, i) = Gu[r][6 * k + i];
        o.Dgq[k](r, i) = e.gamma[r].derivatives()[6 * k + i];
        o.Dgv[k](r, i) = e.gamma[r].derivatives()[6 * k + 3 + i];
      }
  }
}

// planar joint types only: spatial joints get their second-order terms in dae_spatial.cpp
template <class J>
static void second_one(const Model& m, const JointDef& def, const BodyFrame& f0, const BodyFrame& f1,
                       const double* w, const double* u0, const double* u1, JointSecond& o) {
  if constexpr (J::kDim == 2) {
    if constexpr (HasSecond<J>::value)
      J::second(def, f0, f1, w, u0, u1, o);
    else
      second_ad<J>(m, def, f0, f1, w, u0, u1, o);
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
#define TB_JOINT_SECOND(id, T, kw, dim)         \
  case id:                                       \
    second_one<T>(m, def, f0, f1, w, u0, u1, o);    \
    break;
    TWINBODY_JOINT_TYPES(TB_JOINT_SECOND)
#undef TB_JOINT_SECOND
    default:
      break;
  }
}

namespace {

// out[c] += scale * sum_r G(r, c) w[r] over the rows of one body's block (nc columns: a compile-time
// count for the common bodies, the same sums in the same order); NR > 0: the row count at compile
// time too (the loops unrolled: the sums of the run-time loop, in its order)
template <int NC, int NR = 0>
inline void block_GT(const JointBlock& G, int rows, const double* w, double scale, double* o, int nc = NC) {
  const double* g = G.data();
  if constexpr (NR > 0 && NC > 0) {
    double acc[NC] = {};
    for (int r = 0; r < NR; ++r)
      for (int c = 0; c < NC; ++c) acc[c] += g[r * NC + c] * w[r];
    for (int c = 0; c < NC; ++c) o[c] += scale * acc[c];
  } else {
    for (int c = 0; c < nc; ++c) {
      double acc = 0.0;
      for (int r = 0; r < rows; ++r) acc += g[r * nc + c] * w[r];
      o[c] += scale * acc;
    }
  }
}

// out[r] += sum_c G(r, c) u[c] (likewise)
template <int NC, int NR = 0>
inline void block_G(const JointBlock& G, int rows, const double* u, double* out, int nc = NC) {
  const double* g = G.data();
  const int nr = NR > 0 ? NR : rows;
  for (int r = 0; r < nr; ++r) {
    double acc = 0.0;
    for (int c = 0; c < nc; ++c) acc += g[r * nc + c] * u[c];
    out[r] += acc;
  }
}

// block_GT / block_G of a block with NC columns, its row count (1 .. kMaxJointRows) made a
// compile-time one
template <int NC, class F>
inline void with_rows(int rows, F&& f) {
  switch (rows) {
    case 1: f(std::integral_constant<int, 1>{}); break;
    case 2: f(std::integral_constant<int, 2>{}); break;
    case 3: f(std::integral_constant<int, 3>{}); break;
    case 4: f(std::integral_constant<int, 4>{}); break;
    case 5: f(std::integral_constant<int, 5>{}); break;
    case 6: f(std::integral_constant<int, 6>{}); break;
    default: f(std::integral_constant<int, 0>{});
  }
}

}  // namespace

void add_GT(const Model& m, const Data& d, const double* w, double scale, double* out) {
  for (size_t j = 0; j < m.joints.size(); ++j) {
    const JointDef& def = m.joints[j];
    const JointEval& e = d.joints[j];
    for (int k = 0; k < 2; ++k) {
      if (def.body[k] == kGround) continue;
      double* o = out + m.bodies[def.body[k]].iv;
      const JointBlock& G = e.G[k];
      const double* wj = w + def.row;
      switch (G.cols()) {  // (RowMajor, compact: row r at G.data() + r * cols)
        case 6: with_rows<6>(def.rows, [&](auto nr) { block_GT<6, decltype(nr)::value>(G, def.rows, wj, scale, o); }); break;
        case 3: with_rows<3>(def.rows, [&](auto nr) { block_GT<3, decltype(nr)::value>(G, def.rows, wj, scale, o); }); break;
        default: block_GT<0>(G, def.rows, wj, scale, o, static_cast<int>(G.cols()));
      }
    }
  }
}

void joint_row_values(const Model& m, const Data& d, double (JointEval::*field)[kMaxJointRows], double* out) {
  for (size_t j = 0; j < m.joints.size(); ++j)
    for (int r = 0; r < m.joints[j].rows; ++r) out[m.joints[j].row + r] = (d.joints[j].*field)[r];
}

void expand_joint_values(const Model& m, const double* per_joint, double* out) {
  for (size_t j = 0; j < m.joints.size(); ++j)
    for (int r = 0; r < m.joints[j].rows; ++r) out[m.joints[j].row + r] = per_joint[j];
}

void constraint_jacobian_dense(const Model& m, Data& d, const double* q, double* G) {
  const int nv = m.nv;
  std::fill(G, G + static_cast<long>(m.nc) * nv, 0.0);
  for_each_G_entry(m, d, q, [&](int r, int c, double x) { G[r * nv + c] += x; });
}

void constraint_jacobian_coo(const Model& m, Data& d, const double* q, std::vector<int>& rows,
                             std::vector<int>& cols, std::vector<double>& vals) {
  for_each_G_entry(m, d, q, [&](int r, int c, double x) {
    if (x == 0.0) return;
    rows.push_back(r);
    cols.push_back(c);
    vals.push_back(x);
  });
}

std::vector<std::tuple<int, int, int>> joint_row_groups(const Model& m) {
  std::vector<std::tuple<int, int, int>> out;
  for (const JointDef& j : m.joints) out.emplace_back(j.rows, joint_info(j.type).point_rows, joint_info(j.type).rot_rows);
  return out;
}

void apply_G(const Model& m, const Data& d, const double* u, double* out) {
  for (size_t j = 0; j < m.joints.size(); ++j) {
    const JointDef& def = m.joints[j];
    const JointEval& e = d.joints[j];
    double* oj = out + def.row;
    for (int r = 0; r < def.rows; ++r) oj[r] = 0.0;
    for (int k = 0; k < 2; ++k) {
      if (def.body[k] == kGround) continue;
      const double* uk = u + m.bodies[def.body[k]].iv;
      const JointBlock& G = e.G[k];
      switch (G.cols()) {
        case 6: with_rows<6>(def.rows, [&](auto nr) { block_G<6, decltype(nr)::value>(G, def.rows, uk, oj); }); break;
        case 3: with_rows<3>(def.rows, [&](auto nr) { block_G<3, decltype(nr)::value>(G, def.rows, uk, oj); }); break;
        default: block_G<0>(G, def.rows, uk, oj, static_cast<int>(G.cols()));
      }
    }
  }
}

}  // namespace twinbody
