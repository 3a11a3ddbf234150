// Sparse linear algebra for the set-up analyses (twinbody.solvers.dof): which constraint rows
// depend on the rows before them.
#pragma once

namespace twinbody {

// (G in CSC form: rows x cols, indptr (cols + 1), indices and data (indptr[cols])), threshold =>
// dependent[rows] (true: row i depends on the rows before it), pivots[rows] (|R_ii|, 0 for dependent rows)
// Row i of G is dependent when its distance from the span of the independent rows before it is at
// most ``threshold`` (Gram-Schmidt in row order, with dropping). Computed as a Q-less QR of G^T by
// Givens rotations, row by row (George & Heath): G^T's rows (G's columns) are taken in staircase
// order, by their first nonzero, so that R[:i+1, :i+1] is complete once every column of G whose
// first nonzero is at row <= i has been rotated in. Then |R_ii| is row i's distance from the span
// of the rows before it: at most ``threshold``, the row is dependent, and what R's row i holds
// beyond column i is rotated into the rows after it (row i leaves the basis). The fill is that of
// the Cholesky factor of G G^T in row order: linear in the size for chains.
void independent_rows(int rows, int cols, const int* indptr, const int* indices, const double* data,
                      double threshold, bool* dependent, double* pivots);

}  // namespace twinbody
