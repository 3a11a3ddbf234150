// Eigen-based SUNLinearSolvers (linsol_eigen.hpp).
#include "twinbody/linsol_eigen.hpp"

#include <Eigen/Dense>
#include <Eigen/OrderingMethods>
#include <Eigen/SparseCore>
#include <algorithm>
#include <cmath>
#include <memory>
#include <stdexcept>

namespace twinbody {

namespace {

using sun::N_Vector;
using sun::SUNLinearSolver;
using sun::SUNMatrix;

// A left-looking sparse LU with threshold partial pivoting (Gilbert-Peierls, as CSparse's cs_lu)
// for a fixed pattern: the first factorization orders the columns (COLAMD), finds the pivots and
// the patterns of L and U; every later one refactorizes with the same pivots and patterns, a pure
// numeric pass (as KLU's refactor), and falls back to a full factorization when a pivot gets
// smaller than kRefactorTol x the largest candidate of its column. Solves cost 2 (|L| + |U|).
class RefactorLU {
 public:
  static constexpr double kRefactorTol = 1e-2;

  void analyse(int n, const int* Ap, const int* Ai) {
    n_ = n;
    Ap_.assign(Ap, Ap + n + 1);
    Ai_.assign(Ai, Ai + Ap[n]);
    Eigen::SparseMatrix<double> A(n, n);
    A.resizeNonZeros(Ap[n]);
    std::copy(Ap, Ap + n + 1, A.outerIndexPtr());
    std::copy(Ai, Ai + Ap[n], A.innerIndexPtr());
    std::fill(A.valuePtr(), A.valuePtr() + Ap[n], 1.0);
    // COLAMD, and no diagonal preference in the pivot choice: the least fill measured (squeezer
    // test set, 83 unknowns: |A| 872, |L + U| ~1710; AMD on A + A^T: ~5400; a diagonal preference
    // of 1e-3 keeps the fill but makes most refactorizations fail their pivot test)
    Eigen::COLAMDOrdering<int> ordering;
    Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, int> perm;
    ordering(A, perm);  // perm.indices()[column] = its position
    q_.assign(n, 0);
    for (int c = 0; c < n; ++c) q_[perm.indices()[c]] = c;
    x_.assign(n, 0.0);
    y_.assign(n, 0.0);
    pinv_.assign(n, -1);
    out_.assign(n, 0);
    stack_.assign(n, 0);
    pstack_.assign(n, 0);
    mark_.assign(n, 0);
    factored_ = false;
  }

  // Newton matrix values in the pattern's order; false: numerically singular
  bool setup(const double* Ax) {
    if (factored_ && refactor(Ax)) return true;
    return factored_ = factor(Ax);
  }

  void solve(const double* b, double* x) {
    double* y = y_.data();
    for (int i = 0; i < n_; ++i) y[pinv_[i]] = b[i];
    for (int j = 0; j < n_; ++j) {
      const double yj = y[j];
      if (yj != 0.0)
        for (int p = Lp_[j] + 1; p < Lp_[j + 1]; ++p) y[Li_[p]] -= Lx_[p] * yj;
    }
    for (int j = n_ - 1; j >= 0; --j) {
      y[j] /= Ux_[Up_[j + 1] - 1];
      const double yj = y[j];
      if (yj != 0.0)
        for (int p = Up_[j]; p < Up_[j + 1] - 1; ++p) y[Ui_[p]] -= Ux_[p] * yj;
    }
    for (int k = 0; k < n_; ++k) x[q_[k]] = y[k];
  }

 private:
  // rows reachable from column col of A through the columns of L found so far, in topological
  // order: out_[top..n-1] (depth-first search, as cs_reach / cs_dfs)
  int reach(int col) {
    ++stamp_;
    int top = n_;
    for (int p = Ap_[col]; p < Ap_[col + 1]; ++p) {
      int j = Ai_[p];
      if (mark_[j] == stamp_) continue;
      int head = 0;
      stack_[0] = j;
      while (head >= 0) {
        j = stack_[head];
        const int J = pinv_[j];
        if (mark_[j] != stamp_) {
          mark_[j] = stamp_;
          pstack_[head] = J < 0 ? 0 : Lp_[J];
        }
        bool done = true;
        const int p2 = J < 0 ? 0 : Lp_[J + 1];
        for (int pp = pstack_[head]; pp < p2; ++pp) {
          const int i = Li_[pp];
          if (mark_[i] == stamp_) continue;
          pstack_[head] = pp;
          stack_[++head] = i;
          done = false;
          break;
        }
        if (done) {
          --head;
          out_[--top] = j;
        }
      }
    }
    return top;
  }

  bool factor(const double* Ax) {
    std::fill(pinv_.begin(), pinv_.end(), -1);
    Lp_.assign(n_ + 1, 0);
    Up_.assign(n_ + 1, 0);
    Li_.clear();
    Lx_.clear();
    Ui_.clear();
    Ux_.clear();
    double* x = x_.data();
    for (int k = 0; k < n_; ++k) {
      const int col = q_[k];
      const int top = reach(col);  // L's rows are still original row numbers here
      for (int p = Ap_[col]; p < Ap_[col + 1]; ++p) x[Ai_[p]] = Ax[p];
      for (int px = top; px < n_; ++px) {
        const int j = out_[px];
        const int J = pinv_[j];
        if (J < 0) continue;
        const double xj = x[j];
        for (int p = Lp_[J] + 1; p < Lp_[J + 1]; ++p) x[Li_[p]] -= Lx_[p] * xj;
      }
      int ipiv = -1;
      double amax = -1.0;
      for (int px = top; px < n_; ++px) {
        const int i = out_[px];
        if (pinv_[i] < 0) {
          if (std::abs(x[i]) > amax) {
            amax = std::abs(x[i]);
            ipiv = i;
          }
        } else {
          Ui_.push_back(pinv_[i]);
          Ux_.push_back(x[i]);
        }
      }
      if (ipiv < 0 || !(amax > 0.0) || !std::isfinite(amax)) {
        for (int px = top; px < n_; ++px) x[out_[px]] = 0.0;
        return false;
      }
      const double pivot = x[ipiv];
      Ui_.push_back(k);
      Ux_.push_back(pivot);
      Up_[k + 1] = static_cast<int>(Ui_.size());
      pinv_[ipiv] = k;
      Li_.push_back(ipiv);
      Lx_.push_back(1.0);
      for (int px = top; px < n_; ++px) {
        const int i = out_[px];
        if (pinv_[i] < 0) {
          Li_.push_back(i);
          Lx_.push_back(x[i] / pivot);
        }
        x[i] = 0.0;
      }
      Lp_[k + 1] = static_cast<int>(Li_.size());
    }
    for (int& i : Li_) i = pinv_[i];  // rows to pivot positions
    return true;
  }

  // the same pivots and patterns: one numeric pass in pivot-position space
  bool refactor(const double* Ax) {
    double* x = x_.data();
    for (int k = 0; k < n_; ++k) {
      const int col = q_[k];
      for (int p = Ap_[col]; p < Ap_[col + 1]; ++p) x[pinv_[Ai_[p]]] = Ax[p];
      const int u1 = Up_[k + 1] - 1;
      for (int p = Up_[k]; p < u1; ++p) {  // topological order
        const int J = Ui_[p];
        const double xj = x[J];
        Ux_[p] = xj;
        x[J] = 0.0;
        if (xj != 0.0)
          for (int pl = Lp_[J] + 1; pl < Lp_[J + 1]; ++pl) x[Li_[pl]] -= Lx_[pl] * xj;
      }
      const double pivot = x[k];
      x[k] = 0.0;
      double amax = 0.0;
      for (int pl = Lp_[k] + 1; pl < Lp_[k + 1]; ++pl) amax = std::max(amax, std::abs(x[Li_[pl]]));
      if (!(std::abs(pivot) > 0.0) || !std::isfinite(pivot) || !std::isfinite(amax) ||
          std::abs(pivot) < kRefactorTol * amax) {
        std::fill(x_.begin(), x_.end(), 0.0);
        return false;
      }
      Ux_[u1] = pivot;
      for (int pl = Lp_[k] + 1; pl < Lp_[k + 1]; ++pl) {
        Lx_[pl] = x[Li_[pl]] / pivot;
        x[Li_[pl]] = 0.0;
      }
    }
    return true;
  }

  int n_ = 0;
  std::vector<int> Ap_, Ai_, q_, pinv_;
  std::vector<int> Lp_, Li_, Up_, Ui_;
  std::vector<double> Lx_, Ux_, x_, y_;
  std::vector<int> out_, stack_, pstack_, mark_;
  int stamp_ = 0;
  bool factored_ = false;
};

struct EigenLS {
  const sun::Api* api = nullptr;
  int n = 0;
  bool sparse = false;
  long last_flag = 0;
  Eigen::PartialPivLU<Eigen::MatrixXd> dlu;  // dense
  RefactorLU slu;                            // sparse
};

EigenLS* self(SUNLinearSolver S) { return static_cast<EigenLS*>(sun::ls_content(S)); }

int ls_gettype(SUNLinearSolver) { return sun::SUNLINEARSOLVER_DIRECT; }

int ls_setup(SUNLinearSolver S, SUNMatrix J) {
  EigenLS* ls = self(S);
  try {
    if (!ls->sparse) {
      const Eigen::Map<const Eigen::MatrixXd> Jm(ls->api->SUNDenseMatrix_Data(J), ls->n, ls->n);
      ls->dlu.compute(Jm);
      const auto d = ls->dlu.matrixLU().diagonal();
      for (int i = 0; i < ls->n; ++i)
        if (!(d[i] != 0.0) || !std::isfinite(d[i])) return static_cast<int>(ls->last_flag = sun::SUNLS_LUFACT_FAIL);
    } else if (!ls->slu.setup(ls->api->SUNSparseMatrix_Data(J))) {
      return static_cast<int>(ls->last_flag = sun::SUNLS_LUFACT_FAIL);
    }
  } catch (...) {
    return static_cast<int>(ls->last_flag = -1);
  }
  return static_cast<int>(ls->last_flag = 0);
}

int ls_solve(SUNLinearSolver S, SUNMatrix, N_Vector x, N_Vector b, double) {
  EigenLS* ls = self(S);
  try {
    Eigen::Map<Eigen::VectorXd> xv(ls->api->N_VGetArrayPointer(x), ls->n);
    const Eigen::Map<const Eigen::VectorXd> bv(ls->api->N_VGetArrayPointer(b), ls->n);
    if (!ls->sparse)
      xv = ls->dlu.solve(bv);
    else
      ls->slu.solve(bv.data(), xv.data());
  } catch (...) {
    return static_cast<int>(ls->last_flag = -1);
  }
  return static_cast<int>(ls->last_flag = 0);
}

int ls_lastflag(SUNLinearSolver S) { return static_cast<int>(self(S)->last_flag); }

int ls_free(SUNLinearSolver S) {
  if (!S) return 0;
  const sun::Api* api = self(S) ? self(S)->api : nullptr;
  delete self(S);
  sun::ls_content(S) = nullptr;
  if (api) api->SUNLinSolFreeEmpty(S);
  return 0;
}

}  // namespace

SUNLinearSolver make_eigen_linsol(const sun::Api& a, sun::SUNContext ctx, int n, const std::vector<int>* colptr,
                                  const std::vector<int>* rowind) {
  auto ls = std::make_unique<EigenLS>();
  ls->api = &a;
  ls->n = n;
  ls->sparse = colptr != nullptr;
  if (ls->sparse)
    ls->slu.analyse(n, colptr->data(), rowind->data());
  else
    ls->dlu = Eigen::PartialPivLU<Eigen::MatrixXd>(n);
  SUNLinearSolver S = a.SUNLinSolNewEmpty(ctx);
  if (!S) throw std::runtime_error("SUNLinSolNewEmpty failed");
  void** ops = sun::ls_ops(S, a.slots);
  ops[a.slots.gettype] = reinterpret_cast<void*>(&ls_gettype);
  ops[a.slots.setup] = reinterpret_cast<void*>(&ls_setup);
  ops[a.slots.solve] = reinterpret_cast<void*>(&ls_solve);
  ops[a.slots.lastflag] = reinterpret_cast<void*>(&ls_lastflag);
  ops[a.slots.free] = reinterpret_cast<void*>(&ls_free);
  sun::ls_content(S) = ls.release();
  return S;
}

}  // namespace twinbody
