// Spatial joints, built from the attached-vector primitives of spatial.hpp. Each joint is the
// first body (0) and the second body (1) with a point s_k and an axis u_k in each body frame, and
// reference vectors n_k perpendicular to u_k (n_0 and n_1 coincide in the world when the joint
// angle is zero), and m_1: the body-1 vector that coincides with R0 (u0 x n0) at t0 (rotation locks).
// With a0 = R0 n0, b0 = R0 (u0 x n0), u1w = R1 u1, m1w = R1 m1, d = p1 - p0:
//
//   spherical    d = 0                                               3 rows
//   revolute     d = 0,  a0 . u1w = 0,  b0 . u1w = 0                 5 rows
//   cylindrical  a0 . d = 0, b0 . d = 0, a0 . u1w = 0, b0 . u1w = 0  4 rows
//   prismatic    cylindrical + a0 . m1w = 0                          5 rows
//   fixed        d = 0, a0 . u1w = 0, b0 . u1w = 0, a0 . m1w = 0     6 rows
//
// The rows are lengths (m) first, then kRotRows dimensionless perpendicularity rows (a . u), which
// the FE path gives their own penalty stiffness (N m per rad).
//
// Joint coordinates (outputs, actuators): translation (R0 u0) . d, rotation
// atan2(u . (a0 x R1 n1), a0 . R1 n1) about u = R0 u0.
#pragma once
#include "../data.hpp"
#include "../spatial.hpp"

namespace twinbody::joints {

namespace sp = twinbody::spatial;

template <class T>
struct SpatialJointGeometry {
  sp::Attached<T> p0, p1, a0, b0, u1;
  sp::Diff<T> d;
  SpatialJointGeometry(const JointDef& j, const sp::Frame<T>& f0, const sp::Frame<T>& f1)
      : p0(sp::point(f0, sp::V3<T>(j.s[0].cast<T>()))),
        p1(sp::point(f1, sp::V3<T>(j.s[1].cast<T>()))),
        a0(sp::vector(f0, sp::V3<T>(j.n[0].cast<T>()))),
        b0(sp::vector(f0, sp::V3<T>(j.u[0].cross(j.n[0]).cast<T>()))),
        u1(sp::vector(f1, sp::V3<T>(j.u[1].cast<T>()))),
        d(sp::diff(p1, p0)) {}
  sp::Attached<T> m1(const JointDef& j, const sp::Frame<T>& f1) const { return sp::vector(f1, sp::V3<T>(j.m1.cast<T>())); }
};

struct Spherical {
  static constexpr int kPointRows = 3;
  static constexpr int kRows = 3, kDim = 3;
  template <class T>
  static void eval(const JointDef& j, const sp::Frame<T>& f0, const sp::Frame<T>& f1, sp::Rows<T>& o) {
    const auto d = sp::diff(sp::point(f1, sp::V3<T>(j.s[1].cast<T>())), sp::point(f0, sp::V3<T>(j.s[0].cast<T>())));
    for (int i = 0; i < 3; ++i) o.set(i, sp::component(d, i));
  }
};

struct Revolute3D {
  static constexpr int kPointRows = 3;
  static constexpr int kRows = 5, kDim = 3;
  static constexpr int kRotRows = 2;
  template <class T>
  static void eval(const JointDef& j, const sp::Frame<T>& f0, const sp::Frame<T>& f1, sp::Rows<T>& o) {
    const SpatialJointGeometry<T> g(j, f0, f1);
    for (int i = 0; i < 3; ++i) o.set(i, sp::component(g.d, i));
    o.set(3, sp::dot(g.a0, 0, g.u1, 1));
    o.set(4, sp::dot(g.b0, 0, g.u1, 1));
  }
};

struct Cylindrical {
  static constexpr int kPointRows = 0;
  static constexpr int kRows = 4, kDim = 3;
  static constexpr int kRotRows = 2;
  template <class T>
  static void eval(const JointDef& j, const sp::Frame<T>& f0, const sp::Frame<T>& f1, sp::Rows<T>& o) {
    const SpatialJointGeometry<T> g(j, f0, f1);
    o.set(0, sp::dot(g.a0, g.d));
    o.set(1, sp::dot(g.b0, g.d));
    o.set(2, sp::dot(g.a0, 0, g.u1, 1));
    o.set(3, sp::dot(g.b0, 0, g.u1, 1));
  }
};

struct Prismatic {
  static constexpr int kPointRows = 0;
  static constexpr int kRows = 5, kDim = 3;
  static constexpr int kRotRows = 3;
  template <class T>
  static void eval(const JointDef& j, const sp::Frame<T>& f0, const sp::Frame<T>& f1, sp::Rows<T>& o) {
    const SpatialJointGeometry<T> g(j, f0, f1);
    o.set(0, sp::dot(g.a0, g.d));
    o.set(1, sp::dot(g.b0, g.d));
    o.set(2, sp::dot(g.a0, 0, g.u1, 1));
    o.set(3, sp::dot(g.b0, 0, g.u1, 1));
    o.set(4, sp::dot(g.a0, 0, g.m1(j, f1), 1));
  }
};

struct Fixed {
  static constexpr int kPointRows = 3;
  static constexpr int kRows = 6, kDim = 3;
  static constexpr int kRotRows = 3;
  template <class T>
  static void eval(const JointDef& j, const sp::Frame<T>& f0, const sp::Frame<T>& f1, sp::Rows<T>& o) {
    const SpatialJointGeometry<T> g(j, f0, f1);
    for (int i = 0; i < 3; ++i) o.set(i, sp::component(g.d, i));
    o.set(3, sp::dot(g.a0, 0, g.u1, 1));
    o.set(4, sp::dot(g.b0, 0, g.u1, 1));
    o.set(5, sp::dot(g.a0, 0, g.m1(j, f1), 1));
  }
};

}  // namespace twinbody::joints
