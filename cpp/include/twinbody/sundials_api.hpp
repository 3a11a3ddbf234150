// The part of the SUNDIALS 7.x C API that the native IDA driver uses, declared here (no SUNDIALS
// headers or libraries at build time) and resolved at run time from the shared libraries that the
// scikit-sundae wheel ships (its already-mapped copy when sksundae is imported, else the wheel's
// scikit_sundae.libs directory). The load checks what these declarations assume: major version 7,
// sunrealtype double, 32-bit sunindextype, no MPI (SUNComm is an int), and the slot layout of the
// SUNLinearSolver ops table (compared against SUNDIALS' own dense solver); it refuses with a
// sentence that says which assumption failed.
#pragma once
#include <string>

namespace twinbody {
namespace sun {

using sunrealtype = double;
using sunindextype = int;  // checked at load
using sunbooleantype = int;
using SUNErrCode = int;
using SUNComm = int;  // no MPI: SUN_COMM_NULL is 0

struct Context_;
using SUNContext = Context_*;
struct NVector_;
using N_Vector = NVector_*;
struct Matrix_;
using SUNMatrix = Matrix_*;
// _generic_SUNLinearSolver is {content, ops, sunctx} in 7.0-7.5 and {content, (python), ops,
// sunctx} in 7.9: the word that holds the ops table is found at load (LinSolSlots::ops_word).
struct LinearSolver_;
using SUNLinearSolver = LinearSolver_*;

using IDAResFn = int (*)(sunrealtype t, N_Vector yy, N_Vector yp, N_Vector rr, void* user_data);
using IDALsJacFn = int (*)(sunrealtype t, sunrealtype cj, N_Vector yy, N_Vector yp, N_Vector rr, SUNMatrix J,
                           void* user_data, N_Vector t1, N_Vector t2, N_Vector t3);
using SUNErrHandlerFn = void (*)(int line, const char* func, const char* file, const char* msg, SUNErrCode code,
                                 void* user_data, SUNContext ctx);

// constants of ida.h / sundials_linearsolver.h / sunmatrix_sparse.h
constexpr int IDA_ONE_STEP = 2;
constexpr int IDA_TOO_MUCH_WORK = -1;
constexpr int SUNLINEARSOLVER_DIRECT = 0;
constexpr int SUNLS_LUFACT_FAIL = 808;  // recoverable: IDA retries with a smaller step
constexpr int CSC_MAT = 0;

// Where things are in a SUNLinearSolver: the ops table's word in the object (content is word 0),
// and the slots in the table (7.5+ has setoptions after setscalingvectors).
struct LinSolSlots {
  int ops_word = -1;
  int gettype = 0, setup = -1, solve = -1, lastflag = -1, free = -1;
};
inline void** nv_ops(N_Vector v, int word) { return static_cast<void**>(reinterpret_cast<void**>(v)[word]); }
inline void*& ls_content(SUNLinearSolver S) { return reinterpret_cast<void**>(S)[0]; }
// A SUNMatrix is {content, ops, sunctx}; the zero operation's slot in its ops table (probed on the
// dense matrix of the loaded build).
inline void** mat_ops(SUNMatrix A) { return static_cast<void**>(reinterpret_cast<void**>(A)[1]); }
inline void** ls_ops(SUNLinearSolver S, const LinSolSlots& s) {
  return static_cast<void**>(reinterpret_cast<void**>(S)[s.ops_word]);
}

struct Api {
  int major = 0, minor = 0, patch = 0;
  std::string libdir;  // where the libraries were found
  LinSolSlots slots;
  int mat_zero_slot = -1;
  // a serial N_Vector's ops table: its word in the object and the linear-combination slot (-1:
  // not found, IDA's own operations are used; ida_lincomb.cpp)
  int nv_ops_word = -1, nv_lincomb_slot = -1;

  // core
  int (*SUNContext_Create)(SUNComm, SUNContext*);
  int (*SUNContext_Free)(SUNContext*);
  int (*SUNContext_ClearErrHandlers)(SUNContext);
  int (*SUNContext_PushErrHandler)(SUNContext, SUNErrHandlerFn, void*);
  void (*N_VDestroy)(N_Vector);
  sunrealtype* (*N_VGetArrayPointer)(N_Vector);
  void (*N_VSetArrayPointer)(sunrealtype*, N_Vector);
  SUNLinearSolver (*SUNLinSolNewEmpty)(SUNContext);
  void (*SUNLinSolFreeEmpty)(SUNLinearSolver);
  int (*SUNLinSolFree)(SUNLinearSolver);
  void (*SUNMatDestroy)(SUNMatrix);
  // nvecserial, sunmatrix, sunlinsol
  N_Vector (*N_VNew_Serial)(sunindextype, SUNContext);
  sunindextype (*N_VGetLength)(N_Vector);
  SUNErrCode (*N_VEnableLinearCombination_Serial)(N_Vector, sunbooleantype);
  SUNMatrix (*SUNDenseMatrix)(sunindextype, sunindextype, SUNContext);
  sunrealtype* (*SUNDenseMatrix_Data)(SUNMatrix);
  SUNMatrix (*SUNSparseMatrix)(sunindextype, sunindextype, sunindextype, int, SUNContext);
  sunrealtype* (*SUNSparseMatrix_Data)(SUNMatrix);
  sunindextype* (*SUNSparseMatrix_IndexValues)(SUNMatrix);
  sunindextype* (*SUNSparseMatrix_IndexPointers)(SUNMatrix);
  SUNLinearSolver (*SUNLinSol_Dense)(N_Vector, SUNMatrix, SUNContext);
  SUNLinearSolver (*SUNLinSol_SuperLUMT)(N_Vector, SUNMatrix, int, SUNContext);  // null: not shipped
  // ida
  void* (*IDACreate)(SUNContext);
  int (*IDAInit)(void*, IDAResFn, sunrealtype, N_Vector, N_Vector);
  int (*IDAReInit)(void*, sunrealtype, N_Vector, N_Vector);
  int (*IDASVtolerances)(void*, sunrealtype, N_Vector);
  int (*IDASetLinearSolver)(void*, SUNLinearSolver, SUNMatrix);
  int (*IDASetJacFn)(void*, IDALsJacFn);
  int (*IDASetUserData)(void*, void*);
  int (*IDASetMaxNonlinIters)(void*, int);
  int (*IDASetMaxConvFails)(void*, int);
  int (*IDASetId)(void*, N_Vector);
  int (*IDASetSuppressAlg)(void*, sunbooleantype);
  int (*IDASetInitStep)(void*, sunrealtype);
  int (*IDASetMinStep)(void*, sunrealtype);
  int (*IDASetMaxStep)(void*, sunrealtype);
  int (*IDASetMaxOrd)(void*, int);
  int (*IDASetMaxNumSteps)(void*, long);
  int (*IDASetStopTime)(void*, sunrealtype);
  int (*IDASetEtaFixedStepBounds)(void*, sunrealtype, sunrealtype);
  int (*IDASetDeltaCjLSetup)(void*, sunrealtype);
  int (*IDASetNonlinConvCoef)(void*, sunrealtype);
  int (*IDASetEtaMax)(void*, sunrealtype);
  int (*IDASolve)(void*, sunrealtype, sunrealtype*, N_Vector, N_Vector, int);
  int (*IDAGetSolution)(void*, sunrealtype, N_Vector, N_Vector);
  int (*IDAGetNumSteps)(void*, long*);
  int (*IDAGetNumResEvals)(void*, long*);
  int (*IDAGetNumJacEvals)(void*, long*);
  int (*IDAGetNumLinSolvSetups)(void*, long*);
  int (*IDAGetNumErrTestFails)(void*, long*);
  int (*IDAGetNumNonlinSolvIters)(void*, long*);
  int (*IDAGetNumNonlinSolvConvFails)(void*, long*);
  int (*IDAGetCurrentTime)(void*, sunrealtype*);
  int (*IDAGetLastStep)(void*, sunrealtype*);
  void (*IDAFree)(void**);
};

// z = c[0] X[0] + ... + c[nvec - 1] X[nvec - 1] in one pass, element by element the operations of
// SUNDIALS' own N_VLinearCombination (a scale, then one axpy per vector): the same bits
// (ida_lincomb.cpp, compiled without contraction); installed on the native driver's output vectors
// (false: the library has no such slot, v keeps SUNDIALS' own)
bool use_lincomb(const Api& a, N_Vector v);
// On this thread, until the next call: a linear combination into z (a vector use_lincomb set up)
// forms its elements lo .. hi - 1 alone, the same bits, into out[0 .. hi - lo - 1]; z null: none
void lincomb_range(N_Vector z, int lo, int hi, double* out);

// The loaded API (loads once; later calls return the same). libdir: where to look when no copy is
// mapped yet (scikit-sundae's scikit_sundae.libs). Throws std::runtime_error with the reason.
const Api& api(const std::string& libdir = "");

}  // namespace sun
}  // namespace twinbody
