// The sign and log-magnitude of a square minor of the constraint Jacobian, det G[rows, cols](q):
// the MBD path's singular-passage monitor (python/twinbody/solvers/singular.py). Where the
// mechanism passes a configuration in which G loses rank by m, every maximal minor vanishes there
// like |s - s*|^m along the path: its sign changes (m odd) and its log-magnitude dips. Dense LU
// up to kDenseMax rows (the robot's 13: ~2 us per call), sparse LU above (pattern analysed once;
// the 81-link four-bar chain's 242 rows: ~0.07 ms per call). Only the joints with an entry in the
// minor are evaluated, and only their G (eval_joint_G).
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
  // bounded: push() may certify outputs by the bound below instead of factorizing; deferring
  // (bounded only): push(..., defer = true) may leave an output untested (below)
  MinorSign(const Model& m, const std::vector<int>& rows, const std::vector<int>& cols, bool bounded = true,
            bool deferring = true);
  MinorSign(const MinorSign&) = delete;  // src_ points into d_
  MinorSign& operator=(const MinorSign&) = delete;
  // (+1 or -1, log |det|) of G[rows, cols](q); (0, -inf): numerically singular (the LU failed)
  std::pair<int, double> eval(const double* q);

  // The monitor's per-output test, allocation-free: evaluate at (t, q), keep the last three
  // outputs, and return 1 for a sign change between the last two, 2 for a dip of log |det| at the
  // middle one of three (the least of them and more than `depth` below one neighbour), else 0.
  //
  // Bounded test (dense and sparse minors): an output whose minor G = R + E is provably close to
  // the last exactly evaluated one R is certified and not kept: with X = R^-1 E and rho = |X|_F
  // <= 1/2, I + X is nonsingular (same sign of det) and |log|det G| - log|det R|| <= |tr X| +
  // |X|_F^2 = |<R^-T, E>| + rho^2 (for |lambda| <= 1/2, |log|1 + lambda| - Re lambda| <=
  // |lambda|^2, and sum |lambda_i|^2 <= |X|_F^2); certified where that is <= depth / 4, so no
  // sign change and no dip of `depth` can hide among certified outputs. E is zero outside the
  // minor's fixed pattern (the joints' G entries that fall in it), so |E|_F and <R^-T, E> are sums
  // over the pattern's entries (R^-T gathered there once per reference). rho is taken as
  // |R^-1|_F |E|_F where that bound already suffices, else exactly: |X|_F^2 = sum over the
  // pattern's columns of e^T W e, W the Gram matrix of R^-1's columns at that column's rows (once
  // per reference; the coarse bound renewed the squeezer's reference ~3x as often, the 81-link
  // chain's 27x). When an output fails the bound, the last certified one is
  // evaluated exactly first (the kept outputs stay adjacent). Near a passage det -> 0 and every
  // output is evaluated, as without the bound.
  //
  // Deferred outputs (the native driver's, python/twinbody/solvers/singular.py): defer = true says
  // that another output follows before IDA's next step, i.e. within the same step's interpolant.
  // After a certified output such an output is not evaluated; q must stay valid until the next
  // push with defer = false or flush(), which tests the next output against the same reference:
  // certified, the deferred ones between two certified outputs one step apart are skipped (the
  // monitor's resolution there is IDA's step, where the bound holds with room at both ends);
  // not, the last deferred output the bound still certifies is found by bisection (those before
  // it are skipped, as between two certified outputs), and from the next one on every output is
  // pushed as without deferral, in order (so near a passage, where the bound fails, every output
  // is evaluated as before, and a candidate is found at an output where push() without deferral
  // finds it). A dense output grid then costs about one evaluation per IDA step where the minor
  // is far from singular.
  int push(double t, const double* q, double depth, bool defer = false);
  int flush(double depth);  // the deferred outputs tested now (the driver, before it returns)
  long exact_evaluations() const { return exact_; }
  long certified_outputs() const { return certified_; }
  long deferred_outputs() const { return deferred_out_; }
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
  struct Scatter {
    int joint, body, r, c;  // G block entry (r, c) of the joint's body (0 or 1)
    int i, l;               // its place in the minor
  };
  std::vector<Scatter> scatter_;  // the minor's pattern, in column-major order of (i, l)
  std::vector<const double*> src_;  // each pattern entry's place in d_.joints[joint].G[body]
  std::vector<int> joints_, bodies_;  // the joints with an entry in the minor, and their bodies
  std::vector<double> g_, h_;     // G[rows, cols](q) at the pattern (values in scatter_'s order), a copy
  mutable std::vector<double> e_;  // certifies(): E at the pattern
  std::vector<int> col_start_;  // where each of the pattern's columns l starts in scatter_ (and one past the end)
  std::vector<Eigen::Triplet<double>> trip_;
  // dense path (n <= kDenseMax): the LU factors in place (row-major), the row swaps, R^-1 (row-major
  // from inverse_dense, then column-major for the bound)
  std::vector<double> lu_d_, inv_d_;
  std::vector<int> piv_, nzc_;  // (nzc_: scratch of factor_dense)
  Eigen::SparseMatrix<double> A_;
  Eigen::SparseLU<Eigen::SparseMatrix<double>, Eigen::COLAMDOrdering<int>> lu_;
  bool analysed_ = false;
  Entry hist_[3];
  int nhist_ = 0, head_ = 0;  // entries in use; index of the oldest
  void evaluate(const double* q);               // the minor's joints' G blocks at q (into d_)
  void gather(std::vector<double>& g) const;    // G[rows, cols] at the pattern from d_
  std::pair<int, double> factor();         // (sign, log |det|) of the minor of g_ (lu_d_ / lu_ keep its factors)
  std::pair<int, double> factor_dense();   // factor() of a dense minor
  double inverse_dense();                  // R^-1 into inv_d_ from factor_dense()'s factors: |R^-1|_F
  int keep(double t, const double* q, std::pair<int, double> sl, double depth);  // the window test
  int push_one(double t, const double* q, double depth);  // push() of one output, no deferral
  bool certifies(double depth) const;  // the bound at the evaluated output against the reference
  void skip(double t, const double* q);  // a certified output: the last skipped one
  // the bounded test: the last exact minor R at the pattern (ref_), R^-T there and |R^-1|_F when
  // computed, the last certified output
  std::vector<double> ref_, ref_inv_t_;
  std::vector<double> ref_gram_;  // per pattern column l: W_l(p, q) = <R^-1(:, i_p), R^-1(:, i_q)> (certifies)
  Eigen::MatrixXd inv_;  // R^-1 of a sparse minor (scratch of the inverse)
  double ref_inv_norm_ = 0.0;
  bool bounded_ = true, have_ref_ = false, have_inv_ = false, have_skipped_ = false;
  std::vector<double> skipped_q_;
  double skipped_t_ = 0.0;
  int wait_ = 0, backoff_ = 1;  // outputs to evaluate exactly before the next certification attempt
  long exact_ = 0, certified_ = 0, deferred_out_ = 0;
  bool deferring_ = true, certified_last_ = false;  // the last push_one() certified its output
  struct Deferred {
    double t;
    const double* q;  // into the caller's buffer
  };
  std::vector<Deferred> deferred_, replay_;
};

}  // namespace twinbody
