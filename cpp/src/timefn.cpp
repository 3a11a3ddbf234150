// Time laws: evaluation of the compiled postfix programs and validation of their arrays.
#include "twinbody/timefn.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace twinbody {

int law_op_arity(int op) {
  switch (op) {
#define TWINBODY_X(name, num, arity) \
  case num:                          \
    return arity;
    TWINBODY_LAW_OPS(TWINBODY_X)
#undef TWINBODY_X
    default:
      return -1;
  }
}

int TimeLaw::segment(double t) const {
  // last k with seg_t0[k] <= t; before the first start, the first segment
  const auto it = std::upper_bound(seg_t0.begin(), seg_t0.end(), t);
  return it == seg_t0.begin() ? 0 : static_cast<int>(it - seg_t0.begin()) - 1;
}

double TimeLaw::eval(double t) const { return eval_segment(segment(t), t); }

double TimeLaw::eval_segment(int k, double t) const {
  if (seg_begin[k + 1] - seg_begin[k] == 1 && op[seg_begin[k]] == static_cast<int>(Op::PUSH))
    return arg[seg_begin[k]];  // a constant segment
  double s[kLawMaxStack];
  int n = 0;  // number of values on the stack
  const int end = seg_begin[k + 1];
  for (int i = seg_begin[k]; i < end; ++i) {
    switch (static_cast<Op>(op[i])) {
      case Op::PUSH: s[n++] = arg[i]; break;
      case Op::T: s[n++] = t; break;
      case Op::ADD: --n; s[n - 1] = s[n - 1] + s[n]; break;
      case Op::SUB: --n; s[n - 1] = s[n - 1] - s[n]; break;
      case Op::MUL: --n; s[n - 1] = s[n - 1] * s[n]; break;
      case Op::DIV: --n; s[n - 1] = s[n - 1] / s[n]; break;
      case Op::POW: --n; s[n - 1] = std::pow(s[n - 1], s[n]); break;
      case Op::MIN: {
        --n;
        const double a = s[n - 1], b = s[n];
        s[n - 1] = (std::isnan(a) || std::isnan(b)) ? a + b : (b < a ? b : a);
        break;
      }
      case Op::MAX: {
        --n;
        const double a = s[n - 1], b = s[n];
        s[n - 1] = (std::isnan(a) || std::isnan(b)) ? a + b : (b > a ? b : a);
        break;
      }
      case Op::ATAN2: --n; s[n - 1] = std::atan2(s[n - 1], s[n]); break;
      case Op::NEG: s[n - 1] = -s[n - 1]; break;
      case Op::SIN: s[n - 1] = std::sin(s[n - 1]); break;
      case Op::COS: s[n - 1] = std::cos(s[n - 1]); break;
      case Op::TAN: s[n - 1] = std::tan(s[n - 1]); break;
      case Op::ASIN: s[n - 1] = std::asin(s[n - 1]); break;
      case Op::ACOS: s[n - 1] = std::acos(s[n - 1]); break;
      case Op::ATAN: s[n - 1] = std::atan(s[n - 1]); break;
      case Op::EXP: s[n - 1] = std::exp(s[n - 1]); break;
      case Op::LOG: s[n - 1] = std::log(s[n - 1]); break;
      case Op::SQRT: s[n - 1] = std::sqrt(s[n - 1]); break;
      case Op::ABS: s[n - 1] = std::fabs(s[n - 1]); break;
      case Op::TANH: s[n - 1] = std::tanh(s[n - 1]); break;
      case Op::SINH: s[n - 1] = std::sinh(s[n - 1]); break;
      case Op::COSH: s[n - 1] = std::cosh(s[n - 1]); break;
    }
  }
  return s[0];
}

TimeLaw make_time_law(std::vector<double> seg_t0, std::vector<int> seg_begin, std::vector<int> op,
                      std::vector<double> arg) {
  auto fail = [](const std::string& msg) { throw std::invalid_argument("time law: " + msg); };
  const std::size_t nseg = seg_t0.size();
  if (nseg == 0) fail("seg_t0 is empty (a law needs at least one segment)");
  if (seg_begin.size() != nseg + 1)
    fail("seg_begin has " + std::to_string(seg_begin.size()) + " entries, expected nseg+1 = " +
         std::to_string(nseg + 1));
  if (arg.size() != op.size())
    fail("arg has " + std::to_string(arg.size()) + " entries but op has " +
         std::to_string(op.size()) + " (one argument per opcode)");
  if (seg_begin.front() != 0) fail("seg_begin[0] must be 0");
  if (seg_begin.back() != static_cast<int>(op.size()))
    fail("seg_begin[nseg] = " + std::to_string(seg_begin.back()) + " must equal op.size() = " +
         std::to_string(op.size()));
  for (std::size_t k = 0; k < nseg; ++k) {
    const std::string seg = "segment " + std::to_string(k);
    if (std::isnan(seg_t0[k]) || seg_t0[k] == HUGE_VAL || (k > 0 && !std::isfinite(seg_t0[k])))
      fail(seg + ": start time is not finite (only seg_t0[0] may be -inf)");
    if (k > 0 && !(seg_t0[k] > seg_t0[k - 1])) fail(seg + ": seg_t0 is not strictly increasing");
    if (seg_begin[k + 1] <= seg_begin[k]) fail(seg + ": empty program (seg_begin not increasing)");
    int depth = 0;
    for (int i = seg_begin[k]; i < seg_begin[k + 1]; ++i) {
      const int a = law_op_arity(op[i]);
      if (a < 0) fail(seg + ": unknown opcode " + std::to_string(op[i]) + " at " + std::to_string(i));
      if (depth < std::max(a, 0) || (a == 0 && depth >= kLawMaxStack))
        fail(seg + ": stack " + (a == 0 ? "overflow (more than " + std::to_string(kLawMaxStack) +
                                              " values)"
                                        : std::string("underflow")) +
             " at op " + std::to_string(i));
      depth += (a == 0) ? 1 : 1 - a;
    }
    if (depth != 1)
      fail(seg + ": program leaves " + std::to_string(depth) + " values on the stack, expected 1");
  }
  return TimeLaw{std::move(seg_t0), std::move(seg_begin), std::move(op), std::move(arg)};
}

}  // namespace twinbody
