// The native IDA driver (ida_native.hpp).
#include "twinbody/ida_native.hpp"

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <stdexcept>

#include "twinbody/linsol_eigen.hpp"

namespace twinbody {

using namespace sun;

namespace {
using Clock = std::chrono::steady_clock;
double since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }
thread_local IdaNative* profiled = nullptr;  // the driver whose advance() runs on this thread (profile mode)
std::atomic<long> live{0};  // SUNDIALS objects made and not freed (IdaNative::live_objects)
// a SUNDIALS constructor's result, counted when it is an object
template <class T>
T counted(T obj) {
  if (obj) ++live;
  return obj;
}
}  // namespace

long IdaNative::live_objects() { return live.load(); }

IdaNative::IdaNative(DaeSystem& sys, const IdaOptions& o, const std::string& libdir)
    : a_(api(libdir)), sys_(sys), o_(o), n_(sys.layout.n) {
  if (static_cast<int>(o_.atol.size()) != n_) throw std::invalid_argument("IdaNative: atol must have one entry per unknown");
  if (!o_.id.empty() && static_cast<int>(o_.id.size()) != n_)
    throw std::invalid_argument("IdaNative: id must have one entry per unknown");
  sparse_ = o_.linear_solver == LinearSolverKind::SuperLUMT || o_.linear_solver == LinearSolverKind::EigenSparse;
  if (o_.linear_solver == LinearSolverKind::SuperLUMT && !a_.SUNLinSol_SuperLUMT)
    throw std::runtime_error("the SUNDIALS in " + a_.libdir + " has no SuperLU_MT solver");
  if ((sparse_ || o_.linear_solver == LinearSolverKind::EigenSchur) && sys_.colptr.empty()) sys_.analyse_sparsity();
  try {  // no destructor runs for a constructor that throws: free what was made
    make();
  } catch (...) {
    release();
    throw;
  }
}

void IdaNative::make() {
  const int flag = a_.SUNContext_Create(0, &ctx_);
  if (ctx_) ++live;
  check(flag, "SUNContext_Create");
  a_.SUNContext_ClearErrHandlers(ctx_);
  a_.SUNContext_PushErrHandler(ctx_, &IdaNative::err_fn, this);
  yy_ = counted(a_.N_VNew_Serial(n_, ctx_));
  yp_ = counted(a_.N_VNew_Serial(n_, ctx_));
  atol_ = counted(a_.N_VNew_Serial(n_, ctx_));
  id_ = counted(a_.N_VNew_Serial(n_, ctx_));
  yout_ = counted(a_.N_VNew_Serial(n_, ctx_));
  ypout_ = counted(a_.N_VNew_Serial(n_, ctx_));
  if (!yy_ || !yp_ || !atol_ || !id_ || !yout_ || !ypout_) throw std::runtime_error("N_VNew_Serial failed");
  if (o_.one_pass_outputs) {  // the outputs' interpolation in one pass (ida_lincomb.cpp); IDA's own vectors keep theirs
    sun::use_lincomb(a_, yout_);
    part_yp_ = sun::use_lincomb(a_, ypout_);
  }
  yout_own_ = a_.N_VGetArrayPointer(yout_);
  ypout_own_ = a_.N_VGetArrayPointer(ypout_);
  std::copy(o_.atol.begin(), o_.atol.end(), a_.N_VGetArrayPointer(atol_));
  double* id = a_.N_VGetArrayPointer(id_);
  if (o_.id.empty())
    std::fill(id, id + n_, 1.0);
  else
    std::copy(o_.id.begin(), o_.id.end(), id);
  if (sparse_) {
    J_ = counted(a_.SUNSparseMatrix(n_, n_, static_cast<int>(sys_.rowind.size()), CSC_MAT, ctx_));
  } else {
    J_ = counted(a_.SUNDenseMatrix(n_, n_, ctx_));
  }
  if (!J_) throw std::runtime_error("creating the SUNDIALS matrix failed");
  // Our dense solvers read J without overwriting it, and the Jacobian writes only its recorded
  // pattern: J is zeroed once here and the Jacobian function zeroes the pattern, instead of IDA
  // zeroing all n^2 entries before each Jacobian (SUNMatZero: 25 k instructions on the robot's 56)
  zero_pattern_ = o_.linear_solver == LinearSolverKind::EigenSchur;
  if (zero_pattern_) {
    std::fill(a_.SUNDenseMatrix_Data(J_), a_.SUNDenseMatrix_Data(J_) + static_cast<long>(n_) * n_, 0.0);
    sun::mat_ops(J_)[a_.mat_zero_slot] = reinterpret_cast<void*>(&IdaNative::keep_zero);
  }
  switch (o_.linear_solver) {
    case LinearSolverKind::SundialsDense:
      LS_ = a_.SUNLinSol_Dense(yy_, J_, ctx_);
      break;
    case LinearSolverKind::SuperLUMT:
      LS_ = a_.SUNLinSol_SuperLUMT(yy_, J_, 1, ctx_);
      break;
    case LinearSolverKind::EigenDense:
      LS_ = make_eigen_linsol(a_, ctx_, n_, nullptr, nullptr);
      break;
    case LinearSolverKind::EigenSparse:
      LS_ = make_eigen_linsol(a_, ctx_, n_, &sys_.colptr, &sys_.rowind);
      break;
    case LinearSolverKind::EigenSchur:
      LS_ = make_eigen_schur_linsol(a_, ctx_, n_, sys_.kinematic_unknowns(), sys_.colptr, sys_.rowind);
      break;
  }
  if (!LS_) throw std::runtime_error("creating the linear solver failed: " + message_);
  ++live;
  if (o_.profile) {  // wrap the solver's setup and solve with timers
    void** ops = ls_ops(LS_, a_.slots);
    ls_setup_ = ops[a_.slots.setup];
    ls_solve_ = ops[a_.slots.solve];
    ops[a_.slots.setup] = reinterpret_cast<void*>(&IdaNative::prof_setup);
    ops[a_.slots.solve] = reinterpret_cast<void*>(&IdaNative::prof_solve);
    constexpr int kReads = 20000;  // the cost of one read, for the benchmark to subtract
    const auto t0 = Clock::now();
    Clock::time_point t = t0;
    for (int i = 0; i < kReads; ++i) t = Clock::now();
    prof_.clock_read = std::chrono::duration<double>(t - t0).count() / kReads;
  }
  mem_ = counted(a_.IDACreate(ctx_));
  if (!mem_) throw std::runtime_error("IDACreate failed: " + message_);
  check(a_.IDASetUserData(mem_, this), "IDASetUserData");
}

IdaNative::~IdaNative() { release(); }

void IdaNative::release() {
  if (mem_) a_.IDAFree(&mem_), --live;
  if (LS_) a_.SUNLinSolFree(LS_), --live;
  LS_ = nullptr;
  if (J_) a_.SUNMatDestroy(J_), --live;
  J_ = nullptr;
  if (yout_) a_.N_VSetArrayPointer(yout_own_, yout_);  // it may point into a caller's array
  if (ypout_) a_.N_VSetArrayPointer(ypout_own_, ypout_);
  for (N_Vector* v : {&yy_, &yp_, &atol_, &id_, &yout_, &ypout_})
    if (*v) a_.N_VDestroy(*v), *v = nullptr, --live;
  if (ctx_) a_.SUNContext_Free(&ctx_), --live;
  ctx_ = nullptr;
}

void IdaNative::check(int flag, const char* what) {
  if (flag < 0) throw std::runtime_error(std::string(what) + " failed (flag " + std::to_string(flag) + ")" +
                                         (message_.empty() ? "" : ": " + message_));
}

void IdaNative::err_fn(int, const char* func, const char*, const char* msg, int code, void* self, SUNContext) {
  // never throws, never prints: the text goes into the SolverError the caller raises
  auto* s = static_cast<IdaNative*>(self);
  try {
    if (!s->message_.empty()) s->message_ += "; ";
    s->message_ += std::string(func ? func : "?") + ": " + (msg ? msg : "") + " (" + std::to_string(code) + ")";
  } catch (...) {
  }
}

int IdaNative::prof_setup(SUNLinearSolver S, SUNMatrix A) {
  IdaNative* s = profiled;
  const auto t0 = Clock::now();
  const int flag = reinterpret_cast<int (*)(SUNLinearSolver, SUNMatrix)>(s->ls_setup_)(S, A);
  s->prof_.setup += since(t0);
  ++s->prof_.setup_calls;
  return flag;
}

int IdaNative::prof_solve(SUNLinearSolver S, SUNMatrix A, N_Vector x, N_Vector b, double tol) {
  IdaNative* s = profiled;
  const auto t0 = Clock::now();
  const int flag =
      reinterpret_cast<int (*)(SUNLinearSolver, SUNMatrix, N_Vector, N_Vector, double)>(s->ls_solve_)(S, A, x, b, tol);
  s->prof_.solve += since(t0);
  ++s->prof_.solve_calls;
  return flag;
}

int IdaNative::keep_zero(SUNMatrix) { return 0; }

int IdaNative::res_fn(double t, N_Vector yy, N_Vector yp, N_Vector rr, void* self) {
  auto* s = static_cast<IdaNative*>(self);
  try {
    if (s->o_.profile) {
      const auto t0 = Clock::now();
      s->sys_.residual(t, s->a_.N_VGetArrayPointer(yy), s->a_.N_VGetArrayPointer(yp), s->a_.N_VGetArrayPointer(rr));
      s->prof_.residual += since(t0);
      ++s->prof_.residual_calls;
      return 0;
    }
    s->sys_.residual(t, s->a_.N_VGetArrayPointer(yy), s->a_.N_VGetArrayPointer(yp), s->a_.N_VGetArrayPointer(rr));
    return 0;
  } catch (const std::exception& e) {
    s->message_ += std::string("residual: ") + e.what();
  } catch (...) {
    s->message_ += "residual: unknown C++ exception";
  }
  return -1;
}

int IdaNative::jac_fn(double t, double cj, N_Vector yy, N_Vector yp, N_Vector, SUNMatrix J, void* self, N_Vector,
                      N_Vector, N_Vector) {
  auto* s = static_cast<IdaNative*>(self);
  const auto t0 = Clock::now();
  try {
    const double* y = s->a_.N_VGetArrayPointer(yy);
    const double* ypd = s->a_.N_VGetArrayPointer(yp);
    if (!s->sparse_) {  // IDA has zeroed J, or (zero_pattern_) its pattern is zeroed here
      double* Jd = s->a_.SUNDenseMatrix_Data(J);
      if (s->zero_pattern_) {
        const DaeSystem& d = s->sys_;
        for (int c = 0; c < s->n_; ++c) {
          double* col = Jd + static_cast<long>(c) * s->n_;
          for (int p = d.colptr[c]; p < d.colptr[c + 1]; ++p) col[d.rowind[p]] = 0.0;
        }
      }
      DenseColAcc acc{Jd, s->n_};
      s->sys_.jacobian(t, y, ypd, cj, acc);
    } else {  // IDA has zeroed J, pattern included: write the fixed pattern, then the values
      DaeSystem& d = s->sys_;
      std::copy(d.colptr.begin(), d.colptr.end(), s->a_.SUNSparseMatrix_IndexPointers(J));
      std::copy(d.rowind.begin(), d.rowind.end(), s->a_.SUNSparseMatrix_IndexValues(J));
      SparseAcc acc{d.colptr.data(), d.rowind.data(), s->a_.SUNSparseMatrix_Data(J)};
      d.jacobian(t, y, ypd, cj, acc);
    }
    if (s->o_.profile) {
      s->prof_.jacobian += since(t0);
      ++s->prof_.jacobian_calls;
    }
    return 0;
  } catch (const std::exception& e) {
    s->message_ += std::string("Jacobian: ") + e.what();
  } catch (...) {
    s->message_ += "Jacobian: unknown C++ exception";
  }
  return -1;
}

int IdaNative::init(double t0, const double* y0, const double* yp0, double h0) {
  message_.clear();
  std::copy(y0, y0 + n_, a_.N_VGetArrayPointer(yy_));
  std::copy(yp0, yp0 + n_, a_.N_VGetArrayPointer(yp_));
  steps_since_output_ = 0;
  if (initialized_) {  // IDAReInit zeroes IDA's counters
    if (!new_run_) before_ += raw_stats();
    new_run_ = false;
    check(a_.IDASetInitStep(mem_, h0), "IDASetInitStep");
    return a_.IDAReInit(mem_, t0, yy_, yp_);
  }
  // the calls and their order of scikit-sundae's IDA._setup
  int flag = a_.IDAInit(mem_, &IdaNative::res_fn, t0, yy_, yp_);
  if (flag < 0) return flag;
  initialized_ = true;
  check(a_.IDASVtolerances(mem_, o_.rtol, atol_), "IDASVtolerances");
  check(a_.IDASetLinearSolver(mem_, LS_, J_), "IDASetLinearSolver");
  check(a_.IDASetJacFn(mem_, &IdaNative::jac_fn), "IDASetJacFn");
  check(a_.IDASetMaxNonlinIters(mem_, 4), "IDASetMaxNonlinIters");
  check(a_.IDASetMaxConvFails(mem_, 10), "IDASetMaxConvFails");
  check(a_.IDASetId(mem_, id_), "IDASetId");
  if (o_.suppress_alg) check(a_.IDASetSuppressAlg(mem_, 1), "IDASetSuppressAlg");
  check(a_.IDASetInitStep(mem_, h0), "IDASetInitStep");
  check(a_.IDASetMinStep(mem_, o_.min_step), "IDASetMinStep");
  check(a_.IDASetMaxStep(mem_, o_.max_step), "IDASetMaxStep");
  check(a_.IDASetMaxOrd(mem_, o_.max_order), "IDASetMaxOrd");
  check(a_.IDASetMaxNumSteps(mem_, o_.max_num_steps), "IDASetMaxNumSteps");
  if (o_.dcj_lsetup >= 0.0) check(a_.IDASetDeltaCjLSetup(mem_, o_.dcj_lsetup), "IDASetDeltaCjLSetup");
  if (o_.nonlin_conv_coef > 0.0)
    check(a_.IDASetNonlinConvCoef(mem_, o_.nonlin_conv_coef), "IDASetNonlinConvCoef");
  if (o_.eta_max > 0.0) check(a_.IDASetEtaMax(mem_, o_.eta_max), "IDASetEtaMax");
  startup_ = o_.startup_dcj >= 0.0;
  h_last_ = 0.0;
  startup_steps_ = 0;
  if (startup_) check(a_.IDASetDeltaCjLSetup(mem_, o_.startup_dcj), "IDASetDeltaCjLSetup");
  if (o_.eta_min_fx >= 0.0 || o_.eta_max_fx >= 0.0)
    check(a_.IDASetEtaFixedStepBounds(mem_, std::max(o_.eta_min_fx, 0.0), std::max(o_.eta_max_fx, 0.0)),
          "IDASetEtaFixedStepBounds");
  return flag;
}

void IdaNative::begin_run() {
  before_ = IdaStats{};
  new_run_ = initialized_;
  const double clock_read = prof_.clock_read;
  prof_ = IdaProfile{};
  prof_.clock_read = clock_read;
  message_.clear();
  a_.N_VSetArrayPointer(yout_own_, yout_);  // (the last run's rows)
  a_.N_VSetArrayPointer(ypout_own_, ypout_);
  yp_part_t_ = std::numeric_limits<double>::quiet_NaN();
  startup_ = o_.startup_dcj >= 0.0;  // the start-up's Jacobian rule, as the first init() sets it
  h_last_ = 0.0;
  startup_steps_ = 0;
  if (initialized_ && startup_) check(a_.IDASetDeltaCjLSetup(mem_, o_.startup_dcj), "IDASetDeltaCjLSetup");
  if (o_.linear_solver == LinearSolverKind::EigenSparse || o_.linear_solver == LinearSolverKind::EigenSchur)
    forget_eigen_factorization(LS_);  // (its pivots are the last run's)
}

int IdaNative::restart(double t, const double* y_last, double h0) {
  restart_y_.resize(n_);
  restart_yp_.resize(n_);
  sys_.restart_vectors(t, y_last, restart_y_.data(), restart_yp_.data());
  if (h0 < 0.0) h0 = sys_.initial_step(t, restart_y_.data(), restart_yp_.data(), o_.rtol, o_.atol.data());
  return init(t, restart_y_.data(), restart_yp_.data(), h0);
}

void IdaNative::emit(double tout, double* T, double* Y, double* YP, int yp_width, long row, bool more) {
  a_.N_VSetArrayPointer(Y + row * n_, yout_);
  if (yp_width == n_) {
    a_.N_VSetArrayPointer(YP + row * n_, ypout_);
    a_.IDAGetSolution(mem_, tout, yout_, ypout_);
  } else if (more && part_yp_) {  // the velocities' block of y' alone, into the row (ida_lincomb.cpp)
    const int iv = sys_.layout.iv;
    sun::lincomb_range(ypout_, iv, iv + yp_width, YP + row * yp_width);
    a_.IDAGetSolution(mem_, tout, yout_, ypout_);
    sun::lincomb_range(nullptr, 0, 0, nullptr);
    yp_part_t_ = tout;
  } else {  // ypout_ keeps its own array: the whole y' (last_yp), its velocities' block into the row
    a_.IDAGetSolution(mem_, tout, yout_, ypout_);
    std::copy(ypout_own_ + sys_.layout.iv, ypout_own_ + sys_.layout.iv + yp_width, YP + row * yp_width);
    yp_part_t_ = std::numeric_limits<double>::quiet_NaN();
  }
  T[row] = tout;
}

void IdaNative::whole_last_yp() {
  if (yp_part_t_ != yp_part_t_) return;  // (NaN: last_yp is whole)
  a_.N_VSetArrayPointer(yout_own_, yout_);  // (y again, into the driver's own array)
  a_.IDAGetSolution(mem_, yp_part_t_, yout_, ypout_);
  yp_part_t_ = std::numeric_limits<double>::quiet_NaN();
}

IdaNative::Advance IdaNative::advance(const double* grid, int k, int kend, double tstop, double* T, double* Y,
                                      double* YP, int yp_width, long row, bool monitor, double depth, double budget_s) {
  message_.clear();
  if (yp_width != n_ && yp_width != sys_.model.nv) throw std::invalid_argument("advance: y' rows of n or nv");
  a_.N_VSetArrayPointer(ypout_own_, ypout_);  // (a whole-row call before may have left it on a row)
  const auto t_start = Clock::now();
  const auto over = [&] { return since(t_start) > budget_s; };
  struct Total {  // profile mode: the wall time of this call, on every way out
    IdaNative* s;
    Clock::time_point t0;
    ~Total() {
      if (s) s->prof_.total += since(t0);
      profiled = nullptr;
    }
  } total{o_.profile ? this : nullptr, t_start};
  if (o_.profile) profiled = this;
  double tn = 0.0;
  a_.IDAGetCurrentTime(mem_, &tn);
  int flag = a_.IDASetStopTime(mem_, tstop);
  if (flag < 0) return {k, flag, 0, tn};
  MinorSign* minor = monitor ? sys_.minor.get() : nullptr;
  const int iq = sys_.layout.iq;
  int outputs = 0;
  while (k < kend) {
    const double tout = grid[k];
    if (tn >= tout) {  // the last step passed tout: interpolate (what IDA_NORMAL returns there)
      const auto t_out = o_.profile ? Clock::now() : t_start;
      // another output before IDA's next step: this one's y' may be partial (emit), the monitor
      // may defer it (MinorSign::push)
      const bool more = k + 1 < kend && grid[k + 1] <= tn;
      emit(tout, T, Y, YP, yp_width, row, more);
      steps_since_output_ = 0;
      ++k;
      const int code = minor ? minor->push(tout, Y + row * n_ + iq, depth, more) : 0;
      if (o_.profile) {
        prof_.outputs += since(t_out);
        ++prof_.output_calls;
      }
      if (code) {
        whole_last_yp();
        return {k, kCandidate, code, tn};
      }
      ++row;
      if ((++outputs & 31) == 0 && over()) {
        whole_last_yp();
        const int late = minor ? minor->flush(depth) : 0;  // its deferred outputs point into Y
        return {k, late ? kCandidate : kBudget, late, tn};
      }
      continue;
    }
    if (steps_since_output_ >= o_.max_num_steps) {  // IDA_NORMAL's per-call limit
      char buf[200];
      std::snprintf(buf, sizeof(buf),
                    "IDASolve: At t = %g, max_num_steps = %ld steps taken since the last output before reaching tout "
                    "= %g.",
                    tn, o_.max_num_steps, tout);
      message_ = buf;
      return {k, IDA_TOO_MUCH_WORK, 0, tn};
    }
    double tret = tn;
    flag = a_.IDASolve(mem_, tout, &tret, yy_, yp_, IDA_ONE_STEP);
    if (flag < 0) return {k, flag, 0, tret};
    ++steps_since_output_;
    a_.IDAGetCurrentTime(mem_, &tn);
    if (startup_) {  // the start-up ends with the first step not longer than the one before (IDA's
      // second step repeats its first: then doubling)
      double h = 0.0;
      a_.IDAGetLastStep(mem_, &h);
      ++startup_steps_;
      if (std::abs(h) < h_last_ || (startup_steps_ > 2 && std::abs(h) <= h_last_)) {
        startup_ = false;
        a_.IDASetDeltaCjLSetup(mem_, o_.dcj_lsetup >= 0.0 ? o_.dcj_lsetup : 0.25);
      } else {
        h_last_ = std::abs(h);
      }
    }
    if (over()) return {k, kBudget, 0, tn};
  }
  return {k, kDone, 0, tn};
}

void IdaNative::state(double* y, double* yp) const {
  const double* a = a_.N_VGetArrayPointer(yy_);
  const double* b = a_.N_VGetArrayPointer(yp_);
  std::copy(a, a + n_, y);
  std::copy(b, b + n_, yp);
}

IdaStats& IdaStats::operator+=(const IdaStats& o) {
  steps += o.steps;
  residuals += o.residuals;
  jacobians += o.jacobians;
  setups += o.setups;
  error_test_fails += o.error_test_fails;
  nonlin_iters += o.nonlin_iters;
  nonlin_fails += o.nonlin_fails;
  return *this;
}

IdaStats IdaNative::stats() const {
  IdaStats s = before_;
  s += raw_stats();
  return s;
}

IdaStats IdaNative::raw_stats() const {
  IdaStats s;
  a_.IDAGetNumSteps(mem_, &s.steps);
  a_.IDAGetNumResEvals(mem_, &s.residuals);
  a_.IDAGetNumJacEvals(mem_, &s.jacobians);
  a_.IDAGetNumLinSolvSetups(mem_, &s.setups);
  a_.IDAGetNumErrTestFails(mem_, &s.error_test_fails);
  a_.IDAGetNumNonlinSolvIters(mem_, &s.nonlin_iters);
  a_.IDAGetNumNonlinSolvConvFails(mem_, &s.nonlin_fails);
  return s;
}

}  // namespace twinbody
