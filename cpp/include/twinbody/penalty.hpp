// The FE path's penalty law (paper, eqs. 6-7): the one home of a penalty row's multiplier, used by
// the FE stepper's fast kernels and generic loop of both body kinds (explicit_kinds.hpp, explicit.cpp).
//
// Joint j's rows C_j(q) minus a constant offset c_j (zero unless the run starts in equilibrium,
// then c_j = -lambda_j(t0) / kp_j) give the penalty deflection e = C - c. The multipliers are
//
//   point-coincidence group (kPointRows; e = d - c, d = p1 - p0, D = 2 or 3 rows, eq. 6):
//       lambda = kp e + g e,   g = cp (e . d_dot) / (|e|^2 + eps^2)     (|lambda| = kp |e| + cp e_hat . d_dot)
//   any other row:
//       lambda = kp e + cp C_dot
//
// and the generalized force on the bodies is -G^T lambda, as for the MBD multipliers (so the
// outputs turn either into the same reaction). Penalty energy 1/2 kp e^2 per row. At e = 0 the
// eq. 6 damping has no direction: eps is a length floor far below any penalty deflection
// (ExplicitStepper::set_limits), so a joint closed to rounding gets no damping force in a random
// direction. Each function returns the damper part ld too (the dissipation is booked from it).
#pragma once

namespace twinbody::penalty {

// eq. 6: the damping gain g of a point-coincidence group from |e|^2 and e . d_dot (0 when both
// |e| and eps are 0)
inline double point_gain(double cp, double e2, double e_dot_dd, double eps2) {
  const double den = e2 + eps2;
  return den > 0.0 ? cp * e_dot_dd / den : 0.0;
}

// one component of a point-coincidence group: lambda = kp e + g e, ld = g e
inline double point_row(double kp, double g, double e, double& ld) {
  ld = g * e;
  return kp * e + ld;
}

// any other row: lambda = kp e + cp C_dot, ld = cp C_dot
inline double row(double kp, double cp, double e, double Cd, double& ld) {
  ld = cp * Cd;
  return kp * e + ld;
}

// penalty energy: of a point group with |e|^2 = e2, 1/2 kp e2; of one row, 1/2 kp e^2
inline double energy(double kp, double e2) { return 0.5 * kp * e2; }
inline double row_energy(double kp, double e) { return 0.5 * kp * e * e; }

// All rows of one joint from its deflections ee and rates Cd (the generic loops: any joint type):
// the first point_rows rows in point-coincidence groups of D (eq. 6), the others one by one
template <int D>
inline void joint_rows(int rows, int point_rows, const double* kp, const double* cp, const double* ee,
                       const double* Cd, double eps2, double* l, double* ld) {
  for (int r0 = 0; r0 < point_rows; r0 += D) {
    double n2 = 0.0, dot = 0.0;
    for (int r = r0; r < r0 + D; ++r) {
      n2 += ee[r] * ee[r];
      dot += ee[r] * Cd[r];
    }
    const double g = point_gain(cp[r0], n2, dot, eps2);
    for (int r = r0; r < r0 + D; ++r) l[r] = point_row(kp[r], g, ee[r], ld[r]);
  }
  for (int r = point_rows; r < rows; ++r) l[r] = row(kp[r], cp[r], ee[r], Cd[r], ld[r]);
}

}  // namespace twinbody::penalty
