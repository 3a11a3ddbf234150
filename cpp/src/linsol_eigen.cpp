// Eigen-based SUNLinearSolvers (linsol_eigen.hpp).
#include "twinbody/linsol_eigen.hpp"

#include <Eigen/Dense>
#include <Eigen/OrderingMethods>
#include <Eigen/SparseCore>
#include <Eigen/SparseLU>
#include <cmath>
#include <memory>
#include <stdexcept>

namespace twinbody {

namespace {

using sun::N_Vector;
using sun::SUNLinearSolver;
using sun::SUNMatrix;

struct EigenLS {
  const sun::Api* api = nullptr;
  int n = 0;
  bool sparse = false;
  long last_flag = 0;
  // dense
  Eigen::PartialPivLU<Eigen::MatrixXd> dlu;
  // sparse: a matrix with the fixed pattern whose values are copied in at each setup
  Eigen::SparseMatrix<double> A;
  Eigen::SparseLU<Eigen::SparseMatrix<double>, Eigen::COLAMDOrdering<int>> slu;
  bool analysed = false;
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
    } else {
      const double* v = ls->api->SUNSparseMatrix_Data(J);
      std::copy(v, v + ls->A.nonZeros(), ls->A.valuePtr());
      if (!ls->analysed) {
        ls->slu.analyzePattern(ls->A);
        ls->analysed = true;
      }
      ls->slu.factorize(ls->A);
      if (ls->slu.info() != Eigen::Success) return static_cast<int>(ls->last_flag = sun::SUNLS_LUFACT_FAIL);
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
      xv = ls->slu.solve(bv);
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
  if (ls->sparse) {
    const int nnz = (*colptr)[n];
    ls->A.resize(n, n);
    ls->A.resizeNonZeros(nnz);
    std::copy(colptr->begin(), colptr->end(), ls->A.outerIndexPtr());
    std::copy(rowind->begin(), rowind->end(), ls->A.innerIndexPtr());
    std::fill(ls->A.valuePtr(), ls->A.valuePtr() + nnz, 0.0);
  } else {
    ls->dlu = Eigen::PartialPivLU<Eigen::MatrixXd>(n);
  }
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
