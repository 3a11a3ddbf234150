// The native driver's output interpolation in one pass (sundials_api.hpp: use_lincomb).
//
// IDAGetSolution forms y(t) and y'(t) at an output as N_VLinearCombination over IDA's history
// vectors into the target vector, dispatched through the target's own operations table. The
// serial vector's default (fused operations off) is a scale, then one axpy per further vector: k + 1
// passes over n unknowns with a call each, ~40 % of an MBD output's cost (the squeezer's 84
// unknowns: 3.3 k instructions an output). Here each element is summed once, in the same order,
// with the same operations: z_j = c0 x0_j, then z_j += c_i x_i_j for i = 1, 2, ... (SUNDIALS' scale
// by 1 or -1 and its sums and differences for c = +-1 give the bits of the products and sums
// here). This file is compiled without floating-point contraction (CMakeLists.txt) whatever the
// build's setting, so a fused multiply-add never changes them: the backends stay bitwise equal
// (tests/test_ida_native.py).
#include "twinbody/sundials_api.hpp"

namespace twinbody {
namespace sun {

namespace {

const Api* lib = nullptr;  // the process' loaded SUNDIALS (one per process: sundials_api.cpp)

// lincomb_range: this thread's restricted target (z null: none)
struct Range {
  N_Vector z = nullptr;
  int lo = 0, hi = 0;
  double* out = nullptr;
};
thread_local Range range;

template <int K>
void one_pass(int n, const double* c, const double* const* x, double* __restrict z) {
  const double* __restrict xs[K];
  double cs[K];
  for (int i = 0; i < K; ++i) xs[i] = x[i], cs[i] = c[i];
  for (int j = 0; j < n; ++j) {  // z apart from every x (checked): vectorized
    double acc = cs[0] * xs[0][j];
    for (int i = 1; i < K; ++i) acc += cs[i] * xs[i][j];
    z[j] = acc;
  }
}

SUNErrCode lincomb(int nvec, sunrealtype* c, N_Vector* X, N_Vector z) {
  constexpr int kMax = 8;  // IDA's history: at most its maximum order + 1 = 6 vectors
  int n = lib->N_VGetLength(z);
  double* zd = lib->N_VGetArrayPointer(z);
  int lo = 0;
  if (z == range.z) {  // elements lo .. hi - 1 alone, into range.out (apart from every x)
    lo = range.lo;
    n = range.hi - range.lo;
    zd = range.out;
  }
  const double* x[kMax];
  bool alias = nvec < 1 || nvec > kMax;
  for (int i = 0; i < nvec && !alias; ++i) {
    x[i] = lib->N_VGetArrayPointer(X[i]) + lo;
    alias = X[i] == z;  // (IDAGetSolution's never is one of them)
  }
  if (alias) {  // pass by pass, as SUNDIALS' fallback (element by element the same when z = X[0])
    if (nvec < 1) return 0;
    const double* x0 = lib->N_VGetArrayPointer(X[0]) + lo;
    for (int j = 0; j < n; ++j) zd[j] = c[0] * x0[j];
    for (int i = 1; i < nvec; ++i) {
      const double* xi = lib->N_VGetArrayPointer(X[i]) + lo;
      for (int j = 0; j < n; ++j) zd[j] += c[i] * xi[j];
    }
    return 0;
  }
  switch (nvec) {
    case 1: one_pass<1>(n, c, x, zd); break;
    case 2: one_pass<2>(n, c, x, zd); break;
    case 3: one_pass<3>(n, c, x, zd); break;
    case 4: one_pass<4>(n, c, x, zd); break;
    case 5: one_pass<5>(n, c, x, zd); break;
    case 6: one_pass<6>(n, c, x, zd); break;
    case 7: one_pass<7>(n, c, x, zd); break;
    default: one_pass<8>(n, c, x, zd); break;
  }
  return 0;
}

}  // namespace

bool use_lincomb(const Api& a, N_Vector v) {
  if (a.nv_lincomb_slot < 0 || !v) return false;
  lib = &a;
  nv_ops(v, a.nv_ops_word)[a.nv_lincomb_slot] = reinterpret_cast<void*>(&lincomb);
  return true;
}

void lincomb_range(N_Vector z, int lo, int hi, double* out) { range = Range{z, lo, hi, out}; }

}  // namespace sun
}  // namespace twinbody
