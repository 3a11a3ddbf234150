// Planar revolute joint: point s0 on body 0 coincides with point s1 on body 1.
//
//   C     = p1 - p0,            p_k = r_k + R(theta_k) s_k        (2 rows, world frame)
//   G_k   = +-[ I2 | Q_k ],     P_k = R s_k,  Q_k = dP_k/dtheta = J P_k = (-P_k.y, P_k.x)
//   gamma = -Gdot v = P1 w1^2 - P0 w0^2
//   second order: d(G_k^T w)/dtheta_k = -+(P_k . w),  d(G u)/dtheta_k = -+P_k u_theta_k,
//                 d(gamma)/dtheta_k = +-Q_k w_k^2,     d(gamma)/dw_k = +-2 P_k w_k
//   (upper signs body 1, lower signs body 0). Multipliers: the force body 0 exerts on body 1 at the
//   joint point is -lambda. On a particle the joint point is its centre (P = 0): only the x, y
//   columns remain.
// This type keeps hand-coded second-order terms (second()): it is the hot joint of planar scenes.
// New planar types need not: a templated eval() gets them by automatic differentiation.
#pragma once
#include "../data.hpp"
#include "meta.hpp"

namespace twinbody::joints {

struct Revolute2D {
  static constexpr int kRows = 2, kDim = 2;
  // leading rows that are a point coincidence C = p1 - p0 (world): the FE path's penalty uses eq. 6 on them
  static constexpr int kPointRows = 2;
  static constexpr Meta kMeta{"", "", {nullptr, "rotation"}, {0, 1}, "torque", true};

  // (frames, v) => C, G (all three columns of each body), G v, gamma
  static void eval(const JointDef& j, const BodyFrame& f0, const BodyFrame& f1, PlanarRows<double>& e) {
    const Vec2 P0 = f0.offset(j.s[0]), P1 = f1.offset(j.s[1]);
    const Vec2 Q0(-P0.y(), P0.x()), Q1(-P1.y(), P1.x());
    const Vec2 C = f1.r + P1 - f0.r - P0;
    const Vec2 Cd = f1.v + Q1 * f1.w - f0.v - Q0 * f0.w;
    const Vec2 g = P1 * (f1.w * f1.w) - P0 * (f0.w * f0.w);
    for (int i = 0; i < 2; ++i) {
      e.C[i] = C[i];
      e.Cd[i] = Cd[i];
      e.gamma[i] = g[i];
    }
    e.G0.topRows<2>() << -1, 0, -Q0.x(), 0, -1, -Q0.y();
    e.G1.topRows<2>() << 1, 0, Q1.x(), 0, 1, Q1.y();
  }

  // (frames) => G alone, into the bodies' blocks (columns x, y, theta; a particle's x, y; the
  // ground's none): eval()'s entries (-Q0 = (P0.y, -P0.x), Q1 = (-P1.y, P1.x)), without its other
  // rows and the copy (the passage monitor evaluates the minor's G every IDA step); used in builds
  // without contraction (constraints.cpp, eval_one_G)
  static void G(const JointDef& j, const BodyFrame& f0, const BodyFrame& f1, JointBlock& G0, JointBlock& G1) {
    const Vec2 P0 = f0.offset(j.s[0]), P1 = f1.offset(j.s[1]);
    put(G0, -1.0, P0.y(), -P0.x());
    put(G1, 1.0, -P1.y(), P1.x());
  }
  static void put(JointBlock& B, double sg, double qx, double qy) {
    double* b = B.data();  // row-major, 2 rows of B.cols()
    if (B.cols() == 3) {
      b[0] = sg, b[1] = 0.0, b[2] = qx;
      b[3] = 0.0, b[4] = sg, b[5] = qy;
    } else if (B.cols() == 2) {
      b[0] = sg, b[1] = 0.0;
      b[2] = 0.0, b[3] = sg;
    }
  }

  // (frames, w, u) => second-order blocks (only the theta columns are non-zero)
  static void second(const JointDef& j, const BodyFrame& f0, const BodyFrame& f1, const double* w,
                     const double* u0, const double* u1, JointSecond& o) {
    const BodyFrame* f[2] = {&f0, &f1};
    const double* u[2] = {u0, u1};
    const Vec2 wv(w[0], w[1]);
    for (int k = 0; k < 2; ++k) {
      if (o.Du[k].cols() != 3) continue;  // the ground, or a particle (its P is zero: no terms)
      const double sg = k == 1 ? 1.0 : -1.0;
      const Vec2 P = f[k]->offset(j.s[k]);
      const Vec2 Qk(-P.y(), P.x());
      const double wk = f[k]->w;
      o.Hw[k][k](2, 2) = -sg * P.dot(wv);
      o.Du[k].col(2) = -sg * P * (u[k] ? u[k][2] : 0.0);
      o.Dgq[k].col(2) = sg * Qk * (wk * wk);
      o.Dgv[k].col(2) = sg * 2.0 * P * wk;
    }
  }
};

}  // namespace twinbody::joints
