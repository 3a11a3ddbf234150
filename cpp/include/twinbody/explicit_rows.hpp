// The FE path's output rows (solvers/explicit.py, _step_rows): which steps a chunk of requested
// output times lands on, and the times those rows report, as numpy formed them. Compiled without
// floating-point contraction whatever the build's setting (CMakeLists.txt): t0 + n h keeps numpy's
// bits, which the snapping compares against.
#pragma once

namespace twinbody {

// The rows of requested times vals[i0 .. i1 - 1] (non-decreasing): the distinct steps
// n = rint((t - t0) / h) in order (as np.rint: ties to even), into steps[], and their times
// t0 + n h, into times[]; then each time is snapped, first to the nearest breakpoint of
// bps[0 .. nb - 1], then to the nearest requested time of vals[0 .. nc - 1], when it is within
// 1e-9 h of it and is still the plain step time t0 + n h (the nearest: the lower of two at equal
// distance, as np.searchsorted and the comparison in _step_rows chose it). Returns the number of rows
// (<= i1 - i0).
long fe_output_rows(const double* vals, long i0, long i1, long nc, double t0, double h, const double* bps, long nb,
                    long long* steps, double* times);

}  // namespace twinbody
