// Spatial joints, written once over the row builder of rows.hpp. Each joint is the first body (0)
// and the second body (1) with a point s_k and an axis u_k in each body frame, and reference
// vectors n_k perpendicular to u_k (n_0 and n_1 coincide in the world when the joint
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
#include "meta.hpp"
#include "rows.hpp"

namespace twinbody::joints {

struct Spherical : SpatialJoint<Spherical> {
  static constexpr int kPointRows = 3;
  static constexpr int kRows = 3;
  static constexpr Meta kMeta{"", "", {}, {}, "", true};
  template <class B>
  static void rows(const JointDef& j, B& b) {
    const auto d = b.diff(b.point(1, j.s[1]), b.point(0, j.s[0]));
    for (int i = 0; i < 3; ++i) b.component(i, d, i);
  }
};

// the two perpendicularity rows a0 . u1w = 0, b0 . u1w = 0 (revolute, cylindrical, prismatic, fixed)
template <class B, class X>
void axis_rows(const JointDef& j, B& b, int row, const X& a0, const X& b0) {
  const auto u1 = b.vector(1, j.u[1]);
  b.dot(row, a0, u1);
  b.dot(row + 1, b0, u1);
}

// rotation lock about the axis: a0 . m1w = 0 (prismatic and fixed joints)
template <class B, class X>
void rotation_lock(const JointDef& j, B& b, int row, const X& a0) {
  b.dot(row, a0, b.vector(1, j.m1));
}

struct Revolute3D : SpatialJoint<Revolute3D> {
  static constexpr int kPointRows = 3;
  static constexpr int kRows = 5;
  static constexpr int kRotRows = 2;
  static constexpr Meta kMeta{"", "axis axis1", {"rotation", nullptr}, {1, 0}, "torque"};
  template <class B>
  static void rows(const JointDef& j, B& b) {
    Spherical::rows(j, b);
    axis_rows(j, b, 3, b.vector(0, j.n[0]), b.vector(0, j.u[0].cross(j.n[0])));
  }
};

struct Cylindrical : SpatialJoint<Cylindrical> {
  static constexpr int kPointRows = 0;
  static constexpr int kRows = 4;
  static constexpr int kRotRows = 2;
  static constexpr Meta kMeta{"", "axis axis1", {"translation", "rotation"}, {0, 1}, "force torque"};
  template <class B>
  static void rows(const JointDef& j, B& b) {
    const auto a0 = b.vector(0, j.n[0]), b0 = b.vector(0, j.u[0].cross(j.n[0]));
    const auto d = b.diff(b.point(1, j.s[1]), b.point(0, j.s[0]));
    b.dot(0, a0, d);
    b.dot(1, b0, d);
    axis_rows(j, b, 2, a0, b0);
  }
};

struct Prismatic : SpatialJoint<Prismatic> {  // cylindrical + rotation lock
  static constexpr int kPointRows = 0;
  static constexpr int kRows = 5;
  static constexpr int kRotRows = 3;
  static constexpr Meta kMeta{"", "axis axis1", {"translation", nullptr}, {0, 0}, "force"};
  template <class B>
  static void rows(const JointDef& j, B& b) {
    Cylindrical::rows(j, b);
    rotation_lock(j, b, 4, b.vector(0, j.n[0]));
  }
};

struct Fixed : SpatialJoint<Fixed> {  // revolute + rotation lock
  static constexpr int kPointRows = 3;
  static constexpr int kRows = 6;
  static constexpr int kRotRows = 3;
  static constexpr Meta kMeta{};
  template <class B>
  static void rows(const JointDef& j, B& b) {
    Revolute3D::rows(j, b);
    rotation_lock(j, b, 5, b.vector(0, j.n[0]));
  }
};

}  // namespace twinbody::joints
