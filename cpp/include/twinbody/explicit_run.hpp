// The FE path's run loop over a chunk of the output grid (explicit_run.cpp): advance the stepper
// to each output row's step and record the row, in C++ with the GIL released by the binding;
// Python (solvers/explicit.py) drives it chunk by chunk (Ctrl-C, streaming, progress between
// calls) and builds the Result.
#pragma once
#include <utility>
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

// The penalty deflections' maxima over rows 0 .. n - 1 of sep (n x nj) and e (n x ne), for the
// FE accuracy check (solvers/explicit_checks.py, Deflections): ratio = sep / length, and for the
// joints with rotational rows (rot[a], their rows in e first[a] .. first[a] + count[a] - 1) the
// larger of it and their rotational deflection |e_r| (a NaN wins, as np.maximum; the squares summed
// in row order, as np.linalg.norm), whose largest per joint goes into angles[rot[a]] (a NaN row
// skipped, as np.fmax). Returns the first largest ratio (or the first NaN, as np.argmax) and its
// index i * nj + j; (-inf, -1) without rows or joints.
std::pair<double, long> deflection_maxima(const double* sep, const double* e, long n, int nj, int ne, double length,
                                          const int* rot, const int* first, const int* count, int nrot,
                                          double* angles);

// The energy scale's maxima over rows 0 .. n - 1 of the totals (n x kTotalsWidth, record_row),
// for the FE accuracy check (explicit_checks.py, EnergyMaxima): max |W|, max |D|, max |K|,
// max |V - v0|, the largest reaction, each NaN once a row has one (as np.max), and the largest
// penalty energy with its row (the first largest, or the first NaN, as np.argmax); n >= 1.
struct EnergyPeaks {
  double work, dissipated, kinetic, potential, reaction, penalty;
  long penalty_row;
};
EnergyPeaks energy_maxima(const double* tot, long n, double v0);

}  // namespace twinbody
