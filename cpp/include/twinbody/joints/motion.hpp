// Motion drives: one rheonomic constraint row that prescribes a joint coordinate in time,
//
//   C(q, t) = c(q) - L(t)        (rotations: wrapped to (-pi, pi], so an angle law may grow without bound)
//   C_t = -L'(t),  C_tt = -L''(t)   =>   G v - L' = 0,   G a = gamma + L''
//
// where c is the coordinate outputs.cpp reports for the driven joint (translation along its axis,
// rotation about it) and L, L', L'' are three time laws compiled by timelaw.py (L' and L'' by
// differentiating L's expression tree): JointDef.par[0..2] hold their indices, s/u/n/m1 are the
// driven joint's. The types below give c's row (C, G, G v, gamma = -Gdot v) like any joint, so the
// residual, the Jacobian (L does not depend on q or v) and the FE penalty rows treat a motion as
// a one-row joint; eval_joints() then applies L (apply_motion). The multiplier is the drive's
// generalized force: the motion exerts -lambda (force along, or torque about, the axis) on body
// 1, +lambda on body 0, with power -lambda (G v).
//
//   planar rotation      c = theta1 - theta0 = atan2(c0 s1 - s0 c1, c0 c1 + s0 s1);  G = (0, 0, -+1), gamma = 0
//   planar translation   c = u . d, u = R0 u0, n = J u:  G0 = (-u, n . d - u . Q0), G1 = (u, u . Q1),
//                        gamma = w0^2 c - 2 w0 (n . d') - u . (P0 w0^2 - P1 w1^2)
//   spatial translation  c = (R0 u0) . (p1 - p0)                                  a dot row of rows.hpp
//   spatial rotation     c = atan2(y, x), y = (R0 (u0 x n0)) . (R1 n1), x = (R0 n0) . (R1 n1)  an angle row
//   spatial rotation2    the universal joint's second Cardan angle (below)                   an angle row
// (the spatial types are written over the row builder: the residual, the FE set-up and the IDA
// Jacobian's hand-coded derivatives come with it; dae_spatial.cpp adds the work row's lambda (G v)).
#pragma once
#include <cmath>

#include "meta.hpp"
#include "prismatic2d.hpp"
#include "rows.hpp"

namespace twinbody::joints {

struct MotionRotation2D {
  static constexpr int kRows = 1, kDim = 2, kPointRows = 0, kRotRows = 1;
  static constexpr int kMotion = 2;  // 1 translation, 2 rotation
  template <class T>
  static void eval(const JointDef&, const PlanarFrame<T>& f0, const PlanarFrame<T>& f1, PlanarRows<T>& e) {
    const T sr = f0.c * f1.s - f0.s * f1.c, cr = f0.c * f1.c + f0.s * f1.s;
    e.C[0] = atan2_first<T>(sr, cr);
    e.Cd[0] = f1.w - f0.w;
    e.gamma[0] = T(0);
    e.G0.row(0) << T(0), T(0), T(-1);
    e.G1.row(0) << T(0), T(0), T(1);
  }
};

struct MotionTranslation2D {
  static constexpr int kRows = 1, kDim = 2, kPointRows = 0;
  static constexpr int kMotion = 1;
  template <class T>
  static void eval(const JointDef& j, const PlanarFrame<T>& f0, const PlanarFrame<T>& f1, PlanarRows<T>& e) {
    const PlanarSlide<T> g(j, f0, f1);
    e.C[0] = g.u.dot(g.d);
    e.G0(0, 0) = -g.u.x();
    e.G0(0, 1) = -g.u.y();
    e.G0(0, 2) = g.n.dot(g.d) - g.u.dot(g.Q0);
    e.G1(0, 0) = g.u.x();
    e.G1(0, 1) = g.u.y();
    e.G1(0, 2) = g.u.dot(g.Q1);
    e.Cd[0] = g.u.dot(g.dd) + f0.w * g.n.dot(g.d);
    e.gamma[0] = f0.w * f0.w * e.C[0] - T(2) * f0.w * g.n.dot(g.dd) - g.u.dot(g.jdv);
  }
};

struct MotionTranslation3D : SpatialJoint<MotionTranslation3D> {
  static constexpr int kRows = 1, kPointRows = 0;
  static constexpr int kMotion = 1;
  template <class B>
  static void rows(const JointDef& j, B& b) {
    b.dot(0, b.vector(0, j.u[0]), b.diff(b.point(1, j.s[1]), b.point(0, j.s[0])));
  }
};

struct MotionRotation3D : SpatialJoint<MotionRotation3D> {
  static constexpr int kRows = 1, kPointRows = 0, kRotRows = 1;
  static constexpr int kMotion = 2;
  template <class B>
  static void rows(const JointDef& j, B& b) {
    const auto n1 = b.vector(1, j.n[1]);
    b.angle(0, b.vector(0, j.u[0].cross(j.n[0])), n1, b.vector(0, j.n[0]), n1);
  }
};

// the universal joint's second Cardan angle (universal.hpp, "rotation2": body 1 about b = R1 n1
// against the cross): c = atan2(y, x), y = a . (R1 (u1 x n1)) = b . (a x e), x = a . e, a = R0 u0,
// e = R1 u1                                                                      an angle row
struct MotionRotation2_3D : SpatialJoint<MotionRotation2_3D> {
  static constexpr int kRows = 1, kPointRows = 0, kRotRows = 1;
  static constexpr int kMotion = 2;
  template <class B>
  static void rows(const JointDef& j, B& b) {
    const auto a = b.vector(0, j.u[0]);
    b.angle(0, a, b.vector(1, j.u[1].cross(j.n[1])), a, b.vector(1, j.u[1]));
  }
};

// the time law's part of a motion row (see the top): C -= L (wrapped for rotations), G v -= L',
// gamma += L''; L, L', L'' the values of the laws par[0..2] at t
inline void apply_motion(int kind, const double L[3], double& C, double& Cd, double& gamma) {
  constexpr double kTwoPi = 6.283185307179586476925286766559;
  C = kind == 2 ? std::remainder(C - L[0], kTwoPi) : C - L[0];
  Cd -= L[1];
  gamma += L[2];
}

}  // namespace twinbody::joints
