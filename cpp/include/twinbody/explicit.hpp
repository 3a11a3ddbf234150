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
#include <vector>

#include "kernels.hpp"

namespace twinbody {

// One body as the stepper holds it (AoS, one cache line pair per body). Ground: a slot with zero
// inverse mass and inertia after the bodies, so that the loops need no branches.
struct ExBody {
  double x = 0, y = 0, th = 0;     // q_n
  double vx = 0, vy = 0, w = 0;    // v_{n-1/2} (after the kick: v_{n+1/2})
  double pvx = 0, pvy = 0, pw = 0; // predicted v_n = v_{n-1/2} + dt/2 a_{n-1} (physical dampers)
  double c = 1, s = 0;             // cos, sin of th
  double fx = 0, fy = 0, tq = 0;   // F_n, total (world force, torque)
  double dfx = 0, dfy = 0, dtq = 0;  // damper part of F_n (penalty and spring dampers)
  double pfx = 0, pfy = 0, ptq = 0;  // drive part of F_n (torques, point forces)
  double im = 0, iI = 0;           // 1/m, 1/I (ground slot: 0)
  double gx = 0, gy = 0;           // m g
};

// A spatial body (principal frame; see the header comment). Forces and torques are accumulated in
// the world frame, torques about the centre of mass; the kick takes them to the body frame.
struct ExBody3 {
  double r[3] = {0, 0, 0}, v[3] = {0, 0, 0};  // q_n, v_{n-1/2}
  double pv[3] = {0, 0, 0}, pwW[3] = {0, 0, 0};  // predicted v_n, world w_n (physical dampers)
  double dp[3] = {0, 0, 0};                   // dt/2 R^T T_{n-1}: the predictor's angular momentum step
  double e[4] = {1, 0, 0, 0};                 // principal frame to world
  double p[3] = {0, 0, 0};                    // body-frame angular momentum I w (before the kick)
  double R[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};  // R(e), row-major
  double wW[3] = {0, 0, 0};                   // world angular velocity R I^-1 p
  double f[3] = {}, t[3] = {}, df[3] = {}, dt[3] = {}, pf[3] = {}, pt[3] = {};  // F_n: total, damper part, drive part (world)
  double im = 0, iI[3] = {0, 0, 0}, I[3] = {0, 0, 0};  // 1/m, principal 1/I and I (ground: 0)
  double mg[3] = {0, 0, 0};
};

// A planar point-coincidence joint (revolute): the fast path of the penalty loop.
struct ExPoint {
  int j = 0, b0 = 0, b1 = 0, row = 0;  // joint index, stepper body slots, first row
  double s0x = 0, s0y = 0, s1x = 0, s1y = 0;
  double ox = 0, oy = 0;  // offset c
  double kp = 0, cp = 0;
};

// A spatial joint on the fast path, as a composition of row kinds in this order, read from the
// joint type's rows() (explicit_spatial_setup.cpp): np = 3 point-coincidence rows, the components
// of d = p1 - p0 (eq. 6); nd rows a . d (a fixed in body 0); nr rows a . u (a fixed in body 0, u in
// body 1). The distinct body-0 vectors are va[0 .. na), the body-1 vectors vu[0 .. nu); row r uses
// va[ia[r]] (and vu[iu[r]]). Body-frame vectors in the bodies' principal frames; on the ground
// (body 0 only: g0) they are world vectors, used as they are.
struct ExJoint3 {
  static constexpr int kMaxVectors = 3;
  int j = 0, b0 = 0, b1 = 0, row = 0, np = 0, nd = 0, nr = 0, na = 0, nu = 0;
  bool g0 = false, z0 = false, z1 = false;  // body 0 is the ground; s0, s1 are the centres
  double s0[3] = {0, 0, 0}, s1[3] = {0, 0, 0};
  double va[kMaxVectors][3] = {}, vu[kMaxVectors][3] = {};
  int ia[kMaxJointRows] = {}, iu[kMaxJointRows] = {};
  double kp[kMaxJointRows] = {}, cp[kMaxJointRows] = {}, off[kMaxJointRows] = {};
};

struct ExSpring {  // its law: the Model's spring i (forces/spring.hpp); k, c: a linear spring's (a law's: 0)
  int i = 0, b0 = 0, b1 = 0, law = -1;
  bool applied = false;  // a tension law: its force is an applied force (drive work), not a spring's
  double s0x = 0, s0y = 0, s1x = 0, s1y = 0;
  double s03[3] = {0, 0, 0}, s13[3] = {0, 0, 0};  // spatial: principal frames
  double k = 0, c = 0, L0 = 0, L0_prev = 0;
};

struct ExTorque {  // planar: torque law on b, reaction on r (also planar revolute actuators)
  int b = 0, r = 0, law = -1;
  double axis[3] = {0, 0, 1};  // spatial: world axis
};

struct ExForce {
  int b = 0, law[3] = {-1, -1, -1};
  double sx = 0, sy = 0;
  double s3[3] = {0, 0, 0};
};

// A spatial actuator: force (kind 0) along or torque (kind 1) about u = R0 u0, law(t) on body 1
// (at its joint point), the reaction on body 0.
struct ExActuator3 {
  int b0 = 0, b1 = 0, kind = 0, law = -1;
  bool g0 = false, z0 = false, z1 = false;  // body 0 is the ground; s0, s1 are the centres
  double u0[3] = {0, 0, 1}, s0[3] = {0, 0, 0}, s1[3] = {0, 0, 0};
};

enum class ExStatus : int { Ok = 0, Separation = 1, Energy = 2, NotFinite = 3, Dissipation = 4, Injection = 5 };

// What an output row holds besides q, v, a, lambda, e.
struct ExTotals {
  double work = 0, dissipated = 0, penalty_energy = 0, kinetic = 0, potential = 0;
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

class ExplicitStepper {
 public:
  static constexpr int kCheckEvery = 256;
  static constexpr double kRunaway = 1e3;

  explicit ExplicitStepper(const Model& m);

  // Penalty parameters per row (kp, cp, offset c: nc each); generic = route every joint through
  // eval_joints() and its G blocks instead of the specialised loops.
  void set_penalty(const double* kp, const double* cp, const double* offset, bool generic);
  void set_limits(double max_separation, double energy_growth, double direction_floor, double max_angle = 1e300,
                  double max_dissipation = 1e300, double energy_floor = 0.0);
  // penalties follow the effective masses (header comment); takes effect at the next reset()
  void set_follow(bool follow, double threshold) {
    follow_ = follow;
    follow_tau_ = threshold;
  }
  // the kp, cp in use (per row; they differ from set_penalty's when following)
  const std::vector<double>& kp() const { return kp_; }
  const std::vector<double>& cp() const { return cp_; }
  // (t0, q0, v0, dt) => F_0, v_{-1/2}; resets counters and energy integrals
  void reset(double t0, const double* q, const double* v, double dt);
  // advance up to nsteps steps; returns the number done (fewer when the run went unstable)
  long advance(long nsteps);
  // the state at the current step n: q_n, v_n, a_n, lambda_n, e_n (any pointer may be null)
  ExTotals record(double* q, double* v, double* a, double* lam, double* e);

  double time() const { return t0_ + static_cast<double>(n_) * dt_; }
  long step_count() const { return n_; }
  double dt() const { return dt_; }
  ExStatus status() const { return status_; }
  int fail_joint() const { return fail_joint_; }  // joint with the largest deflection at failure
  double fail_value() const { return fail_value_; }
  double energy_balance();  // K(v_n) + V + V_pen - W + D at the current step
  // after recording an output (its totals, q_n, v_n): finiteness and the energy checks, so that a
  // run of any length is checked at every output (the last one included), not only every
  // kCheckEvery steps; sets status() as the step loop does
  void check_output(const ExTotals& t, const double* q, const double* v);
  const Model& model() const { return m_; }
  bool spatial() const { return spatial_; }
  // input k := value from the current step on: F_n again, so that the next kick applies it (a
  // zero-order hold from t_n; the work of the kick before is unchanged)
  void set_input(int k, double value);
  // The whole state that stepping changes (explicit_state.cpp): bodies with their half-step
  // velocities and forces F_n, the penalties in use (following the masses), the energy integrals,
  // the step count, the check references and status, as doubles; restore() after a reset() with
  // the same model, penalties, limits and dt continues bit for bit as the stepper it came from.
  std::vector<double> snapshot() const;
  void restore(const double* s, size_t n);

 private:
  template <bool kRecord>
  void eval_forces(double t, double* lam, double* e, ExTotals* tot);
  template <bool kRecord>
  void eval_forces3(double t, double* lam, double* e, ExTotals* tot);  // explicit_spatial.cpp
  void eval_generic(double t, double* lam, double* e, double& vpen, bool record, int& flag, double& flag_val);
  void generic_rows(int j, double t, double* ee, double* l, double* ld);  // both body kinds (explicit.cpp)
  void generic_record(int j, const double* ee, const double* l, double* lam, double* e, double& vpen) const;
  void eval_generic3(double t, double* lam, double* e, double& vpen, bool record, int& flag, double& flag_val);
  void init_elements();                                                 // explicit_setup.cpp
  void init_spatial();                                                  // explicit_spatial.cpp
  void set_penalty3(bool generic);
  void reset3(const double* q, const double* v, double h);
  long advance3(long nsteps);
  // the stepping loop of both body kinds: kick and drift every body, forces at t_{n+1}, checks
  template <class Rigid, class Body, class Forces>
  long step_loop(Body* B, long nsteps, Forces forces);
  ExTotals record3(double* q, double* v, double* a);
  void check_energy();
  void check_totals(const ExTotals& t);
  int worst_joint(double* value);
  void sync_frames(bool predicted = false);    // stepper state => d_.frames / frames3 (explicit_follow.cpp)
  void group_masses(double* mt, double* mr);  // per joint: current m_eff, I_eff (state of the stepper)
  void follow_masses();
  void push_penalty();  // kp_, cp_ into the fast-path structs
  void state_probes();  // d_.probe at q_n and the predicted v~_n (state laws; explicit_follow.cpp)
  // drive law i as the kick applies it: KickLaws' value, or a state law at t and d_.probe
  double drive(int i, double t, double h) {
    return m_.state_law(i) ? law_value(m_, d_, i, t) : laws_.value(i, t, h);
  }
  void right_accelerations(double* a);

  const Model& m_;
  Data d_;
  bool spatial_ = false;
  std::vector<ExBody> b_;  // bodies, then the ground slot
  std::vector<ExBody3> b3_;
  std::vector<Eigen::Matrix3d> P_;    // spatial: principal axes (original body frame <- principal)
  std::vector<Eigen::Vector4d> pq_;   // their quaternions (e_principal = e_body * pq)
  std::vector<ExPoint> pts_;
  std::vector<ExJoint3> j3_;
  std::vector<int> generic_;  // joints on the generic path
  std::vector<int> nrot_;     // per joint: trailing rotational rows
  std::vector<int> motion_;   // per joint: JointInfo::motion of its type
  // the motions' anchor power at the last force evaluation (a work rate like F_drive . v_n)
  double anchor_power_ = 0.0;
  std::vector<double> kp_, cp_, off_;  // per row, in use
  std::vector<double> kp_set_, cp_set_;  // per row, as set (at q0)
  std::vector<double> m_ref_, m_now_;    // per joint: m_eff, I_eff at q0 and now (2 each)
  std::vector<Eigen::Matrix3d> Jinv_;    // spatial bodies: inverse inertia (body frame)
  bool follow_ = false;
  double follow_tau_ = 1.0;
  std::vector<ExSpring> springs_;
  std::vector<ExTorque> torques_;
  std::vector<ExForce> forces_;
  std::vector<ExActuator3> act3_;
  std::vector<double> lam_tmp_, e_tmp_;  // nc scratch (generic path)
  std::vector<double> drive_tmp_;        // 6 per body: drive forces of the left mode (record)
  KickLaws laws_;
  int ground_ = 0;
  double t0_ = 0, dt_ = 0;
  long n_ = 0;
  double work_ = 0, diss_ = 0;  // through the whole kick n-1 (plus the start correction)
  double max_sep2_ = 1e300, max_ang2_ = 1e300, energy_growth_ = 0.5, e_ref_ = 0, e_scale_ = 0, eps2_ = 0;
  double max_diss_ = 1e300;  // dissipation limit (fraction of the energy scale), scenes without physical dampers
  double e_floor_ = 0;       // energy scale floor (J): total mass x |g| x the scene's length scale
  double v_grav0_ = 0;       // gravity potential at t0
  double e_peak_ = 0;        // largest |K| + |V| + V_pen seen by the energy checks
  bool physical_dampers_ = false;
  std::vector<double> v0_;  // reset(): the given velocities
  int sep_flag_ = -1;  // joint whose deflection exceeded the limit in the last force evaluation
  double sep_val_ = 0;
  ExStatus status_ = ExStatus::Ok;
  int fail_joint_ = -1;
  double fail_value_ = 0;
};

// (t, q, v, kp, cp, offsets: per row) => the linearized model at that state, as triplets in
// velocity coordinates: K = -dF/dq (penalty G^T kp G plus the geometric term d(G^T lambda)/dq,
// springs and point forces from add_force_jacobian) and C = -dF/dv (penalty G^T cp G: the
// isotropic bound of the eq. 6 damping, which acts only along d_hat; spring dampers). Spatial
// bodies: q-derivatives along (dr_W, dtheta_B), R <- R exp([dtheta_B]x), the coordinates whose
// rates are the velocities (rdot_W, w_B), so that M = diag(m, J) (explicit_spatial_setup.cpp).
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
void penalty_linearization3(const Model& m, Data& d, double t, const double* q, const double* v, const double* kp,
                            const double* cp, const double* offset, Triplets& K, Triplets& C);
void inverse_effective_masses3(const Model& m, Data& d, const double* q, std::vector<double>& W,
                               std::vector<double>& ws);

// A motion's penalty row is a spring kp e^2 / 2 on its joint coordinate, e = c(q) - L(t) - offset,
// whose anchor moves with the law: the anchor feeds it the power -kp e L'(t) (d/dt of the spring's
// energy at fixed q; its damper's part is counted with the bodies' as penalty damping), summed
// into anchor_power_ and integrated with the drives' power (F_n . v_n per kick).
inline double anchor_power(const Model& m, const JointDef& def, double kp, double e, double t) {
  return -kp * e * m.law(static_cast<int>(def.par[1]), t);
}

template <class Rigid, class Body, class Forces>
long ExplicitStepper::step_loop(Body* B, long nsteps, Forces forces) {
  const int nb = ground_;
  const double dt = dt_;
  for (long k = 0; k < nsteps; ++k) {
    double drive = 0.0, damp = 0.0;
    for (int i = 0; i < nb; ++i) {
      Rigid::kick(B[i], dt, drive, damp);
      Rigid::drift(B[i], dt);
    }
    work_ += dt * (drive + anchor_power_);  // anchor_power_: of F_n (forces() below makes F_{n+1})
    diss_ -= dt * damp;
    ++n_;
    forces(t0_ + static_cast<double>(n_) * dt);
    if (sep_flag_ >= 0) {
      status_ = ExStatus::Separation;
      fail_joint_ = worst_joint(&fail_value_);
      if (fail_joint_ < 0) fail_joint_ = sep_flag_;
      return k + 1;
    }
    if (n_ % kCheckEvery == 0) {
      if (follow_) follow_masses();
      check_energy();
      if (status_ != ExStatus::Ok) return k + 1;
    }
  }
  return nsteps;
}

}  // namespace twinbody
