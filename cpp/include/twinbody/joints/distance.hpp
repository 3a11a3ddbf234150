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
// Both types are templates on the scalar: the IDA Jacobian differentiates them automatically (the
// planar one through joint_second(), the spatial one through dae_spatial.cpp). L = 0 is singular
// (the direction u is undefined); the scene validation asks for a positive length.
#pragma once
#include "../data.hpp"
#include "../spatial.hpp"

namespace twinbody::joints {

// the distance row from the difference d of two points, its rate dd and the velocity-product part j of d''
template <class T, int D>
struct DistanceRow {
  T C, Cd, gamma;
  Eigen::Matrix<T, D, 1> u;
  DistanceRow(const Eigen::Matrix<T, D, 1>& d, const Eigen::Matrix<T, D, 1>& dd, const Eigen::Matrix<T, D, 1>& j,
              double length) {
    using std::sqrt;
    const T L = sqrt(d.squaredNorm());
    if (L > T(0)) {
      u = d / L;
    } else {
      u.setZero();
      u[0] = T(1);
    }
    C = L - T(length);
    Cd = u.dot(dd);
    const T ud = Cd;
    gamma = -(u.dot(j) + (L > T(0) ? T((dd.squaredNorm() - ud * ud) / L) : T(0)));
  }
};

struct Distance2D {
  static constexpr int kRows = 1, kDim = 2;
  static constexpr int kPointRows = 0;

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

struct Distance3D {
  static constexpr int kRows = 1, kDim = 3;
  static constexpr int kPointRows = 0;

  template <class T>
  static void eval(const JointDef& j, const spatial::Frame<T>& f0, const spatial::Frame<T>& f1,
                   spatial::Rows<T>& o) {
    namespace sp = twinbody::spatial;
    const auto d = sp::diff(sp::point(f1, sp::V3<T>(j.s[1].cast<T>())), sp::point(f0, sp::V3<T>(j.s[0].cast<T>())));
    const DistanceRow<T, 3> row(d.x, d.xd, d.Jdv, j.par[0]);
    o.C[0] = row.C;
    o.Cd[0] = row.Cd;
    o.gamma[0] = row.gamma;
    o.G0.row(0) = row.u.transpose() * d.J0;
    o.G1.row(0) = row.u.transpose() * d.J1;
  }
};

}  // namespace twinbody::joints
