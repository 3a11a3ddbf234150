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
inline __attribute__((always_inline)) void one_pass_body(int n, const double* c, const double* const* x,
                                                         double* __restrict z) {
  const double* __restrict xs[K];
  double cs[K];
  for (int i = 0; i < K; ++i) xs[i] = x[i], cs[i] = c[i];
  for (int j = 0; j < n; ++j) {  // z apart from every x (checked): vectorized
    double acc = cs[0] * xs[0][j];
    for (int i = 1; i < K; ++i) acc += cs[i] * xs[i][j];
    z[j] = acc;
  }
}

// The same loop in 4-wide AVX2 where the CPU has it (chosen at run time: the build stays portable).
// Each element's products and sums are the same operations in the same order whatever the vector
// width, and this file is compiled without contraction (AVX2 alone has no fused multiply-add):
// the same bits (tests/test_ida_native.py's backends, bitwise).
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__AVX2__)
#define TWINBODY_LINCOMB_AVX2 1
template <int K>
__attribute__((target("avx2"))) void one_pass_avx2(int n, const double* c, const double* const* x,
                                                   double* __restrict z) {
  one_pass_body<K>(n, c, x, z);
}
// (__builtin_cpu_init first: this initializer may run before libgcc's own, GCC's manual says)
const bool has_avx2 = (__builtin_cpu_init(), __builtin_cpu_supports("avx2"));
#endif

#define TWINBODY_ONE_PASS_SWITCH(fn)              \
  switch (nvec) {                                 \
    case 1: fn<1>(n, c, x, zd); break;            \
    case 2: fn<2>(n, c, x, zd); break;            \
    case 3: fn<3>(n, c, x, zd); break;            \
    case 4: fn<4>(n, c, x, zd); break;            \
    case 5: fn<5>(n, c, x, zd); break;            \
    case 6: fn<6>(n, c, x, zd); break;            \
    case 7: fn<7>(n, c, x, zd); break;            \
    default: fn<8>(n, c, x, zd); break;           \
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
#ifdef TWINBODY_LINCOMB_AVX2
  if (has_avx2) {
    TWINBODY_ONE_PASS_SWITCH(one_pass_avx2)
    return 0;
  }
#endif
  TWINBODY_ONE_PASS_SWITCH(one_pass_body)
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
