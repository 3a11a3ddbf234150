// The FE accuracy check's passes over a run's rows (solvers/explicit_checks.py): the deflection and
// energy maxima in one pass each, as numpy formed them. explicit_checks.cpp is compiled without
// floating-point contraction whatever the build's setting (CMakeLists.txt), so the deflections'
// sums of squares keep numpy's bits in every build (tests/test_fe_spatial.py, test_fe_accuracy.py).
#pragma once
#include <utility>

#include "explicit_run.hpp"

namespace twinbody {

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
