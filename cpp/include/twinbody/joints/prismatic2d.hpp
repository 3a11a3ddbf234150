// Planar prismatic (translational) joint: point s1 on body 1 slides along the line through point
// s0 of body 0 with direction u0 (a unit vector in body 0's frame, joint axis), and the two bodies
// keep their relative rotation of t = 0.
//
//   u = R0 u0,  n = J u = (-u.y, u.x)  (the axis and its normal, world),  d = p1 - p0
//   m = R1 m1,  m1 the body-1 vector that coincides with n at t = 0 (model.py _axis_frames)
//   C_0   = n . d          perpendicular offset (m)                      rows: 1 length,
//   C_1   = u . m          relative rotation (about sin of its change)         1 dimensionless
//   G     from du/dtheta0 = n, dn/dtheta0 = -u, dp_k/dtheta_k = Q_k = J P_k, dm/dtheta1 = J m:
//     C_0: body 0 (-n, -u . d - n . Q0), body 1 (n, n . Q1);  C_1: body 0 (0, 0, n . m), body 1 (0, 0, u . J m)
//   gamma = -Gdot v:  C_0: w0^2 (n . d) + 2 w0 (u . d') - n . (P0 w0^2 - P1 w1^2),
//                     C_1: (w1 - w0)^2 (u . m)
// (d' = v1 + Q1 w1 - v0 - Q0 w0.) Templated on the scalar: the IDA Jacobian's second-order terms
// come from automatic differentiation (constraints.cpp). Joint coordinate (outputs, motions): the
// translation u . d along the axis (outputs.cpp).
#pragma once
#include "../data.hpp"
#include "meta.hpp"

namespace twinbody::joints {

// The geometry of a planar slide (this joint, a translation motion, the joint coordinate): the
// joint points' offsets P_k = R_k s_k and Q_k = J P_k, the axis u = R0 u0 and its normal n = J u,
// d = p1 - p0, its rate d' and the velocity-product part of d'' (P0 w0^2 - P1 w1^2)
template <class T>
struct PlanarSlide;

// The joint's translation c = u . d along the axis and its rate c' = u . d' + w0 n . d (outputs,
// state laws' q() and qd(); T a dual number for their derivatives)
template <class T>
void planar_translation(const JointDef& j, const PlanarFrame<T>& f0, const PlanarFrame<T>& f1, T& c, T& cd) {
  const PlanarSlide<T> g(j, f0, f1);
  c = g.u.dot(g.d);
  cd = g.u.dot(g.dd) + f0.w * g.n.dot(g.d);
}

template <class T>
struct PlanarSlide {
  using V2 = Eigen::Matrix<T, 2, 1>;
  V2 P0, P1, Q0, Q1, u, n, d, dd, jdv;
  PlanarSlide(const JointDef& j, const PlanarFrame<T>& f0, const PlanarFrame<T>& f1)
      : P0(f0.offset(j.s[0])), P1(f1.offset(j.s[1])), Q0(-P0.y(), P0.x()), Q1(-P1.y(), P1.x()),
        u(f0.offset(j.u[0])), n(-u.y(), u.x()), d(f1.r + P1 - f0.r - P0),
        dd(f1.v + Q1 * f1.w - f0.v - Q0 * f0.w), jdv(P0 * (f0.w * f0.w) - P1 * (f1.w * f1.w)) {}
};

// The slide's perpendicular-offset row C = n . d into row 0 of e (G, Cd, gamma as in the header
// comment): the prismatic joint's first row and the pin-in-slot joint's only one (slot2d.hpp)
template <class T>
void slide_offset_row(const PlanarSlide<T>& g, const PlanarFrame<T>& f0, const PlanarFrame<T>& f1, PlanarRows<T>& e) {
  const auto &u = g.u, &n = g.n, &d = g.d;
  e.C[0] = n.dot(d);
  e.G0(0, 0) = -n.x();
  e.G0(0, 1) = -n.y();
  e.G0(0, 2) = -u.dot(d) - n.dot(g.Q0);
  e.G1(0, 0) = n.x();
  e.G1(0, 1) = n.y();
  e.G1(0, 2) = n.dot(g.Q1);
  e.Cd[0] = -n.dot(f0.v) + e.G0(0, 2) * f0.w + n.dot(f1.v) + e.G1(0, 2) * f1.w;
  e.gamma[0] = f0.w * f0.w * e.C[0] + T(2) * f0.w * u.dot(g.dd) - n.dot(g.jdv);
}

struct Prismatic2D {
  static constexpr int kRows = 2, kDim = 2;
  static constexpr int kPointRows = 0;
  static constexpr int kRotRows = 1;
  static constexpr Meta kMeta{"", "axis axis1", {"translation", nullptr}, {0, 0}, "", false};

  template <class T>
  static void eval(const JointDef& j, const PlanarFrame<T>& f0, const PlanarFrame<T>& f1, PlanarRows<T>& e) {
    using V2 = Eigen::Matrix<T, 2, 1>;
    const PlanarSlide<T> g(j, f0, f1);
    const V2 &u = g.u, &n = g.n;
    const V2 m = f1.offset(j.m1), Jm(-m.y(), m.x());
    slide_offset_row(g, f0, f1, e);
    e.C[1] = u.dot(m);
    e.G0(1, 0) = e.G0(1, 1) = e.G1(1, 0) = e.G1(1, 1) = T(0);
    e.G0(1, 2) = n.dot(m);
    e.G1(1, 2) = u.dot(Jm);
    e.Cd[1] = e.G0(1, 2) * f0.w + e.G1(1, 2) * f1.w;
    const T wr = f1.w - f0.w;
    e.gamma[1] = wr * wr * e.C[1];
  }
};

}  // namespace twinbody::joints
