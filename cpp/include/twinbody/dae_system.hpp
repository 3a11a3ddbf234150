// The MBD path's system: Model + Data + DAE layout + step bookkeeping, and the two calls IDA makes
// (residual, Jacobian), shared by the scikit-sundae binding and the native IDA driver so that both
// run the same arithmetic in the same order.
#pragma once
#include <memory>
#include <vector>

#include "dae.hpp"
#include "minor.hpp"

namespace twinbody {

struct DaeSystem {
  Model model;
  Data data;
  DaeLayout layout;
  StepCounter counter;
  std::vector<int> colptr, rowind;   // CSC pattern of the Jacobian (after analyse_sparsity())
  std::unique_ptr<MinorSign> minor;  // the singular-passage monitor's minor (set by Python)

  DaeSystem(Model m, Formulation form, double alpha, double beta, const std::vector<int>& removed)
      : model(std::move(m)), data(model), layout(make_layout(model, form, alpha, beta, removed)) {}

  // (t, y, y') => F (IDA's residual)
  void residual(double t, const double* y, const double* yp, double* r) {
    counter.on_residual(t);
    dae_residual(model, data, layout, t, y, yp, r);
  }
  // (t, y, y', cj) => dF/dy + cj dF/dy' added into acc (the matrix behind it zeroed by the caller)
  template <class Acc>
  void jacobian(double t, const double* y, const double* yp, double cj, Acc& acc) {
    ++counter.jacobians;
    dae_jacobian(model, data, layout, t, y, yp, cj, acc);
  }
  // another run on this system (ida.py's DriverPool keeps it with its driver): the state a new
  // system starts from (the counters, the evaluation data, no minor); the layout, the Jacobian's
  // mode and pattern are the options'
  void begin_run() {
    counter = StepCounter{};
    data = Data(model);
    minor.reset();
  }
  // records the Jacobian's CSC pattern (colptr, rowind) at a generic state
  void analyse_sparsity();
  // takes a pattern analyse_sparsity() gave for a system of the same model, formulation and rows
  // (ncolptr offsets, nnz row indices); throws std::invalid_argument unless it is a CSC pattern of
  // n columns: n + 1 nondecreasing offsets from 0 to nnz, row indices in [0, n)
  void set_sparsity(const int* colptr, long ncolptr, const int* rowind, long nnz);
  // the rows taken out of the DAE (layout.removed), ascending
  std::vector<int> removed_rows() const;
  // The unknowns whose rows couple them only within one body (index-1 and index-3: the coordinates
  // with the kinematic rows, the quaternion-norm multipliers with the norm rows; GGL's kinematic
  // rows carry B^T mu, which couples the bodies: none), which the reduced dense solver eliminates
  // first (linsol_eigen.hpp). Not the energy integrals: their rows read every body's q.
  std::vector<int> kinematic_unknowns() const;
  // A first step for IDA at a consistent (t, y, y'): the h at which the first (order-1) step's
  // local error y(t + h) - (y + h y') ~ h^2 y'' has weighted RMS norm 1/2 in IDA's error weights
  // 1/(rtol |y| + atol) (algebraic components, atol 1e10, count as nothing). y'' (and the
  // multipliers' rates) from one backward-Euler Newton correction of size delta from the
  // predictor: J(1/delta) dy = -(F(t + delta, y + delta y', y') - F(t, y, y')) (less what the
  // start leaves of its rows, an assembly's 1e-12, which is no part of y''), dy = delta^2 y'' + O(delta^3),
  // delta IDA's own first step 0.5 / |y'|_wrms, then (GGL, index 3, or h < delta) once more at
  // delta = h (dae.cpp says why).
  // Neither counted as residual or Jacobian calls. 0 where y' or y'' vanish (IDA's own estimate).
  double initial_step(double t, const double* y, const double* yp, double rtol, const double* atol);
  // The consistent accelerations a (nv) and multipliers lambda (nc) at (t, q, v): the saddle-point
  // system [M G^T; G 0][a; lambda] = [Q; gamma] over the rows kept (removed rows: lambda = 0), least
  // squares where it is singular (saddle.cpp). structure: 0 dense LU, 1 sparse LU, -1 dense up to
  // kDenseSaddleMax unknowns (nv + nc). Not hot (starts and restarts): allocates.
  void accelerations(double t, const double* q, const double* v, double* a, double* lambda, int structure = -1);
  static constexpr int kDenseSaddleMax = 400;
  // IDA's y, y' (n each) at the state (q, v), accelerations a, multipliers lambda and time t: y' of
  // q the rates N(q) v, the other multipliers (GGL's mu, the norm multipliers) 0; with energy (a y)
  // the work and dissipation integrals carried over from it, their rates the applied forces' power
  // and dissipation at t
  void pack(double t, const double* q, const double* v, const double* a, const double* lambda, const double* energy,
            double* y, double* yp);
  // A restart at a drive law's jump: pack() at the (q, v) of y_last with the consistent a, lambda
  // there (accelerations()), the integrals carried over from y_last
  void restart_vectors(double t, const double* y_last, double* y, double* yp);
};

}  // namespace twinbody
