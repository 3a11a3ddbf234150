// SUNLinearSolvers of our own on Eigen, for the native IDA driver: IDA assembles the Newton matrix
// J = dF/dy + cj dF/dy' into a SUNDIALS matrix and calls setup (factorize) and solve through the
// solver's ops table.
//   dense:  J in a SUNDenseMatrix (column-major), Eigen's blocked partial-pivoting LU
//   sparse: J in a SUNSparseMatrix (CSC) with the fixed pattern of DaeSystem::analyse_sparsity();
//           a left-looking sparse LU (COLAMD ordering from Eigen, threshold partial pivoting) whose
//           pivots and patterns are found once and reused by a numeric refactorization per setup
#pragma once
#include <vector>

#include "sundials_api.hpp"

namespace twinbody {

// A new solver for n unknowns; sparse: the CSC pattern (colptr, rowind) of every matrix it will see.
// Freed by SUNLinSolFree (IDA's owner frees it). Throws std::runtime_error if it cannot be created.
sun::SUNLinearSolver make_eigen_linsol(const sun::Api& a, sun::SUNContext ctx, int n, const std::vector<int>* colptr,
                                       const std::vector<int>* rowind);

}  // namespace twinbody
