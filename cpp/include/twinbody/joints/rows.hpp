// What joint types are written with: the distance row (both dimensions) and, for spatial types,
// a row builder.
//
// A spatial joint type derives from SpatialJoint<Type> and writes its rows once, as a template
// over a builder B:
//
//   template <class B> static void rows(const JointDef& j, B& b);
//
// using only  b.point(k, s), b.vector(k, u)   a point / a direction fixed in body k (0 or 1);
//             b.diff(x1, x0)                   x1 - x0 (x1 on body 1, x0 on body 0);
//             b.component(row, d, i)           C = d_i;
//             b.dot(row, x, y)                 C = x . y (x on body 0, y on body 1 or a difference);
//             b.distance(row, d, length)       C = |d| - length;
//             b.angle(row, y0, y1, x0, x1)     C = atan2(y0 . y1, x0 . x1) (y0, x0 directions of body 0,
//                                              y1, x1 of body 1: a rotation about an axis).
// RowValues<T> evaluates them (C, G, G v, gamma with the primitives of spatial.hpp, any scalar:
// the residual, the FE path's set-up); the IDA Jacobian's builder (dae_spatial.cpp) writes their
// hand-coded first and second derivatives. A new type composed of these primitives gets both.
#pragma once
#include <cmath>
#include <type_traits>

#include "../data.hpp"
#include "../spatial.hpp"

namespace twinbody::joints {

inline double value_of(double x) { return x; }
template <class T>
double value_of(const T& x) {
  return value_of(x.value());
}

// atan2(y, x) as a scalar with first derivatives (what a dual number of the FE set-up carries): the
// value of std::atan2, the derivative (x dy - y dx) / r^2
template <class T>
T atan2_first(const T& y, const T& x) {
  const double yv = value_of(y), xv = value_of(x), r2 = xv * xv + yv * yv;
  if constexpr (std::is_same_v<T, double>) {
    return std::atan2(yv, xv);
  } else {
    return T(std::atan2(yv, xv)) + (xv * (y - T(yv)) - yv * (x - T(xv))) * (1.0 / r2);
  }
}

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

// the values of a spatial joint's rows at two frames
template <class T>
struct RowValues {
  const spatial::Frame<T>& f0;
  const spatial::Frame<T>& f1;
  spatial::Rows<T>& o;

  spatial::Attached<T> point(int k, const Vec3& s) const {
    return spatial::point(k ? f1 : f0, spatial::V3<T>(s.cast<T>()));
  }
  spatial::Attached<T> vector(int k, const Vec3& u) const {
    return spatial::vector(k ? f1 : f0, spatial::V3<T>(u.cast<T>()));
  }
  spatial::Diff<T> diff(const spatial::Attached<T>& x1, const spatial::Attached<T>& x0) const {
    return spatial::diff(x1, x0);
  }
  // (written into o's row: no Row temporary)
  void component(int row, const spatial::Diff<T>& d, int i) {
    spatial::component_into(d, i, o.C[row], o.Cd[row], o.gamma[row], o.G0.row(row), o.G1.row(row));
  }
  void dot(int row, const spatial::Attached<T>& x, const spatial::Attached<T>& y) {
    spatial::dot_into(x, 0, y, 1, o.C[row], o.Cd[row], o.gamma[row], o.G0.row(row), o.G1.row(row));
  }
  void dot(int row, const spatial::Attached<T>& x, const spatial::Diff<T>& d) {
    spatial::dot_into(x, d, o.C[row], o.Cd[row], o.gamma[row], o.G0.row(row), o.G1.row(row));
  }
  void distance(int row, const spatial::Diff<T>& d, double length) {
    const DistanceRow<T, 3> r(d.x, d.xd, d.Jdv, length);
    o.C[row] = r.C;
    o.Cd[row] = r.Cd;
    o.gamma[row] = r.gamma;
    Eigen::Matrix<T, 1, 6> G0 = Eigen::Matrix<T, 1, 6>::Zero(), G1 = Eigen::Matrix<T, 1, 6>::Zero();
    d.add_gradient(r.u, G0, G1);
    o.G0.row(row) = G0;
    o.G1.row(row) = G1;
  }
  // C = atan2(y, x) of the dot rows y = y0 . y1, x = x0 . x1: G = (x G_y - y G_x) / r^2,
  // gamma = (x gamma_y - y gamma_x) / r^2 + 2 (x y' - y x') (x x' + y y') / r^4, r^2 = x^2 + y^2
  void angle(int row, const spatial::Attached<T>& y0, const spatial::Attached<T>& y1,
             const spatial::Attached<T>& x0, const spatial::Attached<T>& x1) {
    const spatial::Row<T> y = spatial::dot(y0, 0, y1, 1), x = spatial::dot(x0, 0, x1, 1);
    const T k = T(1) / (x.C * x.C + y.C * y.C);
    const T rate = (x.C * y.Cd - y.C * x.Cd) * k;
    spatial::Row<T> r;
    r.C = atan2_first<T>(y.C, x.C);
    r.Cd = rate;
    r.G0 = (x.C * y.G0 - y.C * x.G0) * k;
    r.G1 = (x.C * y.G1 - y.C * x.G1) * k;
    r.gamma = (x.C * y.gamma - y.C * x.gamma) * k + T(2) * rate * (x.C * x.Cd + y.C * y.Cd) * k;
    o.set(row, r);
  }
};

// G alone of a spatial joint's rows (the passage monitor's minor, eval_joint_G): the expressions
// of spatial::point, vector, diff, component, dot and of RowValues' distance and angle for G,
// without the rates and velocity products (o.C, o.Cd, o.gamma are not written). The attached
// vectors carry their body-frame vector and rotation; their velocity Jacobians are applied
// (spatial::add_gradient), not stored.
struct RowG {
  const spatial::Frame<double>& f0;
  const spatial::Frame<double>& f1;
  spatial::Rows<double>& o;
  using X = spatial::Attached<double>;  // only x, s, R, point are set
  struct D {                            // a difference x1 - x0
    Vec3 x;
    X x1, x0;
  };
  using G6 = Eigen::Matrix<double, 1, 6>;

  X point(int k, const Vec3& s) const {
    const spatial::Frame<double>& f = k ? f1 : f0;
    X a;
    a.x = f.r + f.R * s;
    a.s = s;
    a.R = &f.R;
    a.point = true;
    return a;
  }
  X vector(int k, const Vec3& u) const {
    const spatial::Frame<double>& f = k ? f1 : f0;
    X a;
    a.x = f.R * u;
    a.s = u;
    a.R = &f.R;
    a.point = false;
    return a;
  }
  D diff(const X& x1, const X& x0) const { return D{x1.x - x0.x, x1, x0}; }
  // G0 = -g^T dx0/dv0, G1 = g^T dx1/dv1 of the row g . d
  void gradient(int row, const D& d, const Vec3& g) {
    G6 G0 = G6::Zero(), G1 = G6::Zero();
    spatial::add_gradient(d.x0, Vec3(-g), G0);
    spatial::add_gradient(d.x1, g, G1);
    o.G0.row(row) = G0;
    o.G1.row(row) = G1;
  }
  void component(int row, const D& d, int i) { gradient(row, d, Vec3::Unit(i)); }
  void dot(int row, const X& a, const X& b) {  // a on body 0, b on body 1
    G6 G0 = G6::Zero(), G1 = G6::Zero();
    spatial::add_gradient(a, b.x, G0);
    spatial::add_gradient(b, a.x, G1);
    o.G0.row(row) = G0;
    o.G1.row(row) = G1;
  }
  void dot(int row, const X& a, const D& d) {
    G6 G0 = G6::Zero(), G1 = G6::Zero();
    spatial::add_gradient(a, d.x, G0);
    spatial::add_gradient(d.x0, Vec3(-a.x), G0);
    spatial::add_gradient(d.x1, a.x, G1);
    o.G0.row(row) = G0;
    o.G1.row(row) = G1;
  }
  void distance(int row, const D& d, double) {
    const double L = std::sqrt(d.x.squaredNorm());
    Vec3 u = Vec3::UnitX();
    if (L > 0.0) u = d.x / L;
    gradient(row, d, u);
  }
  void angle(int row, const X& y0, const X& y1, const X& x0, const X& x1) {
    const double y = y0.x.dot(y1.x), x = x0.x.dot(x1.x);
    const double k = 1.0 / (x * x + y * y);
    G6 yG0 = G6::Zero(), yG1 = G6::Zero(), xG0 = G6::Zero(), xG1 = G6::Zero();
    spatial::add_gradient(y0, y1.x, yG0);
    spatial::add_gradient(y1, y0.x, yG1);
    spatial::add_gradient(x0, x1.x, xG0);
    spatial::add_gradient(x1, x0.x, xG1);
    o.G0.row(row) = (x * yG0 - y * xG0) * k;
    o.G1.row(row) = (x * yG1 - y * xG1) * k;
  }
};

// eval() of a spatial joint type from its rows(); eval_G(): its G blocks alone
template <class J>
struct SpatialJoint {
  static constexpr int kDim = 3;
  template <class T>
  static void eval(const JointDef& j, const spatial::Frame<T>& f0, const spatial::Frame<T>& f1,
                   spatial::Rows<T>& o) {
    RowValues<T> b{f0, f1, o};
    J::rows(j, b);
  }
  static void eval_G(const JointDef& j, const spatial::Frame<double>& f0, const spatial::Frame<double>& f1,
                     spatial::Rows<double>& o) {
    RowG b{f0, f1, o};
    J::rows(j, b);
  }
};

}  // namespace twinbody::joints
