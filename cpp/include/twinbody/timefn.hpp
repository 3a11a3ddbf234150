// Time laws ("drive laws"): piecewise functions of time t, compiled by python/twinbody/timelaw.py.
//
// Encoding. A law is `nseg` segments. Segment k holds for seg_t0[k] <= t < seg_t0[k+1]; the first
// segment also holds for every t < seg_t0[0] (the compiler stores -inf there) and the last one
// for every t >= seg_t0[nseg-1]. seg_t0 is strictly increasing. Segment k's value is the postfix
// (RPN) program op[i], arg[i] for i in [seg_begin[k], seg_begin[k+1]) (seg_begin[0] == 0,
// seg_begin[nseg] == op.size()). PUSH pushes arg[i], T pushes t, unary ops replace the top of the
// stack, binary ops pop b then a and push a OP b (so "a b SUB" is a - b, "y x ATAN2" is
// atan2(y, x)). A program leaves exactly one value, and never holds more than kLawMaxStack
// values: the evaluator uses a fixed stack and does not allocate. make_time_law checks all this
// once; eval then trusts the arrays. Arithmetic is plain IEEE: division by zero or log of a
// negative gives inf/NaN, eval never throws. MIN/MAX propagate NaN.
//
// State laws. A law may also read the state (statelaw.py): VAR pushes x[int(arg)], slot k of the
// law's state vector, which the caller fills from vars[k], an index into the Model's probes (a
// joint coordinate or rate, a body position or velocity, an input: see ProbeKind, evaluated once
// per force evaluation into Data::probe by eval_probes()). The
// evaluator is a template on the scalar: with T = Dual<kLawMaxVars> seeded on the slots it gives
// the law's exact partial derivatives with respect to them (the MBD Jacobian, state_laws.cpp).
// A law without state (vars empty) never reads x, which may then be null.
//
// The opcode numbers live only in TWINBODY_LAW_OPS below (mirrored in expression.py, checked by a
// test against _core.law_opcodes()).
#pragma once
#include <cmath>
#include <type_traits>
#include <vector>

namespace twinbody {

// X(name, number, arity): arity = values popped (PUSH and T pop none and push one).
#define TWINBODY_LAW_OPS(X)                                                               \
  X(PUSH, 0, 0) X(T, 1, 0) X(ADD, 2, 2) X(SUB, 3, 2) X(MUL, 4, 2) X(DIV, 5, 2) X(POW, 6, 2) \
  X(NEG, 7, 1) X(MIN, 8, 2) X(MAX, 9, 2) X(ATAN2, 10, 2) X(SIN, 11, 1) X(COS, 12, 1)       \
  X(TAN, 13, 1) X(ASIN, 14, 1) X(ACOS, 15, 1) X(ATAN, 16, 1) X(EXP, 17, 1) X(LOG, 18, 1)   \
  X(SQRT, 19, 1) X(ABS, 20, 1) X(TANH, 21, 1) X(SINH, 22, 1) X(COSH, 23, 1) X(VAR, 24, 0)

enum class Op : int {
#define TWINBODY_X(name, num, arity) name = num,
  TWINBODY_LAW_OPS(TWINBODY_X)
#undef TWINBODY_X
};

constexpr int kLawMaxStack = 32;  // deepest stack a program may use (the compiler enforces it)
constexpr int kLawMaxVars = 8;    // state slots per law (statelaw.MAX_SLOTS)

// What a probe reads (statelaw.PROBE_KINDS): body coordinate q[iq + comp] (planar x, y, angle;
// spatial x, y, z) and velocity v[iv + comp]; joint coordinate comp (0 translation, 1 rotation:
// outputs.hpp's coordinates) and its rate; an input the user sets (Data::input[index], held until
// the next set: a constant to the solvers).
enum class ProbeKind : int { BodyQ = 0, BodyV = 1, JointQ = 2, JointQd = 3, Input = 4 };
struct Probe {
  ProbeKind kind = ProbeKind::BodyQ;
  int index = 0, comp = 0;
};

struct TimeLaw {
  std::vector<double> seg_t0;  // segment start times, size nseg
  std::vector<int> seg_begin;  // size nseg+1: program slice [seg_begin[k], seg_begin[k+1]) of op/arg
  std::vector<int> op;         // opcodes (Op)
  std::vector<double> arg;     // per-op argument (constant value for PUSH, VAR's slot, else 0)
  std::vector<int> vars;       // probe of each state slot (empty: a function of t alone)

  int segment(double t) const;  // index of the segment holding t
  double eval(double t, const double* x = nullptr) const;  // value at t: no allocation, no throw
  void eval(const double* t, long n, double* out) const;   // out[i] = eval(t[i]), i < n (no state)
  double eval_segment(int k, double t, const double* x = nullptr) const {  // segment k's program at t
    return eval_segment_t<double>(k, t, x);
  }
  template <class T>
  T eval_segment_t(int k, double t, const T* x) const;
  bool has_state() const { return !vars.empty(); }
  // segment k's program is one constant (PUSH)
  bool constant_segment(int k) const {
    return seg_begin[k + 1] - seg_begin[k] == 1 && op[seg_begin[k]] == static_cast<int>(Op::PUSH);
  }
};

namespace law_detail {
template <class T>
inline double val(const T& a) {
  if constexpr (std::is_same_v<T, double>) return a; else return a.v;
}
// f(a) with derivative df (T a dual number)
template <class T>
inline T lift(double f, const T& a, double df) {
  if constexpr (std::is_same_v<T, double>) return f; else return T(f, a.d * df);
}
template <class T>
inline T lift2(double f, const T& a, double dfa, const T& b, double dfb) {
  if constexpr (std::is_same_v<T, double>) return f; else return T(f, a.d * dfa + b.d * dfb);
}
template <class T>
inline bool constant(const T& a) {
  if constexpr (std::is_same_v<T, double>) return true; else return a.d.isZero(0.0);
}
}  // namespace law_detail

template <class T>
T TimeLaw::eval_segment_t(int k, double t, const T* x) const {
  using namespace law_detail;
  constexpr bool kD = std::is_same_v<T, double>;
  if (constant_segment(k)) return T(arg[seg_begin[k]]);
  T s[kLawMaxStack];
  int n = 0;  // number of values on the stack
  const int end = seg_begin[k + 1];
#define TB_UNARY(F, DF)                                     \
  {                                                        \
    if constexpr (kD) {                                    \
      s[n - 1] = F(val(s[n - 1]));                         \
    } else {                                               \
      const double a = val(s[n - 1]);                      \
      s[n - 1] = lift(F(a), s[n - 1], DF);                 \
    }                                                      \
    break;                                                 \
  }
  for (int i = seg_begin[k]; i < end; ++i) {
    switch (static_cast<Op>(op[i])) {
      case Op::PUSH: s[n++] = T(arg[i]); break;
      case Op::T: s[n++] = T(t); break;
      case Op::VAR: s[n++] = x[static_cast<int>(arg[i])]; break;
      case Op::ADD: --n; s[n - 1] = s[n - 1] + s[n]; break;
      case Op::SUB: --n; s[n - 1] = s[n - 1] - s[n]; break;
      case Op::MUL: --n; s[n - 1] = s[n - 1] * s[n]; break;
      case Op::DIV: --n; s[n - 1] = s[n - 1] / s[n]; break;
      case Op::POW: {
        --n;
        if constexpr (kD) {
          s[n - 1] = std::pow(s[n - 1], s[n]);
        } else {  // d(a^b) = b a^(b-1) da + ln(a) a^b db (the second term only when b varies)
          const double a = val(s[n - 1]), b = val(s[n]), p = std::pow(a, b);
          const double da = b == 0.0 ? 0.0 : b * std::pow(a, b - 1.0);
          s[n - 1] = constant(s[n]) ? lift(p, s[n - 1], da) : lift2(p, s[n - 1], da, s[n], std::log(a) * p);
        }
        break;
      }
      case Op::MIN: {
        --n;
        const double a = val(s[n - 1]), b = val(s[n]);
        if (std::isnan(a) || std::isnan(b)) s[n - 1] = T(a + b);
        else if (b < a) s[n - 1] = s[n];
        break;
      }
      case Op::MAX: {
        --n;
        const double a = val(s[n - 1]), b = val(s[n]);
        if (std::isnan(a) || std::isnan(b)) s[n - 1] = T(a + b);
        else if (b > a) s[n - 1] = s[n];
        break;
      }
      case Op::ATAN2: {
        --n;
        if constexpr (kD) {
          s[n - 1] = std::atan2(s[n - 1], s[n]);
        } else {  // d atan2(y, x) = (x dy - y dx) / (x^2 + y^2)
          const double y = val(s[n - 1]), xx = val(s[n]), r2 = y * y + xx * xx;
          s[n - 1] = lift2(std::atan2(y, xx), s[n - 1], r2 > 0.0 ? xx / r2 : 0.0, s[n], r2 > 0.0 ? -y / r2 : 0.0);
        }
        break;
      }
      case Op::NEG: s[n - 1] = -s[n - 1]; break;
      case Op::SIN: TB_UNARY(std::sin, std::cos(a))
      case Op::COS: TB_UNARY(std::cos, -std::sin(a))
      case Op::TAN: TB_UNARY(std::tan, 1.0 + std::tan(a) * std::tan(a))
      case Op::ASIN: TB_UNARY(std::asin, 1.0 / std::sqrt(1.0 - a * a))
      case Op::ACOS: TB_UNARY(std::acos, -1.0 / std::sqrt(1.0 - a * a))
      case Op::ATAN: TB_UNARY(std::atan, 1.0 / (1.0 + a * a))
      case Op::EXP: TB_UNARY(std::exp, std::exp(a))
      case Op::LOG: TB_UNARY(std::log, 1.0 / a)
      case Op::SQRT: TB_UNARY(std::sqrt, 0.5 / std::sqrt(a))
      case Op::ABS: TB_UNARY(std::fabs, a < 0.0 ? -1.0 : (a > 0.0 ? 1.0 : 0.0))
      case Op::TANH: TB_UNARY(std::tanh, 1.0 - std::tanh(a) * std::tanh(a))
      case Op::SINH: TB_UNARY(std::sinh, std::cosh(a))
      case Op::COSH: TB_UNARY(std::cosh, std::sinh(a))
    }
  }
#undef TB_UNARY
  return s[0];
}

// Arity of an opcode number, or -1 when it is not one.
int law_op_arity(int op);

// Builds a law from the compiler's arrays (timelaw.CompiledLaw.to_arrays()) after checking sizes,
// ordering, opcodes and stack use; throws std::invalid_argument with a clear message otherwise.
// vars: the probe of each state slot (VAR's arg must be a slot below vars.size(); nprobes bounds
// the probe indices).
TimeLaw make_time_law(std::vector<double> seg_t0, std::vector<int> seg_begin, std::vector<int> op,
                      std::vector<double> arg, std::vector<int> vars = {}, int nprobes = 0);

}  // namespace twinbody
