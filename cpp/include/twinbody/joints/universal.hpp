// Spatial universal (Cardan, Hooke) joint: point s0 of body 0 and point s1 of body 1 coincide, and
// the cross's two arms stay perpendicular: arm a (the joint axis u0, fixed in body 0) and arm b
// (the second axis n1, fixed in body 1). With a = R0 u0, b = R1 n1, d = p1 - p0:
//
//   d = 0        3 rows (m)
//   a . b = 0    1 row  (dimensionless)
//
// The scene gives axis (or axis1), arm a, and axis2, arm b, perpendicular at t = 0 (world frame):
// model.py's frames then hold u_k = the axis and n_k = axis2 in each body frame.
//
// Joint coordinates, the two Cardan angles (zero at t = 0):
//   slot 1, "rotation":  the cross about a against body 0: atan2(a . (R0 n0 x b), R0 n0 . b), rate
//                        a . (w1 - w0) (the default rotation coordinate, so a [[motion]] on it is
//                        motion.hpp's rotation row);
//   slot 0, "rotation2": body 1 about b against the cross: atan2(b . (a x e), a . e), e = R1 u1
//                        (body 1's image of a at t = 0), rate b . (w1 - w0).
// (w_k world angular velocities: the relative one is alpha' a + beta' b, a and b perpendicular.)
// A shaft pair bent by beta turns as tan(phi2) = tan(phi1) / cos(beta) (tests/test_universal.py).
#pragma once
#include <cmath>

#include "../spatial_forces.hpp"
#include "meta.hpp"
#include "rows.hpp"

namespace twinbody::joints {

struct Universal : SpatialJoint<Universal> {
  static constexpr int kPointRows = 3;
  static constexpr int kRows = 4;
  static constexpr int kRotRows = 1;
  static constexpr Meta kMeta{"axis2", "axis axis1", {"rotation", "rotation2"}, {1, 0}, "", false};
  template <class B>
  static void rows(const JointDef& j, B& b) {
    const auto d = b.diff(b.point(1, j.s[1]), b.point(0, j.s[0]));
    for (int i = 0; i < 3; ++i) b.component(i, d, i);
    b.dot(3, b.vector(0, j.u[0]), b.vector(1, j.n[1]));
  }
  template <class T>
  static void coordinates(const JointDef& j, const spatial::Frame<T>& f0, const spatial::Frame<T>& f1, T* c) {
    using std::atan2;
    spatial::joint_coordinates(j, f0, f1, c);  // slot 1 (and the default slot 0, replaced below)
    const spatial::V3<T> a = f0.R * j.u[0].cast<T>(), b = f1.R * j.n[1].cast<T>(), e = f1.R * j.u[1].cast<T>();
    c[0] = atan2(b.dot(a.cross(e)), a.dot(e));
    c[2] = b.dot(f1.R * f1.w - f0.R * f0.w);
  }
};

}  // namespace twinbody::joints
