// Planar pin-in-slot (point-on-line) joint: point s1 of body 1 stays on the line through point s0
// of body 0 with direction u0 (the slot, a unit vector in body 0's frame, joint axis); the two
// bodies turn freely against each other and the pin slides freely along the slot. One row, the
// prismatic joint's first (prismatic2d.hpp's slide_offset_row on its PlanarSlide: u = R0 u0, n = J u, d = p1 - p0):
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
    slide_offset_row(PlanarSlide<T>(j, f0, f1), f0, f1, e);
  }
};

}  // namespace twinbody::joints
