// Forward-mode dual numbers with N derivative directions, for the FE path's linearization of spatial
// elements (explicit_linearize.cpp). A plain value + fixed-size gradient, no expression templates: several times
// cheaper than Eigen's AutoDiffScalar for the small N (7 .. 26) used here, and never allocates.
#pragma once
#include <Eigen/Core>
#include <cmath>

namespace twinbody {

template <int N>
struct Dual {
  using Grad = Eigen::Matrix<double, N, 1>;
  double v = 0.0;
  Grad d;  // zero unless a constructor below says otherwise

  Dual() : d(Grad::Zero()) {}
  Dual(double value) : v(value), d(Grad::Zero()) {}  // NOLINT: constants convert implicitly, as for double
  Dual(double value, int /*n*/, int k) : v(value), d(Grad::Zero()) { d[k] = 1.0; }

  Dual(double value, const Grad& g) : v(value), d(g) {}
  enum NoInit { kNoInit };
  Dual(double value, NoInit) : v(value) {}  // the gradient is written by the caller

  double value() const { return v; }
  Grad& derivatives() { return d; }
  const Grad& derivatives() const { return d; }

  Dual& operator+=(const Dual& o) { v += o.v; d += o.d; return *this; }
  Dual& operator-=(const Dual& o) { v -= o.v; d -= o.d; return *this; }
  Dual& operator*=(const Dual& o) { d = d * o.v + o.d * v; v *= o.v; return *this; }
  Dual& operator/=(const Dual& o) { const double inv = 1.0 / o.v; d = (d - o.d * (v * inv)) * inv; v *= inv; return *this; }
  Dual& operator*=(double s) { v *= s; d *= s; return *this; }
};

// Every result is built in place (no temporary gradient, no zeroing first): the same arithmetic
// in the same order as the expressions they replace: the robot's Jacobian 14 % faster (GGL 486 -> 415 us,
// index-1 782 -> 658 us per call here, medians of 3 alternating processes, a loaded machine).
template <int N> inline Dual<N> operator-(const Dual<N>& a) { Dual<N> r(-a.v, Dual<N>::kNoInit); r.d = -a.d; return r; }
template <int N> inline Dual<N> operator+(const Dual<N>& a, const Dual<N>& b) { Dual<N> r(a.v + b.v, Dual<N>::kNoInit); r.d = a.d + b.d; return r; }
template <int N> inline Dual<N> operator-(const Dual<N>& a, const Dual<N>& b) { Dual<N> r(a.v - b.v, Dual<N>::kNoInit); r.d = a.d - b.d; return r; }
template <int N> inline Dual<N> operator*(const Dual<N>& a, const Dual<N>& b) { Dual<N> r(a.v * b.v, Dual<N>::kNoInit); r.d = a.d * b.v + b.d * a.v; return r; }
template <int N> inline Dual<N> operator/(const Dual<N>& a, const Dual<N>& b) {
  const double inv = 1.0 / b.v;
  Dual<N> r(a.v * inv, Dual<N>::kNoInit);
  r.d = (a.d - b.d * (a.v * inv)) * inv;
  return r;
}
template <int N> inline Dual<N> operator+(const Dual<N>& a, double b) { Dual<N> r(a.v + b, Dual<N>::kNoInit); r.d = a.d; return r; }
template <int N> inline Dual<N> operator+(double a, const Dual<N>& b) { Dual<N> r(a + b.v, Dual<N>::kNoInit); r.d = b.d; return r; }
template <int N> inline Dual<N> operator-(const Dual<N>& a, double b) { Dual<N> r(a.v - b, Dual<N>::kNoInit); r.d = a.d; return r; }
template <int N> inline Dual<N> operator-(double a, const Dual<N>& b) { Dual<N> r(a - b.v, Dual<N>::kNoInit); r.d = -b.d; return r; }
template <int N> inline Dual<N> operator*(const Dual<N>& a, double b) { Dual<N> r(a.v * b, Dual<N>::kNoInit); r.d = a.d * b; return r; }
template <int N> inline Dual<N> operator*(double a, const Dual<N>& b) { Dual<N> r(a * b.v, Dual<N>::kNoInit); r.d = b.d * a; return r; }
template <int N> inline Dual<N> operator/(const Dual<N>& a, double b) { Dual<N> r(a.v / b, Dual<N>::kNoInit); r.d = a.d / b; return r; }
template <int N> inline bool operator<(const Dual<N>& a, const Dual<N>& b) { return a.v < b.v; }
template <int N> inline bool operator>(const Dual<N>& a, const Dual<N>& b) { return a.v > b.v; }
template <int N> inline bool operator<=(const Dual<N>& a, const Dual<N>& b) { return a.v <= b.v; }
template <int N> inline bool operator>=(const Dual<N>& a, const Dual<N>& b) { return a.v >= b.v; }
template <int N> inline bool operator==(const Dual<N>& a, const Dual<N>& b) { return a.v == b.v; }
template <int N> inline bool operator!=(const Dual<N>& a, const Dual<N>& b) { return a.v != b.v; }

template <int N> inline Dual<N> sqrt(const Dual<N>& a) {
  const double s = std::sqrt(a.v);
  return Dual<N>(s, a.d * (s > 0.0 ? 0.5 / s : 0.0));
}
template <int N> inline Dual<N> abs(const Dual<N>& a) { return a.v < 0.0 ? -a : a; }
template <int N> inline Dual<N> abs2(const Dual<N>& a) { return a * a; }
template <int N> inline Dual<N> sin(const Dual<N>& a) { return Dual<N>(std::sin(a.v), a.d * std::cos(a.v)); }
template <int N> inline Dual<N> cos(const Dual<N>& a) { return Dual<N>(std::cos(a.v), a.d * -std::sin(a.v)); }
template <int N> inline Dual<N> atan2(const Dual<N>& y, const Dual<N>& x) {  // d = (x dy - y dx) / r^2
  const double r2 = y.v * y.v + x.v * x.v;
  const double iy = r2 > 0.0 ? x.v / r2 : 0.0, ix = r2 > 0.0 ? -y.v / r2 : 0.0;
  return Dual<N>(std::atan2(y.v, x.v), y.d * iy + x.d * ix);
}
template <int N> inline Dual<N> conj(const Dual<N>& a) { return a; }
template <int N> inline Dual<N> real(const Dual<N>& a) { return a; }
template <int N> inline Dual<N> imag(const Dual<N>&) { return Dual<N>(0.0); }

}  // namespace twinbody

namespace Eigen {
template <int N>
struct NumTraits<twinbody::Dual<N>> : GenericNumTraits<twinbody::Dual<N>> {
  using Real = twinbody::Dual<N>;
  using NonInteger = twinbody::Dual<N>;
  using Nested = twinbody::Dual<N>;
  using Literal = double;
  enum { IsComplex = 0, IsInteger = 0, IsSigned = 1, RequireInitialization = 1, ReadCost = 1, AddCost = N, MulCost = 2 * N };
  static inline Real epsilon() { return Real(NumTraits<double>::epsilon()); }
  static inline Real dummy_precision() { return Real(NumTraits<double>::dummy_precision()); }
  static inline Real highest() { return Real(NumTraits<double>::highest()); }
  static inline Real lowest() { return Real(NumTraits<double>::lowest()); }
  static inline int digits10() { return NumTraits<double>::digits10(); }
};
template <int N, typename BinaryOp>
struct ScalarBinaryOpTraits<twinbody::Dual<N>, double, BinaryOp> {
  using ReturnType = twinbody::Dual<N>;
};
template <int N, typename BinaryOp>
struct ScalarBinaryOpTraits<double, twinbody::Dual<N>, BinaryOp> {
  using ReturnType = twinbody::Dual<N>;
};
}  // namespace Eigen
