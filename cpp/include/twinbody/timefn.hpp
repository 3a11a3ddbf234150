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
// The opcode numbers live only in TWINBODY_LAW_OPS below (mirrored in timelaw.py, checked by a
// test against _core.law_opcodes()).
#pragma once
#include <vector>

namespace twinbody {

// X(name, number, arity): arity = values popped (PUSH and T pop none and push one).
#define TWINBODY_LAW_OPS(X)                                                               \
  X(PUSH, 0, 0) X(T, 1, 0) X(ADD, 2, 2) X(SUB, 3, 2) X(MUL, 4, 2) X(DIV, 5, 2) X(POW, 6, 2) \
  X(NEG, 7, 1) X(MIN, 8, 2) X(MAX, 9, 2) X(ATAN2, 10, 2) X(SIN, 11, 1) X(COS, 12, 1)       \
  X(TAN, 13, 1) X(ASIN, 14, 1) X(ACOS, 15, 1) X(ATAN, 16, 1) X(EXP, 17, 1) X(LOG, 18, 1)   \
  X(SQRT, 19, 1) X(ABS, 20, 1) X(TANH, 21, 1) X(SINH, 22, 1) X(COSH, 23, 1)

enum class Op : int {
#define TWINBODY_X(name, num, arity) name = num,
  TWINBODY_LAW_OPS(TWINBODY_X)
#undef TWINBODY_X
};

constexpr int kLawMaxStack = 32;  // deepest stack a program may use (the compiler enforces it)

struct TimeLaw {
  std::vector<double> seg_t0;  // segment start times, size nseg
  std::vector<int> seg_begin;  // size nseg+1: program slice [seg_begin[k], seg_begin[k+1]) of op/arg
  std::vector<int> op;         // opcodes (Op)
  std::vector<double> arg;     // per-op argument (constant value for PUSH, else 0)

  int segment(double t) const;  // index of the segment holding t
  double eval(double t) const;  // value at t: no allocation, no throw
  double eval_segment(int k, double t) const;  // segment k's program at t (k from segment(t) or a cursor)
};

// Arity of an opcode number, or -1 when it is not one.
int law_op_arity(int op);

// Builds a law from the compiler's arrays (timelaw.CompiledLaw.to_arrays()) after checking sizes,
// ordering, opcodes and stack use; throws std::invalid_argument with a clear message otherwise.
TimeLaw make_time_law(std::vector<double> seg_t0, std::vector<int> seg_begin, std::vector<int> op,
                      std::vector<double> arg);

}  // namespace twinbody
