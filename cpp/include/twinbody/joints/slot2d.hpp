// Planar pin-in-slot (point-on-line) joint: point s1 of body 1 stays on the line through point s0
// of body 0 with direction u0 (the slot, a unit vector in body 0's frame, joint axis); the two
// bodies turn freely against each other and the pin slides freely along the slot. One row, the
// prismatic joint's first (prismatic2d.hpp's PlanarSlide: u = R0 u0, n = J u, d = p1 - p0):
//
//   C     = n . d                                   perpendicular offset (m)
//   G     body 0 (-n, -u . d - n . Q0), body 1 (n, n . Q1)
//   gamma = w0^2 (n . d) + 2 w0 (u . d') - n . (P0 w0^2 - P1 w1^2)
//
// Its reaction is a force along n (no moment). Joint coordinates: the translation u . d along the
// slot (slot 0) and the relative rotation theta1 - theta0 (slot 1), outputs.cpp's planar ones.
#pragma once
#include "prismatic2d.hpp"

namespace twinbody::joints {

struct Slot2D {
  static constexpr int kRows = 1, kDim = 2;
  static constexpr int kPointRows = 0;
  static constexpr Meta kMeta{"", "axis axis1", {"translation", "rotation"}, {0, 1}, "", false};

  template <class T>
  static void eval(const JointDef& j, const PlanarFrame<T>& f0, const PlanarFrame<T>& f1, PlanarRows<T>& e) {
    const PlanarSlide<T> g(j, f0, f1);
    e.C[0] = g.n.dot(g.d);
    e.G0(0, 0) = -g.n.x();
    e.G0(0, 1) = -g.n.y();
    e.G0(0, 2) = -g.u.dot(g.d) - g.n.dot(g.Q0);
    e.G1(0, 0) = g.n.x();
    e.G1(0, 1) = g.n.y();
    e.G1(0, 2) = g.n.dot(g.Q1);
    e.Cd[0] = -g.n.dot(f0.v) + e.G0(0, 2) * f0.w + g.n.dot(f1.v) + e.G1(0, 2) * f1.w;
    e.gamma[0] = f0.w * f0.w * e.C[0] + T(2) * f0.w * g.u.dot(g.dd) - g.n.dot(g.jdv);
  }
};

}  // namespace twinbody::joints
