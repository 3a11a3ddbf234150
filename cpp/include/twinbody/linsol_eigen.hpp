// SUNLinearSolvers of our own on Eigen, for the native IDA driver: IDA assembles the Newton matrix
// J = dF/dy + cj dF/dy' into a SUNDIALS matrix and calls setup (factorize) and solve through the
// solver's ops table.
//   dense:  J in a SUNDenseMatrix (column-major), Eigen's blocked partial-pivoting LU
//   sparse: J in a SUNSparseMatrix (CSC) with the fixed pattern of DaeSystem::analyse_sparsity();
//           a left-looking sparse LU (COLAMD ordering from Eigen, threshold partial pivoting) whose
//           pivots and patterns are found once and reused by a numeric refactorization per setup
//   dense, reduced (index-1 and index-3): J in a SUNDenseMatrix; the unknowns `eliminated` (whose
//           pattern inside them is block diagonal, per body) are eliminated exactly block by block,
//           and the rest is an LU of the Schur complement, dense or (where its pattern is sparse)
//           the refactorizing sparse LU (BlockSchur in linsol_eigen.cpp)
#pragma once
#include <vector>

#include "sundials_api.hpp"

namespace twinbody {

// A new solver for n unknowns; sparse: the CSC pattern (colptr, rowind) of every matrix it will see.
// Freed by SUNLinSolFree (IDA's owner frees it). Throws std::runtime_error if it cannot be created.
sun::SUNLinearSolver make_eigen_linsol(const sun::Api& a, sun::SUNContext ctx, int n, const std::vector<int>* colptr,
                                       const std::vector<int>* rowind);

// The reduced dense solver: `eliminated` the unknowns to eliminate block by block (rows = columns),
// colptr/rowind the CSC pattern of every matrix it will see (DaeSystem::analyse_sparsity()).
sun::SUNLinearSolver make_eigen_schur_linsol(const sun::Api& a, sun::SUNContext ctx, int n,
                                             const std::vector<int>& eliminated, const std::vector<int>& colptr,
                                             const std::vector<int>& rowind);

// One of the solvers above forgets its factorization: its next setup factors afresh, choosing its
// pivots as a new solver's first does (a sparse LU otherwise refactors with the pivots it chose
// before; IdaNative::begin_run, for a new run on a kept driver)
void forget_eigen_factorization(sun::SUNLinearSolver S);

// One solve J x = b (J column-major n x n) by the reduced dense solver's arithmetic: the size of the
// reduced system, or -1 when it is singular; *sparse: whether it factorized S with the sparse LU
// (tests: against a full LU)
int reduced_dense_solve(int n, const double* J, const std::vector<int>& eliminated, const std::vector<int>& colptr,
                        const std::vector<int>& rowind, const double* b, double* x, bool* sparse);

}  // namespace twinbody
