// Distance joint (a massless rigid rod between two points): point s0 on body 0 and point s1 on
// body 1 stay `length` (par[0]) apart.
//
//   d = p1 - p0,  L = |d|,  u = d / L
//   C     = L - length                                              (1 row)
//   G_k   = u^T dd/dv_k        (planar: +-u^T [I2 | Q_k]; spatial: +-u^T [I3 | -R [s_k]x])
//   Cd    = u . d',
//   gamma = -Gdot v = -(u . j + (|d'|^2 - (u . d')^2) / L),  j the velocity-product part of d''
//           (planar: p_k'' = a_k + Q_k alpha_k - P_k w_k^2, so j = -(P1 w1^2 - P0 w0^2);
//            spatial: j = Jdv1 - Jdv0 of spatial.hpp)
// The multiplier is the rod force, tension positive: the constraint force -G^T lambda puts
// -lambda u on body 1 and +lambda u on body 0 (the ends pulled together when lambda > 0).
// The planar type is a template on the scalar (the IDA Jacobian differentiates it automatically,
// joint_second()); the spatial one a distance row of the builder (rows.hpp: dae_spatial.cpp writes
// its derivatives by hand, including those of the 1/L in gamma). L = 0 is singular
// (the direction u is undefined); the scene validation asks for a positive length.
#pragma once
#include "meta.hpp"
#include "rows.hpp"

namespace twinbody::joints {

struct Distance2D {
  static constexpr int kRows = 1, kDim = 2;
  static constexpr int kPointRows = 0;
  static constexpr Meta kMeta{"", "length", {}, {}, "", true};

  template <class T>
  static void eval(const JointDef& j, const PlanarFrame<T>& f0, const PlanarFrame<T>& f1, PlanarRows<T>& e) {
    using V2 = Eigen::Matrix<T, 2, 1>;
    const V2 P0 = f0.offset(j.s[0]), P1 = f1.offset(j.s[1]);
    const V2 Q0(-P0.y(), P0.x()), Q1(-P1.y(), P1.x());
    const V2 d = f1.r + P1 - f0.r - P0;
    const V2 dd = f1.v + Q1 * f1.w - f0.v - Q0 * f0.w;
    const V2 jdv = P0 * (f0.w * f0.w) - P1 * (f1.w * f1.w);  // velocity-product part of d''
    const DistanceRow<T, 2> row(d, dd, jdv, j.par[0]);
    e.C[0] = row.C;
    e.Cd[0] = row.Cd;
    e.gamma[0] = row.gamma;
    e.G0(0, 0) = -row.u.x();
    e.G0(0, 1) = -row.u.y();
    e.G0(0, 2) = -row.u.dot(Q0);
    e.G1(0, 0) = row.u.x();
    e.G1(0, 1) = row.u.y();
    e.G1(0, 2) = row.u.dot(Q1);
  }
};

struct Distance3D : SpatialJoint<Distance3D> {
  static constexpr int kRows = 1;
  static constexpr int kPointRows = 0;
  static constexpr Meta kMeta = Distance2D::kMeta;
  template <class B>
  static void rows(const JointDef& j, B& b) {
    b.distance(0, b.diff(b.point(1, j.s[1]), b.point(0, j.s[0])), j.par[0]);
  }
};

}  // namespace twinbody::joints
