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

double TimeLaw::eval(double t, const double* x) const { return eval_segment(segment(t), t, x); }

void TimeLaw::eval(const double* t, long n, double* out) const {
  for (long i = 0; i < n; ++i) out[i] = eval(t[i]);
}

TimeLaw make_time_law(std::vector<double> seg_t0, std::vector<int> seg_begin, std::vector<int> op,
                      std::vector<double> arg, std::vector<int> vars, int nprobes) {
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
      if (op[i] == static_cast<int>(Op::VAR) &&
          !(arg[i] >= 0.0 && arg[i] < static_cast<double>(vars.size()) && arg[i] == std::floor(arg[i])))
        fail(seg + ": VAR slot " + std::to_string(arg[i]) + " at op " + std::to_string(i) + " is not one of the " +
             std::to_string(vars.size()) + " state slots");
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
  if (vars.size() > static_cast<std::size_t>(kLawMaxVars))
    fail(std::to_string(vars.size()) + " state slots, more than " + std::to_string(kLawMaxVars));
  for (int v : vars)  // -1, -2: a spring law's own deflection and rate (forces/spring.hpp)
    if (v < -2 || v >= nprobes) fail("state slot probe " + std::to_string(v) + " out of range");
  return TimeLaw{std::move(seg_t0), std::move(seg_begin), std::move(op), std::move(arg), std::move(vars)};
}

}  // namespace twinbody
