// The FE accuracy check's passes over rows (explicit_checks.hpp; compiled without contraction).
#include "twinbody/explicit_checks.hpp"

#include <cmath>
#include <vector>

namespace twinbody {

std::pair<double, long> deflection_maxima(const double* sep, const double* e, long n, int nj, int ne, double length,
                                          const int* rot, const int* first, const int* count, int nrot,
                                          double* angles) {
  std::vector<double> ratio(static_cast<size_t>(nj));
  double best = -HUGE_VAL;
  long at = -1;
  for (long i = 0; i < n; ++i) {
    const double* s = sep + i * nj;
    const double* er = e + i * ne;
    for (int j = 0; j < nj; ++j) ratio[j] = s[j] / length;
    for (int a = 0; a < nrot; ++a) {
      double sq = er[first[a]] * er[first[a]];
      for (int k = 1; k < count[a]; ++k) sq += er[first[a] + k] * er[first[a] + k];
      const double ang = std::sqrt(sq), r = ratio[rot[a]];
      ratio[rot[a]] = r >= ang || r != r ? r : ang;
      angles[rot[a]] = std::fmax(angles[rot[a]], ang);
    }
    for (int j = 0; j < nj; ++j) {
      const double v = ratio[j];
      if (at < 0 || v > best || (v != v && best == best)) best = v, at = i * nj + j;
    }
  }
  return {best, at};
}

EnergyPeaks energy_maxima(const double* tot, long n, double v0) {
  const auto top = [](double m, double x) { return m != m || x != x ? x + m : (x > m ? x : m); };  // NaN stays
  EnergyPeaks p{0.0, 0.0, 0.0, 0.0, 0.0, tot[2], 0};
  double m[5] = {std::abs(tot[0]), std::abs(tot[1]), std::abs(tot[3]), std::abs(tot[4] - v0), tot[5]};
  for (long i = 1; i < n; ++i) {
    const double* t = tot + i * kTotalsWidth;
    m[0] = top(m[0], std::abs(t[0]));
    m[1] = top(m[1], std::abs(t[1]));
    m[2] = top(m[2], std::abs(t[3]));
    m[3] = top(m[3], std::abs(t[4] - v0));
    m[4] = top(m[4], t[5]);
    if (t[2] > p.penalty || (t[2] != t[2] && p.penalty == p.penalty)) p.penalty = t[2], p.penalty_row = i;
  }
  p.work = m[0], p.dissipated = m[1], p.kinetic = m[2], p.potential = m[3], p.reaction = m[4];
  return p;
}

}  // namespace twinbody
