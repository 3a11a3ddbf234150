// Spatial rigid-body kinematics, templated on the scalar (double; dual numbers in the FE path's
// set-up), and the derivatives in the Euler parameters that the IDA Jacobian is written with.
//
// Coordinates of a spatial body: q = (r_W (3), e (4)), e = (e0, e1, e2, e3) a unit quaternion with
// scalar part e0; velocities v = (rdot_W (3), w_B (3)), the angular velocity in the BODY frame.
//   R(e)    = (e0^2 - eps.eps) I + 2 eps eps^T + 2 e0 [eps]x           (body to world)
//   edot    = 1/2 L(e)^T w_B,   w_B = 2 L(e) edot,   L(e) = [-e1  e0  e3 -e2; -e2 -e3  e0  e1; -e3  e2 -e1  e0]
// Body point p_W = r + R s_B:   dp = dr - R [s]x dpi,   pdot = rdot + R (w x s),
//   Gdot v = R (w x (w x s))  (what gamma = -Gdot v collects)
// Body vector u_W = R u_B: the same without dr.
// Derivatives in e (exact for any e: R(e) above is the quadratic form, |e|^2 times a rotation):
//   d(R c)/de   = 2 [e0 c + eps x c | (eps.c) I + eps c^T - c eps^T - e0 [c]x]        (c fixed, 3 x 4)
//   d(R^T c)/de = 2 [e0 c - eps x c | (eps.c) I + eps c^T - c eps^T + e0 [c]x]
//   d(L(e)^T h)/de = [0 -h^T; h -[h]x]  (L is linear in e)
#pragma once
#include <Eigen/Dense>

namespace twinbody::spatial {

template <class T>
using V3 = Eigen::Matrix<T, 3, 1>;
template <class T>
using M3 = Eigen::Matrix<T, 3, 3>;
template <class T>
using Q4 = Eigen::Matrix<T, 4, 1>;

template <class T>
M3<T> skew(const V3<T>& a) {
  M3<T> S;
  S << T(0), -a.z(), a.y(), a.z(), T(0), -a.x(), -a.y(), a.x(), T(0);
  return S;
}

template <class T>
M3<T> rotation(const Q4<T>& e) {
  const V3<T> eps = e.template tail<3>();
  M3<T> R = (e[0] * e[0] - eps.dot(eps)) * M3<T>::Identity() + T(2) * eps * eps.transpose() + T(2) * e[0] * skew(eps);
  return R;
}

template <class T>
Eigen::Matrix<T, 3, 4> Lmat(const Q4<T>& e) {
  Eigen::Matrix<T, 3, 4> L;
  L << -e[1], e[0], e[3], -e[2], -e[2], -e[3], e[0], e[1], -e[3], e[2], -e[1], e[0];
  return L;
}

using M34 = Eigen::Matrix<double, 3, 4>;

// d(R(e) c)/de (transposed = false) or d(R(e)^T c)/de (transposed = true) for a fixed vector c
inline M34 dR(const Eigen::Vector4d& e, const Eigen::Vector3d& c, bool transposed = false) {
  const double e0 = transposed ? -e[0] : e[0];
  const Eigen::Vector3d eps = e.tail<3>();
  const double ec = eps.dot(c);
  M34 D;
  D.col(0) = 2.0 * (e[0] * c + (transposed ? c.cross(eps) : eps.cross(c)));
  for (int j = 0; j < 3; ++j)
    for (int i = 0; i < 3; ++i) D(i, 1 + j) = 2.0 * ((i == j ? ec : 0.0) + eps[i] * c[j] - c[i] * eps[j]);
  // - e0 [c]x
  D(0, 2) += 2.0 * e0 * c[2], D(0, 3) -= 2.0 * e0 * c[1];
  D(1, 1) -= 2.0 * e0 * c[2], D(1, 3) += 2.0 * e0 * c[0];
  D(2, 1) += 2.0 * e0 * c[1], D(2, 2) -= 2.0 * e0 * c[0];
  return D;
}

// d(L(e)^T h)/de (4 x 4)
inline Eigen::Matrix4d dLT(const Eigen::Vector3d& h) {
  Eigen::Matrix4d D;
  D << 0.0, -h[0], -h[1], -h[2], h[0], 0.0, h[2], -h[1], h[1], -h[2], 0.0, h[0], h[2], h[1], -h[0], 0.0;
  return D;
}

// Kinematic state of one spatial body (ground: identity at rest).
template <class T>
struct Frame {
  V3<T> r = V3<T>::Zero();
  M3<T> R = M3<T>::Identity();
  V3<T> v = V3<T>::Zero();  // world
  V3<T> w = V3<T>::Zero();  // body frame
};

template <class T>
Frame<T> make_frame(const T* q, const T* v) {
  Frame<T> f;
  f.r = V3<T>(q[0], q[1], q[2]);
  f.R = rotation(Q4<T>(q[3], q[4], q[5], q[6]));
  if (v) {
    f.v = V3<T>(v[0], v[1], v[2]);
    f.w = V3<T>(v[3], v[4], v[5]);
  }
  return f;
}

// A world vector attached to a body (a point x = r + R s or a direction x = R s) with its rate
// and the velocity-product term Gdot v. Its velocity Jacobian dx/d(rdot, w_B) = [delta I | -R [s]x]
// is applied, not stored: g^T dx/d(rdot, w_B) = [delta g^T | (s x R^T g)^T] (add_gradient; 15
// multiplications where building the 3 x 6 block and multiplying by it took 45).
template <class T>
struct Attached {
  V3<T> x;         // world value
  V3<T> xd;        // rate
  V3<T> Jdv;       // Gdot v
  V3<T> s;         // the body-frame vector
  const M3<T>* R;  // the body's rotation (its Frame outlives the row evaluation)
  bool point;
};

// R [s, w x s, w x (w x s)] of a body-frame vector s: its world direction, rate and velocity
// product, in one 3 x 3 product (each column R times it, as three products with R would give;
// fewer instructions for vector() below, not for point(), measured)
template <class T>
M3<T> rotated_rates(const Frame<T>& f, const V3<T>& sB) {
  M3<T> X;
  X.col(0) = sB;
  X.col(1) = f.w.cross(sB);
  X.col(2) = f.w.cross(V3<T>(X.col(1)));
  return (f.R * X).eval();
}

template <class T>
Attached<T> point(const Frame<T>& f, const V3<T>& sB) {
  Attached<T> a;
  a.x = f.r + f.R * sB;
  const V3<T> wxs = f.w.cross(sB);
  a.xd = f.v + f.R * wxs;
  a.Jdv = f.R * f.w.cross(wxs);
  a.s = sB;
  a.R = &f.R;
  a.point = true;
  return a;
}

template <class T>
Attached<T> vector(const Frame<T>& f, const V3<T>& uB) {
  Attached<T> a;
  const M3<T> Y = rotated_rates(f, uB);
  a.x = Y.col(0);
  a.xd = Y.col(1);
  a.Jdv = Y.col(2);
  a.s = uB;
  a.R = &f.R;
  a.point = false;
  return a;
}

// the rate of a body point, r' + R (w x s) (what the power of a force at it needs)
template <class T>
V3<T> point_rate(const Frame<T>& f, const V3<T>& sB) {
  return f.v + f.R * f.w.cross(sB);
}

// G += g^T dx/d(rdot, w_B) for a world gradient g of the attached vector a (G: a 1 x 6 row, or a
// row of a Rows' block)
template <class T, class GRow>
void add_gradient(const Attached<T>& a, const V3<T>& g, GRow&& G) {
  if (a.point) G.template head<3>() += g.transpose();
  G.template tail<3>() += a.s.cross(V3<T>(a.R->transpose() * g)).transpose();
}

// the same for g = sign e_i (the component rows): R^T g is sign R's row i (the products with g's
// zeros added nothing)
template <class T, class GRow>
void add_unit_gradient(const Attached<T>& a, int i, double sign, GRow&& G) {
  if (a.point) G(i) += T(sign);
  G.template tail<3>() += a.s.cross(V3<T>(T(sign) * a.R->row(i).transpose())).transpose();
}

// One scalar constraint row and its derivatives with respect to the two bodies' velocities.
template <class T>
struct Row {
  T C, Cd, gamma;
  Eigen::Matrix<T, 1, 6> G0, G1;
};

// C = a . b with a attached to body 0 and b to body 1 (or a difference of attached vectors)
// Cd = ad . b + a . bd;  gamma = -(b . Gdot_a v + a . Gdot_b v + 2 ad . bd); written into (C, Cd,
// gamma, G0, G1): a Row's or a Rows' row (dot_into)
template <class T, class GRow>
void dot_into(const Attached<T>& a, int body_a, const Attached<T>& b, int body_b, T& C, T& Cd, T& gamma, GRow&& G0,
              GRow&& G1) {
  C = a.x.dot(b.x);
  Cd = a.xd.dot(b.x) + a.x.dot(b.xd);
  gamma = -(b.x.dot(a.Jdv) + a.x.dot(b.Jdv) + T(2) * a.xd.dot(b.xd));
  G0.setZero();
  G1.setZero();
  add_gradient(a, b.x, body_a == 0 ? G0 : G1);
  add_gradient(b, a.x, body_b == 0 ? G0 : G1);
}

template <class T>
Row<T> dot(const Attached<T>& a, int body_a, const Attached<T>& b, int body_b) {
  Row<T> r;
  dot_into(a, body_a, b, body_b, r.C, r.Cd, r.gamma, r.G0, r.G1);
  return r;
}

// Difference of two attached vectors d = x1 - x0 (x0 on body 0, x1 on body 1), as an attached
// quantity whose velocity Jacobian is the two vectors' (dd/dv0 = -dx0/dv0, dd/dv1 = dx1/dv1).
template <class T>
struct Diff {
  V3<T> x, xd, Jdv;
  Attached<T> x1, x0;
  // G0 += -g^T dx0/dv0, G1 += g^T dx1/dv1
  template <class GRow>
  void add_gradient(const V3<T>& g, GRow&& G0, GRow&& G1) const {
    spatial::add_gradient(x0, V3<T>(-g), G0);
    spatial::add_gradient(x1, g, G1);
  }
};

template <class T>
Diff<T> diff(const Attached<T>& x1, const Attached<T>& x0) {
  Diff<T> d;
  d.x = x1.x - x0.x;
  d.xd = x1.xd - x0.xd;
  d.Jdv = x1.Jdv - x0.Jdv;
  d.x1 = x1;
  d.x0 = x0;
  return d;
}

// C = a . d with a attached to body 0 and d a difference (body 1 minus body 0)
template <class T, class GRow>
void dot_into(const Attached<T>& a, const Diff<T>& d, T& C, T& Cd, T& gamma, GRow&& G0, GRow&& G1) {
  C = a.x.dot(d.x);
  Cd = a.xd.dot(d.x) + a.x.dot(d.xd);
  gamma = -(d.x.dot(a.Jdv) + a.x.dot(d.Jdv) + T(2) * a.xd.dot(d.xd));
  G0.setZero();
  G1.setZero();
  add_gradient(a, d.x, G0);
  d.add_gradient(a.x, G0, G1);
}

// the i-th component of a difference: C = d_i
template <class T, class GRow>
void component_into(const Diff<T>& d, int i, T& C, T& Cd, T& gamma, GRow&& G0, GRow&& G1) {
  C = d.x[i];
  Cd = d.xd[i];
  gamma = -d.Jdv[i];
  G0.setZero();
  G1.setZero();
  add_unit_gradient(d.x0, i, -1.0, G0);
  add_unit_gradient(d.x1, i, 1.0, G1);
}

}  // namespace twinbody::spatial

namespace twinbody::spatial {

// The rows one spatial joint writes (at most 6), with Jacobian blocks per body.
template <class T>
struct Rows {
  T C[6], Cd[6], gamma[6];
  Eigen::Matrix<T, 6, 6, Eigen::RowMajor> G0, G1;  // row-major: set() writes a row, eval_joints copies rows
  void set(int i, const Row<T>& r) {
    C[i] = r.C;
    Cd[i] = r.Cd;
    gamma[i] = r.gamma;
    G0.row(i) = r.G0;
    G1.row(i) = r.G1;
  }
};

}  // namespace twinbody::spatial
