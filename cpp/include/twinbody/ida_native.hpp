// The native IDA driver of the MBD path: SUNDIALS IDA (loaded at run time, sundials_api.hpp) calls
// the DaeSystem's residual and Jacobian directly, and the outputs of a whole stretch of the output
// grid are interpolated from IDA's history (IDAGetSolution, the interpolation IDA_NORMAL returns)
// straight into the caller's arrays. Python keeps driving (ida.py): consistent start, restarts,
// breakpoints, the singular-passage monitor's confirmation, Ctrl-C between calls, the Result.
//
// The driver reproduces, bit for bit, what scikit-sundae's IDA.step(tout, tstop=b) does per output
// (same options, same calls, same linear solver): it steps with IDA_ONE_STEP, and before each step
// emits every output the last step passed; IDA's step sequence does not depend on the return mode
// (the stop time clamps the step identically), and max_num_steps counts steps since the last
// output as IDA_NORMAL's per-call count does.
#pragma once
#include <chrono>
#include <limits>
#include <string>
#include <vector>

#include "dae_system.hpp"
#include "sundials_api.hpp"

namespace twinbody {

enum class LinearSolverKind : int { SundialsDense = 0, SuperLUMT = 1, EigenDense = 2, EigenSparse = 3, EigenSchur = 4 };

struct IdaOptions {
  double rtol = 1e-6;
  std::vector<double> atol;  // per component
  std::vector<double> id;    // 1 differential, 0 algebraic (used with suppress_alg)
  bool suppress_alg = false;  // leave the algebraic components (id 0) out of the error test
  int max_order = 5;
  long max_num_steps = 500;  // steps between two outputs
  double max_step = 0.0, min_step = 0.0;
  LinearSolverKind linear_solver = LinearSolverKind::SundialsDense;
  double dcj_lsetup = -1.0;                   // IDASetDeltaCjLSetup when >= 0 (IDA's default 0.25)
  double nonlin_conv_coef = -1.0;             // IDASetNonlinConvCoef when > 0 (IDA's default 0.33)
  double eta_max = -1.0;                      // IDASetEtaMax when > 0: the largest step growth (IDA's default 2)
  // IDASetDeltaCjLSetup from each (re)start until the step stops growing, when >= 0; then
  // dcj_lsetup (or IDA's 0.25): fewer Jacobians while the step doubles from IDA's tiny first one
  double startup_dcj = -1.0;
  double eta_min_fx = -1.0, eta_max_fx = -1.0;  // IDASetEtaFixedStepBounds when >= 0
  bool profile = false;  // time the residual, Jacobian, linear solver and outputs (benchmarks)
  bool one_pass_outputs = true;  // the outputs' interpolation in one pass (ida_lincomb.cpp; same bits)
};

// Where the time of advance() went (profile mode; seconds). "own" = total - the rest: IDA's own
// work (predictor, error test, vector operations) and the driver's loop.
struct IdaProfile {
  double total = 0, residual = 0, jacobian = 0, setup = 0, solve = 0, outputs = 0;
  long residual_calls = 0, jacobian_calls = 0, setup_calls = 0, solve_calls = 0, output_calls = 0;
  double clock_read = 0;  // seconds per read of the steady clock, measured here (what each timing adds)
};

struct IdaStats {  // IDA's counters, summed over restarts
  long steps = 0, residuals = 0, jacobians = 0, setups = 0, error_test_fails = 0, nonlin_iters = 0,
       nonlin_fails = 0;
  IdaStats& operator+=(const IdaStats& o);
};

class IdaNative {
 public:
  // status of advance(): >= 0 as below, < 0 IDA's failure flag (the state is then state())
  static constexpr int kDone = 0, kCandidate = 1, kBudget = 2;

  IdaNative(DaeSystem& sys, const IdaOptions& o, const std::string& libdir);
  ~IdaNative();
  IdaNative(const IdaNative&) = delete;
  IdaNative& operator=(const IdaNative&) = delete;

  // start, or restart after a discontinuity, at (t0, y0, yp0) with first step h0 (0: IDA's own
  // estimate; DaeSystem::initial_step); returns IDA's flag
  int init(double t0, const double* y0, const double* yp0, double h0);
  // restart at a breakpoint t where a drive law jumps (ida.py's _Stepping.restart): init() at
  // DaeSystem::restart_vectors(t, y_last) with first step h0 (h0 < 0: DaeSystem::initial_step's
  // estimate); returns IDA's flag
  int restart(double t, const double* y_last, double h0);
  // a new run on this driver (ida.py keeps a run's driver for the next run of the same compiled
  // scene and options): the next init() starts as a new driver's first one does (the stats and
  // the profile from zero, IDA re-initialized with the options set at the first)
  void begin_run();

  struct Advance {
    int k;           // the next output index
    int status;      // kDone (k == kend), kCandidate (the monitor flagged the last output), kBudget, < 0
    int candidate;   // the monitor's code (MinorSign::push) when status == kCandidate
    double t;        // IDA's time on return (the failure time when status < 0)
  };
  // Outputs grid[k], ..., grid[kend - 1] (all <= tstop), written to T[row], Y[row * n], YP[row *
  // yp_width], row, row + 1, ...: yp_width n the whole y', or the velocities' block nv alone (the
  // accelerations, what a run's rows keep: the rest of y' is half an MBD row's bytes, and first
  // touching them costs more than the interpolation here; last_yp() has the last output's whole
  // y'); after each output the monitor's push(depth) when monitor is set. Returns early after
  // budget_s seconds of wall time (kBudget) or at a monitor candidate. Call without the GIL:
  // nothing here touches Python.
  Advance advance(const double* grid, int k, int kend, double tstop, double* T, double* Y, double* YP, int yp_width,
                  long row, bool monitor, double depth, double budget_s);
  // y' at the last output advance() wrote with yp_width < n (of length n)
  const double* last_yp() const { return ypout_own_; }

  // IDA's current solution y(tn), y'(tn) (after a failure: where IDA stopped)
  void state(double* y, double* yp) const;
  IdaStats stats() const;
  const IdaProfile& profile() const { return prof_; }
  // what SUNDIALS said since the last init()/advance() (errors are captured, never printed)
  const std::string& message() const { return message_; }
  int n() const { return n_; }
  // SUNDIALS objects (context, vectors, matrix, linear solver, IDA memory) made by drivers and
  // not freed yet, over the process: 0 whenever no driver is alive (the leak test)
  static long live_objects();

 private:
  static int res_fn(double t, sun::N_Vector yy, sun::N_Vector yp, sun::N_Vector rr, void* self);
  static int jac_fn(double t, double cj, sun::N_Vector yy, sun::N_Vector yp, sun::N_Vector rr, sun::SUNMatrix J,
                    void* self, sun::N_Vector, sun::N_Vector, sun::N_Vector);
  static void err_fn(int line, const char* func, const char* file, const char* msg, int code, void* self,
                     sun::SUNContext);
  void check(int flag, const char* what);
  void make();     // the SUNDIALS objects (constructor)
  void release();  // free every SUNDIALS object made so far, in reverse order (destructor, failed constructor)
  // output row := y(tout), y'(tout) (more: another output follows before IDA's next step)
  void emit(double tout, double* T, double* Y, double* YP, int yp_width, long row, bool more);
  IdaStats raw_stats() const;  // since the last (re)initialization

  const sun::Api& a_;
  DaeSystem& sys_;
  std::vector<double> restart_y_, restart_yp_;  // restart()'s y, y'
  IdaOptions o_;
  int n_ = 0;
  bool sparse_ = false;
  bool zero_pattern_ = false;
  bool startup_ = false;  // startup_dcj in force: the step has grown at every step since the (re)start
  double h_last_ = 0.0;
  int startup_steps_ = 0;  // J's zeroing: the Jacobian's pattern in jac_fn, not IDA's SUNMatZero
  bool initialized_ = false;
  bool new_run_ = false;  // begin_run() since the last init(): IDAReInit's counters are the last run's
  long steps_since_output_ = 0;
  std::string message_;
  IdaStats before_;  // of the segments before the last restart
  IdaProfile prof_;
  void* ls_setup_ = nullptr;  // the linear solver's own setup and solve (profile mode wraps them)
  void* ls_solve_ = nullptr;
  static int keep_zero(sun::SUNMatrix);  // J's zero operation when zero_pattern_
  static int prof_setup(sun::SUNLinearSolver S, sun::SUNMatrix A);
  static int prof_solve(sun::SUNLinearSolver S, sun::SUNMatrix A, sun::N_Vector x, sun::N_Vector b, double tol);
  // SUNDIALS objects, freed in reverse order by release() on every path out: the destructor, or a
  // constructor that throws part-way (a destructor does not run then)
  sun::SUNContext ctx_ = nullptr;
  sun::N_Vector yy_ = nullptr, yp_ = nullptr, atol_ = nullptr, id_ = nullptr, yout_ = nullptr, ypout_ = nullptr;
  double *yout_own_ = nullptr, *ypout_own_ = nullptr;
  // rows of accelerations: an output with another one before IDA's next step interpolates the
  // velocities' block of y' alone (part_yp_: the one-pass combination is installed); yp_part_t_
  // its time while last_yp() is not whole yet (whole_last_yp() on the ways out after it), else NaN
  bool part_yp_ = false;
  double yp_part_t_ = std::numeric_limits<double>::quiet_NaN();
  void whole_last_yp();
  sun::SUNMatrix J_ = nullptr;
  sun::SUNLinearSolver LS_ = nullptr;
  void* mem_ = nullptr;
};

}  // namespace twinbody
