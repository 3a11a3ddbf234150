// The sign and log-magnitude of a square minor of the constraint Jacobian, det G[rows, cols](q):
// the MBD path's singular-passage monitor (python/twinbody/solvers/singular.py). Where the
// mechanism passes a configuration in which G loses rank by m, every maximal minor vanishes there
// like |s - s*|^m along the path: its sign changes (m odd) and its log-magnitude dips. Dense LU
// up to kDenseMax rows (the robot's 13: ~2 us per call), sparse LU above (pattern analysed once;
// the 81-link four-bar chain's 242 rows: ~0.07 ms per call).
#pragma once
#include <Eigen/Dense>
#include <Eigen/SparseCore>
#include <Eigen/SparseLU>
#include <utility>
#include <vector>

#include "data.hpp"

namespace twinbody {

class MinorSign {
 public:
  static constexpr int kDenseMax = 64;
  // rows: constraint rows (the DAE's active ones), cols: as many velocity coordinates
  MinorSign(const Model& m, const std::vector<int>& rows, const std::vector<int>& cols);
  // (+1 or -1, log |det|) of G[rows, cols](q); (0, -inf): numerically singular (the LU failed)
  std::pair<int, double> eval(const double* q);

  // The monitor's per-output test, allocation-free: evaluate at (t, q), keep the last three
  // outputs, and return 1 for a sign change between the last two, 2 for a dip of log |det| at the
  // middle one of three (the least of them and more than `depth` below one neighbour), else 0.
  int push(double t, const double* q, double depth);
  // forget the history but (t, q)
  void restart(double t, const double* q);
  struct Entry {
    double t = 0.0;
    std::vector<double> q;
    int sign = 0;
    double logdet = 0.0;
  };
  // the kept outputs, oldest first
  std::vector<const Entry*> history() const;

 private:
  const Model& m_;
  Data d_;
  std::vector<int> rmap_, cmap_;  // global row / column -> index in the minor (-1: not in it)
  int n_ = 0;
  std::vector<Eigen::Triplet<double>> trip_;
  Eigen::MatrixXd D_;                      // dense path (n <= kDenseMax)
  Eigen::PartialPivLU<Eigen::MatrixXd> dlu_;
  Eigen::SparseMatrix<double> A_;
  Eigen::SparseLU<Eigen::SparseMatrix<double>, Eigen::COLAMDOrdering<int>> lu_;
  bool analysed_ = false;
  Entry hist_[3];
  int nhist_ = 0, head_ = 0;  // entries in use; index of the oldest
};

}  // namespace twinbody
