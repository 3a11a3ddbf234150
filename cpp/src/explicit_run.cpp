// The FE path's run loop over output rows (explicit_run.hpp).
#include "twinbody/explicit_run.hpp"

#include <chrono>
#include <cmath>

#include "twinbody/joints/meta.hpp"

namespace twinbody {

ExTotals record_row(ExplicitStepper& s, const ExRows& out, long i) {
  const Model& m = s.model();
  double* e = out.e + i * m.nc;
  const ExTotals tot = s.record(out.q + i * m.nq, out.v + i * m.nv, out.a + i * m.nv, out.lam + i * m.nc, e);
  double* t = out.tot + kTotalsWidth * i;
  t[0] = tot.work;
  t[1] = tot.dissipated;
  t[2] = tot.penalty_energy;
  t[3] = tot.kinetic;
  t[4] = tot.potential;
  t[5] = tot.reaction;
  double* sep = out.sep + i * out.nsep;
  for (int j = 0; j < out.nsep; ++j) {
    const double* ej = e + m.joints[j].row;
    const int nt = out.nt[j];
    double sum = 0.0;
    for (int r = 0; r < nt; ++r) sum += ej[r] * ej[r];
    sep[j] = std::sqrt(sum);
  }
  return tot;
}

std::vector<int> translational_rows(const Model& m) {
  std::vector<int> nt;
  for (const JointDef& J : m.joints) nt.push_back(J.rows - joint_info(J.type).rot_rows);
  return nt;
}

long run_rows(ExplicitStepper& s, const long long* steps, long k, const ExRows& out, double budget_s) {
  const auto t0 = std::chrono::steady_clock::now();
  const Model& m = s.model();
  for (long i = 0; i < k; ++i) {
    const long want = static_cast<long>(steps[i]);
    if (s.advance(want) < want || s.status() != ExStatus::Ok) return i;
    const ExTotals tot = record_row(s, out, i);
    s.check_output(tot, out.q + i * m.nq, out.v + i * m.nv);
    if (s.status() != ExStatus::Ok) return i;  // the row stays unreported
    if (std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() > budget_s) return i + 1;
  }
  return k;
}

}  // namespace twinbody
