// The FE path's run loop over a chunk of the output grid (explicit_run.cpp): advance the stepper
// to each output row's step and record the row, in C++ with the GIL released by the binding;
// Python (solvers/explicit.py) drives it chunk by chunk (Ctrl-C, streaming, progress between
// calls) and builds the Result.
#pragma once
#include <vector>

#include "explicit.hpp"

namespace twinbody {

// Where the rows go: row i of each (row-major, C-contiguous) array. tot: kTotalsWidth per row
// (work, dissipated, penalty energy, kinetic, potential, the largest joint reaction |F|); sep:
// nsep per row, the translational penalty deflection |e_t| of joints 0 .. nsep - 1 (the
// Euclidean norm of each joint's leading non-rotational rows of e, summed left to right).
constexpr int kTotalsWidth = 6;
struct ExRows {
  double *q = nullptr, *v = nullptr, *a = nullptr, *lam = nullptr, *e = nullptr, *tot = nullptr, *sep = nullptr;
  int nsep = 0;
  const int* nt = nullptr;  // each joint's leading non-rotational rows (translational_rows)
};

// Per joint of m: its rows less its type's rotational rows (ExRows::nt).
std::vector<int> translational_rows(const Model& m);

// Row i := the stepper's state now (ExplicitStepper::record, the totals, the deflections).
ExTotals record_row(ExplicitStepper& s, const ExRows& out, long i);

// For i = 0 .. k - 1: advance steps[i] steps, record row i and check it (check_output); stops at
// the first failure (that row unreported) or, after a row, once budget_s seconds of wall time
// have passed. Returns the number of rows written.
long run_rows(ExplicitStepper& s, const long long* steps, long k, const ExRows& out, double budget_s);

}  // namespace twinbody
