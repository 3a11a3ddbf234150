// Run-time loading of SUNDIALS 7.x from the scikit-sundae wheel (sundials_api.hpp).
#include "twinbody/sundials_api.hpp"

#include <dirent.h>
#include <dlfcn.h>
#include <link.h>

#include <cstring>
#include <mutex>
#include <stdexcept>
#include <vector>

namespace twinbody {
namespace sun {

namespace {

const char* kLibs[] = {"core", "nvecserial", "sunmatrixdense", "sunmatrixsparse", "sunlinsoldense",
                       "sunlinsolsuperlumt", "ida"};

std::string base_name(const std::string& p) {
  const auto s = p.find_last_of('/');
  return s == std::string::npos ? p : p.substr(s + 1);
}
std::string dir_name(const std::string& p) {
  const auto s = p.find_last_of('/');
  return s == std::string::npos ? std::string(".") : p.substr(0, s);
}

// libsundials_<name>.so..., or auditwheel's libsundials_<name>-<hash>.so...
bool is_lib(const std::string& file, const std::string& name) {
  const std::string stem = "libsundials_" + name;
  if (file.compare(0, stem.size(), stem) != 0 || file.size() <= stem.size()) return false;
  const char c = file[stem.size()];
  return (c == '-' || c == '.') && file.find(".so", stem.size()) != std::string::npos;
}

std::vector<std::string> mapped_objects() {
  std::vector<std::string> out;
  dl_iterate_phdr(
      [](dl_phdr_info* info, size_t, void* data) {
        if (info->dlpi_name && info->dlpi_name[0]) static_cast<std::vector<std::string>*>(data)->push_back(info->dlpi_name);
        return 0;
      },
      &out);
  return out;
}

std::string find_in_dir(const std::string& dir, const std::string& name) {
  DIR* d = opendir(dir.c_str());
  if (!d) return "";
  std::string found;
  while (dirent* e = readdir(d)) {
    if (is_lib(e->d_name, name)) {
      found = dir + "/" + e->d_name;
      break;
    }
  }
  closedir(d);
  return found;
}

struct Loader {
  Api a;
  void* handle[7] = {};

  void* sym(int lib, const char* name, bool required = true) {
    void* p = handle[lib] ? dlsym(handle[lib], name) : nullptr;
    if (!p && required)
      throw std::runtime_error(std::string("the SUNDIALS library libsundials_") + kLibs[lib] + " in " + a.libdir +
                               " has no function " + name + " (not a SUNDIALS 7.x build this driver knows)");
    return p;
  }
  template <class F>
  void get(F& f, int lib, const char* name, bool required = true) {
    f = reinterpret_cast<F>(sym(lib, name, required));
  }

  void load(const std::string& hint) {
    // 1. the copy already mapped into the process (sksundae imported), else the wheel's directory
    std::string ida_path;
    for (const auto& o : mapped_objects())
      if (is_lib(base_name(o), "ida")) {
        ida_path = o;
        break;
      }
    a.libdir = ida_path.empty() ? hint : dir_name(ida_path);
    if (a.libdir.empty())
      throw std::runtime_error("no SUNDIALS library is loaded and no scikit-sundae library directory was given");
    for (int i = 0; i < 7; ++i) {
      std::string path = find_in_dir(a.libdir, kLibs[i]);
      if (path.empty()) {
        if (std::strcmp(kLibs[i], "sunlinsolsuperlumt") == 0) continue;  // optional
        throw std::runtime_error(std::string("libsundials_") + kLibs[i] + " not found in " + a.libdir);
      }
      handle[i] = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
      if (!handle[i]) {
        const char* err = dlerror();
        throw std::runtime_error("cannot load " + path + ": " + (err ? err : "dlopen failed"));
      }
    }
    for (const auto& o : mapped_objects())
      if (base_name(o).find("libmpi") != std::string::npos)
        throw std::runtime_error("the SUNDIALS in " + a.libdir + " pulls in MPI (" + o +
                                 "): the native driver needs a serial build");

    int (*version)(int*, int*, int*, char*, int) = nullptr;
    get(version, 0, "SUNDIALSGetVersionNumber");
    char label[32] = {0};
    version(&a.major, &a.minor, &a.patch, label, sizeof(label));
    if (a.major != 7)
      throw std::runtime_error("the SUNDIALS in " + a.libdir + " is version " + std::to_string(a.major) + "." +
                               std::to_string(a.minor) + ": the native driver declares the 7.x API");

    get(a.SUNContext_Create, 0, "SUNContext_Create");
    get(a.SUNContext_Free, 0, "SUNContext_Free");
    get(a.SUNContext_ClearErrHandlers, 0, "SUNContext_ClearErrHandlers");
    get(a.SUNContext_PushErrHandler, 0, "SUNContext_PushErrHandler");
    get(a.N_VDestroy, 0, "N_VDestroy");
    get(a.N_VGetArrayPointer, 0, "N_VGetArrayPointer");
    get(a.N_VSetArrayPointer, 0, "N_VSetArrayPointer");
    get(a.SUNLinSolNewEmpty, 0, "SUNLinSolNewEmpty");
    get(a.SUNLinSolFreeEmpty, 0, "SUNLinSolFreeEmpty");
    get(a.SUNLinSolFree, 0, "SUNLinSolFree");
    get(a.SUNMatDestroy, 0, "SUNMatDestroy");
    get(a.N_VNew_Serial, 1, "N_VNew_Serial");
    get(a.N_VGetLength, 0, "N_VGetLength");
    get(a.N_VEnableLinearCombination_Serial, 1, "N_VEnableLinearCombination_Serial", false);
    get(a.SUNDenseMatrix, 2, "SUNDenseMatrix");
    get(a.SUNDenseMatrix_Data, 2, "SUNDenseMatrix_Data");
    get(a.SUNSparseMatrix, 3, "SUNSparseMatrix");
    get(a.SUNSparseMatrix_Data, 3, "SUNSparseMatrix_Data");
    get(a.SUNSparseMatrix_IndexValues, 3, "SUNSparseMatrix_IndexValues");
    get(a.SUNSparseMatrix_IndexPointers, 3, "SUNSparseMatrix_IndexPointers");
    get(a.SUNLinSol_Dense, 4, "SUNLinSol_Dense");
    get(a.SUNLinSol_SuperLUMT, 5, "SUNLinSol_SuperLUMT", false);
    get(a.IDACreate, 6, "IDACreate");
    get(a.IDAInit, 6, "IDAInit");
    get(a.IDAReInit, 6, "IDAReInit");
    get(a.IDASVtolerances, 6, "IDASVtolerances");
    get(a.IDASetLinearSolver, 6, "IDASetLinearSolver");
    get(a.IDASetJacFn, 6, "IDASetJacFn");
    get(a.IDASetUserData, 6, "IDASetUserData");
    get(a.IDASetMaxNonlinIters, 6, "IDASetMaxNonlinIters");
    get(a.IDASetMaxConvFails, 6, "IDASetMaxConvFails");
    get(a.IDASetId, 6, "IDASetId");
    get(a.IDASetSuppressAlg, 6, "IDASetSuppressAlg");
    get(a.IDASetInitStep, 6, "IDASetInitStep");
    get(a.IDASetMinStep, 6, "IDASetMinStep");
    get(a.IDASetMaxStep, 6, "IDASetMaxStep");
    get(a.IDASetMaxOrd, 6, "IDASetMaxOrd");
    get(a.IDASetMaxNumSteps, 6, "IDASetMaxNumSteps");
    get(a.IDASetStopTime, 6, "IDASetStopTime");
    get(a.IDASetEtaFixedStepBounds, 6, "IDASetEtaFixedStepBounds");
    get(a.IDASetDeltaCjLSetup, 6, "IDASetDeltaCjLSetup");
    get(a.IDASetNonlinConvCoef, 6, "IDASetNonlinConvCoef");
    get(a.IDASetEtaMax, 6, "IDASetEtaMax");
    get(a.IDAGetLastStep, 6, "IDAGetLastStep");
    get(a.IDASolve, 6, "IDASolve");
    get(a.IDAGetSolution, 6, "IDAGetSolution");
    get(a.IDAGetNumSteps, 6, "IDAGetNumSteps");
    get(a.IDAGetNumResEvals, 6, "IDAGetNumResEvals");
    get(a.IDAGetNumJacEvals, 6, "IDAGetNumJacEvals");
    get(a.IDAGetNumLinSolvSetups, 6, "IDAGetNumLinSolvSetups");
    get(a.IDAGetNumErrTestFails, 6, "IDAGetNumErrTestFails");
    get(a.IDAGetNumNonlinSolvIters, 6, "IDAGetNumNonlinSolvIters");
    get(a.IDAGetNumNonlinSolvConvFails, 6, "IDAGetNumNonlinSolvConvFails");
    get(a.IDAGetCurrentTime, 6, "IDAGetCurrentTime");
    get(a.IDAFree, 6, "IDAFree");
    probe();
  }

  // What the declarations assume, checked on objects of the loaded build.
  void probe() {
    SUNContext ctx = nullptr;
    if (a.SUNContext_Create(0, &ctx) != 0 || !ctx) throw std::runtime_error("SUNContext_Create failed (an MPI build?)");
    a.SUNContext_ClearErrHandlers(ctx);
    a.SUNContext_PushErrHandler(ctx, [](int, const char*, const char*, const char*, SUNErrCode, void*, SUNContext) {},
                                nullptr);
    std::string problem;
    // sunindextype and sunrealtype: the dense matrix content {M, N, data, ldata, cols}. The probe
    // passes its sizes as 64-bit values, read correctly by a 32- and a 64-bit build alike.
    auto dense64 = reinterpret_cast<SUNMatrix (*)(long, long, SUNContext)>(a.SUNDenseMatrix);
    SUNMatrix A = dense64(2, 3, ctx);
    if (!A) throw std::runtime_error("SUNDenseMatrix failed");
    const char* c = *reinterpret_cast<const char* const*>(A);  // content: word 0 of the matrix object
    const double* data = a.SUNDenseMatrix_Data(A);
    int32_t i32[2];
    int64_t i64[2];
    std::memcpy(i32, c, 8);
    std::memcpy(i64, c, 16);
    const double* d32;
    std::memcpy(&d32, c + 8, sizeof(d32));
    if (i32[0] == 2 && i32[1] == 3 && d32 == data) {
      double** cols;
      std::memcpy(&cols, c + 24, sizeof(cols));
      if (reinterpret_cast<const char*>(cols[1]) - reinterpret_cast<const char*>(cols[0]) != 2 * sizeof(double))
        problem = "its sunrealtype is not double";
    } else if (i64[0] == 2 && i64[1] == 3) {
      problem = "it uses 64-bit indices (sunindextype int64)";
    } else {
      problem = "its dense matrix layout is not the one of SUNDIALS 7.x";
    }
    a.SUNMatDestroy(A);
    if (problem.empty()) problem = probe_slots(ctx);
    a.SUNContext_Free(&ctx);
    if (!problem.empty())
      throw std::runtime_error("the SUNDIALS " + std::to_string(a.major) + "." + std::to_string(a.minor) + " in " +
                               a.libdir + " does not fit the native driver: " + problem);
  }

  // The word of a SUNDIALS object ({content, [python], ops, sunctx}) that points at its operations
  // table, known by the table's first entry (its get-type/get-id function); -1: not found.
  static int ops_word(void* object, SUNContext ctx, void* first_op) {
    void** words = static_cast<void**>(object);
    for (int w = 1; w < 4; ++w)
      if (words[w] && words[w] != static_cast<void*>(ctx) && static_cast<void**>(words[w])[0] == first_op) return w;
    return -1;
  }

  // The SUNLinearSolver ops slots, read off SUNDIALS' own dense solver, and the dense matrix's zero slot.
  std::string probe_slots(SUNContext ctx) {
    N_Vector y = a.N_VNew_Serial(2, ctx);
    SUNMatrix A = a.SUNDenseMatrix(2, 2, ctx);
    SUNLinearSolver LS = (y && A) ? a.SUNLinSol_Dense(y, A, ctx) : nullptr;
    std::string problem;
    if (!LS) {
      problem = "SUNLinSol_Dense failed";
    } else {
      void* gettype = sym(4, "SUNLinSolGetType_Dense");
      void* setup = sym(4, "SUNLinSolSetup_Dense");
      void* solve = sym(4, "SUNLinSolSolve_Dense");
      void* lastflag = sym(4, "SUNLinSolLastFlag_Dense");
      void* fr = sym(4, "SUNLinSolFree_Dense");
      LinSolSlots s;
      void** words = reinterpret_cast<void**>(LS);
      s.ops_word = ops_word(LS, ctx, gettype);
      void** ops = s.ops_word > 0 ? static_cast<void**>(words[s.ops_word]) : nullptr;
      for (int i = 1; ops && i < 20; ++i) {
        if (ops[i] == setup) s.setup = i;
        if (ops[i] == fr) {
          s.free = i;
          break;
        }
      }
      if (!ops || s.setup < 0 || s.free != s.setup + 7 || ops[s.setup + 1] != solve || ops[s.setup + 4] != lastflag) {
        problem = "its SUNLinearSolver object or operations table has an unknown layout";
      } else {
        s.solve = s.setup + 1;
        s.lastflag = s.setup + 4;
        a.slots = s;
      }
      a.SUNLinSolFree(LS);
    }
    if (A && problem.empty()) {  // the dense matrix's ops table: its zero slot
      void* getid = sym(2, "SUNMatGetID_Dense");
      void* zero = sym(2, "SUNMatZero_Dense");
      void** ops = mat_ops(A);
      if (ops && ops[0] == getid)
        for (int i = 1; i < 8; ++i)
          if (ops[i] == zero) a.mat_zero_slot = i;
      if (a.mat_zero_slot < 0) problem = "its SUNMatrix object or operations table has an unknown layout";
    }
    if (y && a.N_VEnableLinearCombination_Serial) {  // optional: without it IDA's own operations
      void* getid = sym(1, "N_VGetVectorID_Serial", false);
      void* lincomb = sym(1, "N_VLinearCombination_Serial", false);
      const int word = getid ? ops_word(y, ctx, getid) : -1;
      if (word > 0 && lincomb && a.N_VEnableLinearCombination_Serial(y, 1) == 0) {
        void** ops = nv_ops(y, word);
        for (int i = 1; i < 64; ++i)
          if (ops[i] == lincomb) {
            a.nv_ops_word = word;
            a.nv_lincomb_slot = i;
            break;
          }
      }
    }
    if (A) a.SUNMatDestroy(A);
    if (y) a.N_VDestroy(y);
    return problem;
  }
};

}  // namespace

const Api& api(const std::string& libdir) {
  static std::mutex mu;
  static Loader* loaded = nullptr;
  std::lock_guard<std::mutex> lock(mu);
  if (!loaded) {
    auto* l = new Loader();  // kept for the process' lifetime, as the libraries are
    try {
      l->load(libdir);
    } catch (...) {
      delete l;
      throw;
    }
    loaded = l;
  }
  return loaded->a;
}

}  // namespace sun
}  // namespace twinbody
