// The FE path's output rows (explicit_rows.hpp). No contraction (CMakeLists.txt): numpy's bits.
#include "twinbody/explicit_rows.hpp"

#include <cmath>

namespace twinbody {

namespace {

// times[k] := c[near] where the nearest candidate c[near] is within tol of times[k] and times[k]
// is still t0 + steps[k] h. near as _step_rows found it: s = the first c >= t (np.searchsorted,
// side left), clipped to 1 .. m - 1, then s - 1 if c[s - 1] is at least as close. The times are
// non-decreasing: s follows them from the last one (moved both ways, so any order is right).
void snap(double* times, const long long* steps, long n, const double* c, long m, double t0, double h, double tol) {
  if (m <= 0) return;
  long s = 0;
  for (long k = 0; k < n; ++k) {
    const double t = times[k];
    while (s < m && c[s] < t) ++s;
    while (s > 0 && !(c[s - 1] < t)) --s;
    long near;
    if (m == 1) {
      near = 0;  // (numpy: index -1 then, the same element)
    } else {
      near = s < 1 ? 1 : (s > m - 1 ? m - 1 : s);
      if (std::abs(c[near - 1] - t) <= std::abs(c[near] - t)) --near;
    }
    if (std::abs(c[near] - t) <= tol && t == t0 + static_cast<double>(steps[k]) * h) times[k] = c[near];
  }
}

}  // namespace

long fe_output_rows(const double* vals, long i0, long i1, long nc, double t0, double h, const double* bps, long nb,
                    long long* steps, double* times) {
  long n = 0;
  for (long i = i0; i < i1; ++i) {
    const long long st = static_cast<long long>(std::nearbyint((vals[i] - t0) / h));
    if (n == 0 || st != steps[n - 1]) steps[n++] = st;
  }
  for (long k = 0; k < n; ++k) times[k] = t0 + static_cast<double>(steps[k]) * h;
  const double tol = 1e-9 * h;
  snap(times, steps, n, bps, nb, t0, h, tol);
  snap(times, steps, n, vals, nc, t0, h, tol);
  return n;
}

}  // namespace twinbody
