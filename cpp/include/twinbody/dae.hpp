// The MBD path's DAE F(t, y, y') = 0 in the form IDA wants, and its Jacobian dF/dy + cj dF/dy'.
//
// Unknowns y = [q | v | lambda | mu (GGL only) | mu_norm (spatial bodies) | drive work, damper
// dissipation (when present)].
//   kinematics   q' - N(q) v (+ B^T mu)                    = 0   planar N = I; spatial e' = 1/2 L(e)^T w_B
//                                                                 - 2 e mu_norm, with e.e - 1 = 0
//                                                                 (B = dC/dq: spatial B_e = G_w 2 L(e))
//   dynamics     M v' - Q(t, q, v) + G^T lambda             = 0
//   constraints  GGL:     C(q) = 0  and  G v = 0            (stabilized index 2, Gear-Gupta-Leimkuhler)
//                index-1: G v' - gamma + 2 alpha G v + beta^2 C = 0   (acceleration level, Baumgarte)
//                index-3: C(q) = 0
//   energy       work' - P(t, q, v) = 0,  dissipated' - D(q, v) = 0
//   removed rows lambda_row = 0 (and mu_row = 0) in place of that row's constraint equations
// Reaction convention: the generalized constraint force on the bodies is -G^T lambda.
#pragma once
#include <vector>

#include "kernels.hpp"

namespace twinbody {

enum class Formulation : int { GGL = 0, Index1 = 1, Index3 = 2 };

struct DaeLayout {
  Formulation form = Formulation::GGL;
  double alpha = 0.0, beta = 0.0;  // Baumgarte parameters (index-1 only)
  int iq = 0, iv = 0, il = 0, im = -1, in = -1, iw = -1, id = -1, n = 0;  // in: quaternion normalizations
  // Redundant constraint rows taken out of the DAE (empty: none). A removed row keeps its place
  // in y, but its equations become lambda_row = 0 (and mu_row = 0): the multipliers of the
  // remaining, independent rows carry the whole reaction (one admissible distribution of it).
  std::vector<unsigned char> removed;
  bool is_removed(int row) const { return !removed.empty() && removed[row]; }
  // The Newton matrix without the joints' second-order terms (jacobian="first-order"): d(G^T
  // lambda)/dq, d(B^T mu)/dq, d(G v)/dq, d(G a)/dq and d gamma/d(q, v) left out; cj M, G, the
  // kinematic and normalization rows and every force element's derivatives kept. The residual is
  // unchanged, so is the solution IDA's Newton iteration converges to; the matrix sets how fast.
  bool first_order = false;
};

DaeLayout make_layout(const Model& m, Formulation f, double alpha, double beta,
                      const std::vector<int>& removed_rows = {});

// Infers accepted and failed steps from the times IDA evaluates the residual at: every step attempt
// evaluates at one new time t_n + h; a later attempt at a larger time means the previous one was
// accepted, at a smaller time that it failed (IDA retries from t_n with a smaller h).
struct StepCounter {
  double t_attempt = 0.0, t_accepted = 0.0;
  bool pending = false;
  long steps = 0, failures = 0, residuals = 0, jacobians = 0;
  void start(double t0) {
    t_attempt = t_accepted = t0;
    pending = false;
  }
  void on_residual(double t) {
    ++residuals;
    if (t == t_attempt) return;
    if (pending) {
      if (t > t_attempt) {
        ++steps;
        t_accepted = t_attempt;
      } else {
        ++failures;
      }
    }
    t_attempt = t;
    pending = true;
    if (t > t_accepted) h_attempt = t - t_accepted;
  }
  double h_attempt = 0.0;  // step size of the latest attempt
  double last_step() const { return h_attempt; }
  // the integrator reached t: the pending attempt (if it ended at or before t) was accepted
  void settle(double t) {
    if (pending && t_attempt <= t) {
      ++steps;
      t_accepted = t_attempt;
      pending = false;
    }
  }
};

void dae_residual(const Model& m, Data& d, const DaeLayout& L, double t, const double* y, const double* yp,
                  double* r);

// the removed rows' equations lambda_row = 0 (and mu_row = 0): unit diagonal entries
template <class Acc>
void add_removed_rows(const DaeLayout& L, Acc& acc) {
  for (int r = 0; r < static_cast<int>(L.removed.size()); ++r) {
    if (!L.removed[r]) continue;
    acc.add(L.il + r, L.il + r, 1.0);
    if (L.im >= 0) acc.add(L.im + r, L.im + r, 1.0);
  }
}

// both dimensions (state_laws.cpp): the terms of the drive laws that read the state, Qhat du/dy in
// the dynamics and Phat du/dy in the work row (the frames and probes in d at y)
template <class Acc>
void add_state_law_jacobian(const Model& m, const Data& d, const DaeLayout& L, double t, const double* y, Acc& acc);

// spatial scenes (dae_spatial.cpp): the Jacobian written out by hand, the joints' terms from the
// rows each joint type writes over the row builder of joints/rows.hpp
template <class Acc>
void dae_jacobian_spatial(const Model& m, Data& d, const DaeLayout& L, double t, const double* y, const double* yp,
                          double cj, Acc& acc);

template <class Acc>
void dae_jacobian(const Model& m, Data& d, const DaeLayout& L, double t, const double* y, const double* yp,
                  double cj, Acc& acc);

}  // namespace twinbody
