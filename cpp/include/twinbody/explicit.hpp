// The FE path's stepper (paper, eqs. 1, 2, 6, 7): joints as penalty spring-dampers
// (penalty.hpp: lambda = kp e + cp e_dot per row, eq. 6 on point-coincidence groups; force -G^T lambda),
// bodies advanced by the central-difference scheme with half-step velocities and lumped masses:
//
//   v_{n+1/2} = v_{n-1/2} + dt M^-1 F_n      kick  (planar: I w' = T; spatial: the applied torque only)
//   q_{n+1}   = q_n + dt v_{n+1/2}           drift (spatial: NO_SQUISH, exact rotations 1, 2, 3, 2, 1)
//   F_{n+1}   = F(t_{n+1}, q_{n+1}, v)       penalty dampers see v_{n+1/2}, physical dampers and state
//                                            laws the predicted v~_{n+1} = v_{n+1/2} + dt/2 M^-1 F_n
//
// Outputs: v_n = (v_{n-1/2} + v_{n+1/2}) / 2; drive work W += dt F_drive,n . v_n, dissipation
// D -= dt F_damp,n . v_n; drive laws at their mean over the kick where a segment boundary falls in
// it (KickLaws). The run stops on separation, energy growth, runaway, damper injection, penalty
// dissipation or a non-finite state (ExStatus). The whole scheme, its start, the penalties that follow
// the effective masses, the instability criteria and the measurements behind each choice:
// docs/fe-path.md.
#pragma once
#include <cmath>
#include <cstdint>
#include <memory>
#include <vector>

#include "kernels.hpp"

namespace twinbody {

enum class ExStatus : int { Ok = 0, Separation = 1, Energy = 2, NotFinite = 3, Dissipation = 4, Injection = 5 };

// What an output row holds besides q, v, a, lambda, e.
struct ExTotals {
  double work = 0, dissipated = 0, penalty_energy = 0, kinetic = 0, potential = 0;
  // the largest joint reaction |F| (over the scene's joints, F the translational force of a
  // joint's penalty on its body, reaction_force's norm): for the accuracy check's energy scale
  double reaction = 0;
  // for the instability checks only: the shadow kinetic energy 1/2 v_{n-1/2} . M v_{n+1/2}
  // (= K(v_n) - dt^2/8 a_n . M a_n; with it K + V is exactly conserved by the scheme for linear
  // springs, also near the stability limit where K(v_n) + V swings by 1 / (1 - (omega dt / 2)^2)),
  // and the gravity part of the potential
  double kinetic_shadow = 0, gravity = 0;
};

// Drive law values as the kicks apply them (header comment): the mean over the kick interval
// [t - h, t + h] where a segment boundary falls inside, else the value at t. Outputs: in left
// mode the mean over [t - h, t] (v_n is half a kick after v_{n-1/2}: v_n and the work up to t_n
// are those of the first half of the kick), in right mode over [t, t + h] (a_n: the right limit
// at a jump, as the MBD path and the drive outputs report it).
// Segments whose program is affine in t (constants, a t + b: found once by running the program on
// affine forms) are evaluated as a + b t, the others by the law's interpreter.
class KickLaws {
 public:
  void init(const std::vector<TimeLaw>& laws);
  void rewind();
  // law i (i < 0: 0) at step time t, half step h; inline: the common case (no boundary inside)
  double value(int i, double t, double h) {
    if (i < 0) return 0.0;
    if (mode_ == Mode::Right) return right_mean(i, t, h);
    const double lo = t - h, hi = left_ ? t : t + h;
    Cursor& c = cur_[i];
    if (!(lo >= c.t_prev && lo < c.t_next)) seek(i, lo);
    const bool split = left_ ? c.t_next <= hi : c.t_next < hi;
    if (split) return mean(i, lo, hi);
    const Seg& s = segs_[c.seg0 + c.k - 1];  // T0[k-1] <= lo < t < T0[k]: segment k-1 holds t
    return s.affine ? s.a + s.b * t : (*laws_)[i].eval_segment(c.k - 1, t);
  }
  // no segment boundary of any law inside the kick interval [t - h, t + h): the kick, left and
  // right modes then give every law's value at t (ExplicitStepper::record needs one evaluation)
  bool smooth(double t, double h) {
    const double lo = t - h, hi = t + h;
    for (size_t i = 0; i < cur_.size(); ++i) {
      Cursor& c = cur_[i];
      if (!(lo >= c.t_prev && lo < c.t_next)) seek(static_cast<int>(i), lo);
      if (c.t_next < hi) return false;
    }
    return true;
  }
  enum class Mode { Kick, Left, Right };
  void set_mode(Mode m) {
    mode_ = m;
    left_ = m == Mode::Left;
  }

 private:
  struct Seg {
    bool affine = false;
    double a = 0, b = 0;
  };
  struct Cursor {
    int k = 1;     // the first boundary after the interval start
    int seg0 = 0;  // the law's first segment in segs_
    double t_prev = -HUGE_VAL, t_next = HUGE_VAL;  // boundaries k-1 (or -inf) and k (or +inf)
  };
  void seek(int i, double lo);
  double mean(int i, double lo, double hi) const;  // boundaries inside (lo, hi)
  double right_mean(int i, double t, double h) const;
  const std::vector<TimeLaw>* laws_ = nullptr;
  std::vector<Cursor> cur_;
  std::vector<Seg> segs_;
  bool left_ = false;
  Mode mode_ = Mode::Kick;
};

// The stepper's interface (explicit_stepper.hpp: one implementation, FeStepper<Kind>, templated on the
// body kind, explicit_kinds.hpp; make_explicit_stepper picks it from the model's dimension).
class ExplicitStepper {
 public:
  static constexpr int kCheckEvery = 256;
  static constexpr double kRunaway = 1e3;
  virtual ~ExplicitStepper() = default;

  // Penalty parameters per row (kp, cp, offset c: nc each); generic = route every joint through
  // eval_joints() and its G blocks instead of the specialised loops.
  virtual void set_penalty(const double* kp, const double* cp, const double* offset, bool generic) = 0;
  virtual void set_limits(double max_separation, double energy_growth, double direction_floor, double max_angle,
                          double max_dissipation, double energy_floor) = 0;
  // penalties follow the effective masses (header comment); takes effect at the next reset()
  virtual void set_follow(bool follow, double threshold) = 0;
  // the kp, cp in use (per row; they differ from set_penalty's when following)
  virtual const std::vector<double>& kp() const = 0;
  virtual const std::vector<double>& cp() const = 0;
  // (t0, q0, v0, dt) => F_0, v_{-1/2}; resets counters and energy integrals
  virtual void reset(double t0, const double* q, const double* v, double dt) = 0;
  // advance up to nsteps steps; returns the number done (fewer when the run went unstable)
  virtual long advance(long nsteps) = 0;
  // the state at the current step n: q_n, v_n, a_n, lambda_n, e_n (any pointer may be null)
  virtual ExTotals record(double* q, double* v, double* a, double* lam, double* e) = 0;

  virtual double time() const = 0;
  virtual long step_count() const = 0;
  virtual double dt() const = 0;
  virtual ExStatus status() const = 0;
  virtual int fail_joint() const = 0;  // joint with the largest deflection at failure
  virtual double fail_value() const = 0;
  virtual double energy_balance() = 0;  // K(v_n) + V + V_pen - W + D at the current step
  // after recording an output (its totals, q_n, v_n): finiteness and the energy checks, so that a
  // run of any length is checked at every output (the last one included), not only every
  // kCheckEvery steps; sets status() as the step loop does
  virtual void check_output(const ExTotals& t, const double* q, const double* v) = 0;
  virtual const Model& model() const = 0;
  // input k := value from the current step on: F_n again, so that the next kick applies it (a
  // zero-order hold from t_n; the work of the kick before is unchanged)
  virtual void set_input(int k, double value) = 0;
  // The whole state that stepping changes (explicit_state.cpp): bodies with their half-step
  // velocities and forces F_n, the penalties in use (following the masses), the energy integrals,
  // the step count, the check references and status, as doubles; restore() after a reset() with
  // the same model, penalties, limits and dt continues bit for bit as the stepper it came from.
  virtual std::vector<double> snapshot() const = 0;
  virtual void restore(const double* s, size_t n) = 0;
};

// the stepper of the model's body kind (planar or spatial)
std::unique_ptr<ExplicitStepper> make_explicit_stepper(const Model& m);

// (t, q, v, kp, cp, offsets: per row) => the linearized model at that state, as triplets in
// velocity coordinates: K = -dF/dq (penalty G^T kp G plus the geometric term d(G^T lambda)/dq,
// springs and point forces from add_force_jacobian) and C = -dF/dv (penalty G^T cp G: the
// isotropic bound of the eq. 6 damping, which acts only along d_hat; spring dampers). Spatial
// bodies: q-derivatives along (dr_W, dtheta_B), R <- R exp([dtheta_B]x), the coordinates whose
// rates are the velocities (rdot_W, w_B), so that M = diag(m, J) (explicit_linearize.cpp).
struct Triplets {
  std::vector<int> r, c;
  std::vector<double> v;
  void add(int row, int col, double val) {
    r.push_back(row);
    c.push_back(col);
    v.push_back(val);
  }
};
void penalty_linearization(const Model& m, Data& d, double t, const double* q, const double* v, const double* kp,
                           const double* cp, const double* offset, Triplets& K, Triplets& C);

// (q) => per joint W_j = sum_k G_k M_k^-1 G_k^T (rows x rows, row-major, concatenated) and per
// spring w_s = G_s M^-1 G_s^T along the spring (inverse effective masses; spatial: full J^-1)
void inverse_effective_masses(const Model& m, Data& d, const double* q, std::vector<double>& W,
                              std::vector<double>& ws);
// inverse_effective_masses' W split into its per-joint blocks W_j (rows_j x rows_j each, copies)
std::vector<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> joint_blocks(
    const Model& m, const std::vector<double>& W);

// A motion's penalty row is a spring kp e^2 / 2 on its joint coordinate, e = c(q) - L(t) - offset,
// whose anchor moves with the law: the anchor feeds it the power -kp e L'(t) (d/dt of the spring's
// energy at fixed q; its damper's part is counted with the bodies' as penalty damping), summed
// into anchor_power_ and integrated with the drives' power (F_n . v_n per kick).
inline double anchor_power(const Model& m, const JointDef& def, double kp, double e, double t) {
  return -kp * e * m.law(static_cast<int>(def.par[1]), t);
}

}  // namespace twinbody
