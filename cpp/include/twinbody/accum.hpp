// Jacobian accumulators: one assembly code writes the dense matrix, the CSC data array of a fixed
// sparsity pattern, or records that pattern. Every structural entry is added on every call, even
// when its value is zero, so the recorded pattern is complete.
#pragma once
#include <algorithm>
#include <utility>
#include <vector>

namespace twinbody {

// Row-major N x N array handed over by scikit-sundae (dense / band solvers).
struct DenseAcc {
  double* J;
  int n;
  void add(int r, int c, double v) { J[static_cast<long>(r) * n + c] += v; }
};

// Column-major N x N storage (SUNDIALS' dense matrix, Eigen's default): the native IDA driver.
struct DenseColAcc {
  double* J;
  int n;
  void add(int r, int c, double v) { J[static_cast<long>(c) * n + r] += v; }
};

// Records (row, col) pairs.
struct PatternAcc {
  std::vector<std::pair<int, int>> entries;
  void add(int r, int c, double) { entries.emplace_back(r, c); }
};

// CSC data of a fixed pattern: colptr/rowind sorted, as scipy's csc_matrix with sorted indices.
struct SparseAcc {
  const int* colptr;
  const int* rowind;
  double* data;
  void add(int r, int c, double v) {
    const int* b = rowind + colptr[c];
    const int* e = rowind + colptr[c + 1];
    const int* it = std::lower_bound(b, e, r);
    data[it - rowind] += v;  // the pattern was recorded by this same assembly: r is present
  }
};

}  // namespace twinbody
