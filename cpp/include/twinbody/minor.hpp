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
};

}  // namespace twinbody
