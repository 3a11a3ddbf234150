// Jacobian accumulators: one assembly code writes the dense matrix, the CSC data array of a fixed
// sparsity pattern, or records that pattern. Every structural entry is added on every call, even
// when its value is zero, so the recorded pattern is complete; but the entries of the joints and of
// the actuators with a constant law are recorded only where they are nonzero at generic states
// (by_value): they are smooth functions of the state alone, so an entry zero at a generic state is
// zero at every state (the identity's zeros in G's translation columns, the rotation columns of a
// joint attached at its body's origin, every entry of an actuator whose law is 0: an imported
// model's idle motors), and an accumulator of a fixed pattern drops the adds outside it (zeros).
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

// Records (row, col) pairs; while values_only, only those whose value is nonzero.
struct PatternAcc {
  std::vector<std::pair<int, int>> entries;
  bool values_only = false;
  void add(int r, int c, double v) {
    if (!values_only || v != 0.0) entries.emplace_back(r, c);
  }
};

// Around such entries of a Jacobian assembly: a PatternAcc records them by value (above); the other
// accumulators write every entry.
inline void by_value(PatternAcc& acc, bool on) { acc.values_only = on; }
template <class Acc>
inline void by_value(Acc&, bool) {}

// CSC data of a fixed pattern: colptr/rowind sorted, as scipy's csc_matrix with sorted indices.
struct SparseAcc {
  const int* colptr;
  const int* rowind;
  double* data;
  void add(int r, int c, double v) {
    const int* b = rowind + colptr[c];
    const int* e = rowind + colptr[c + 1];
    const int* it = std::lower_bound(b, e, r);
    // (an entry outside the pattern is a joint's that is zero at every state: into sink. One
    // unconditional add, as DenseAcc's: a contracting build fuses both alike)
    double& slot = it != e && *it == r ? data[it - rowind] : sink;
    slot += v;
  }
  double sink = 0.0;
};

}  // namespace twinbody
