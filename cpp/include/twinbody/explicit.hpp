// The FE path (paper, eqs. 1, 2, 6, 7): joints as penalty spring-dampers, bodies advanced by the
// central-difference (explicit Newmark) scheme with half-step velocities and lumped masses.
//
// Penalty forces. Joint j's rows C_j(q), minus a constant offset c_j (zero unless the run starts in
// equilibrium, then c_j = -lambda_j(t0) / kp_j), give the penalty deflection e = C - c. The joint's
// "multipliers" are
//   point-coincidence rows (kPointRows; e = d = p1 - p0 - c, eq. 6-7):
//       lambda = kp e + cp (e_hat . d_dot) e_hat          (|lambda| = kp |d| + cp d_hat . d_dot)
//   other rows:   lambda = kp e + cp C_dot
// and the generalized force on the bodies is -G^T lambda, exactly as for the MBD multipliers, so
// eval_outputs() turns either into the same reaction (body[0] on body[1] at the joint point).
// Penalty energy 1/2 kp |e|^2. At e = 0 the eq. 6 damping has no direction: it is computed as
// cp (e . d_dot) e / (|e|^2 + eps^2) with eps a length floor far below any penalty deflection
// (set_limits; 1e-10 x the scene's length scale from Python), so that a joint closed to rounding
// (|e| ~ 1e-17 m at t0) gets no damping force in a random direction.
//
// Stepping n -> n+1 from (q_n, v_{n-1/2}, F_n = F(t_n, q_n, v_{n-1/2})):
//   v_{n+1/2} = v_{n-1/2} + dt M^-1 F_n       kick (translation in the world frame, rotation in
//                                             the body frame: planar I w' = T, eq. 2 in 2-D)
//   q_{n+1}   = q_n + dt v_{n+1/2}            drift
//   F_{n+1}   = F(t_{n+1}, q_{n+1}, v~_{n+1})  penalty dampers see the half step before, v_{n+1/2}
//                                             (explicit, the paper's scheme); physical (spring)
//                                             dampers the predicted full step v~_{n+1} = v_{n+1/2} +
//                                             dt/2 M^-1 F_n, so that a damped scene stays second
//                                             order (with v_{n+1/2} a damper's force is O(dt) off
//                                             and the scheme first order: measured on a particle
//                                             scene with a 0.7 N s/m damper, 1.8e-5 -> 9.2e-6 m per
//                                             halving of dt; with v~: 4x per halving)
// Full-step velocities (outputs): v_n = v_{n-1/2} + dt/2 M^-1 F_n = (v_{n-1/2} + v_{n+1/2}) / 2.
// Start: v_{-1/2} = v_0 - dt/2 M^-1 F(t_0, q_0, v_{-1/2}), by fixed-point iteration (the penalty
// dampers see v_{-1/2} as at every other step, the physical ones v_0; the reported v_0 is the
// given one).
// Energy bookkeeping: kick n changes the kinetic energy by exactly dt F_n . v_n, so the drive work
// and the damper dissipation use the same rule, W += dt F_drive,n . v_n, D -= dt F_damp,n . v_n,
// and at an output at step n they include the first half of kick n (dt/2 F_n . (v_{n-1/2} + v_n)/2),
// matching the reported v_n. A spring free length that follows a time law does work
// V(q_{n+1}, t_{n+1}) - V(q_{n+1}, t_n) per step, counted in W. The balance K + V + V_pen - W + D
// is then constant up to the scheme's bounded O(dt^2) energy error; with penalty damping it also
// drifts slowly, because a penalty mode near the stability limit (omega dt ~ 1.6) has a discrete
// energy differing from K + V_pen by O((omega dt)^2 / 4): the damper work counted differs from what
// K + V_pen loses by that fraction (squeezer, dt = 4e-6: -32 uJ over 0.5 s, 7e-6 of the energy).
//
// Drive laws that read the state (timefn.hpp, "State laws") are evaluated at t_n with q_n and the
// predicted full-step velocities v~_n, those of the physical dampers (no mean over the kick: their
// value depends on the state of that step); the Result reports their value at the output's
// (q_n, v_n).
// Drive laws (torques, point forces, actuators) are applied as their mean over the kick interval
// [t_n - dt/2, t_n + dt/2] when a segment boundary of the law (a jump such as the robot's at 0.5 s
// and 1.5 s) falls inside it (midpoint rule on each side of the boundary), else at t_n: the
// impulse of a jump then lands in the right kick whatever the step grid, an O(dt^2) error in the
// positions instead of O(dt) (a free body under a jumping force: exact half-step velocities, the
// only error the drift's midpoint rule over the kink, <= |jump| dt^2 / 8 / m). v_n, the work
// through t_n and the start (v_{-1/2}) use the mean over the first half [t_n - dt/2, t_n]
// (KickLaws' left mode), a_n the mean over [t_n, t_n + dt/2] (right mode: at a jump, the right
// limit, as the MBD path reports it); the second half of the kick carries the rest.
//
// Body update rules. A body kind supplies kick (velocity from its generalized force) and drift
// (position and orientation); the stepper calls them per body. Planar: I w' = T, theta += dt w.
// Spatial (paper eq. 2; explicit_spatial.cpp): the state is r, v_{n-1/2} (world), the unit
// quaternion e of the body's principal frame and the body-frame angular momentum Pi = I w_B (the
// stepper diagonalizes a non-principal inertia once and converts at reset/record). The rotation
// is split as the symplectic "NO_SQUISH" / Dullweber-Reich-Leimkuhler scheme used by explicit MD
// codes: the kick adds only the applied torque, Pi += dt R^T T_W (kinetic energy changes by
// exactly dt T . w_n, as for translation); the gyroscopic term w x I w is the free rigid body
// itself, integrated in the drift by the symmetric composition of exact rotations about the
// principal axes 1, 2, 3, 2, 1 for dt/2, dt/2, dt, dt/2, dt/2 (each one the exact flow of
// Pi_k^2 / 2 I_k: Pi rotates about e_k by -dt_k w_k, e <- e * (cos, sin e_k) of dt_k w_k / 2, so
// |e| = 1 and |Pi| and the world angular momentum R Pi are kept exactly, up to rounding; e is
// renormalized). Second order, time reversible, symplectic: the energy error of the free body is
// bounded, O(dt^2), no drift. Measured on the Dzhanibekov body (I = 1, 2, 3, w = (1e-3, 2, 1e-3),
// 20 s, dt = 1e-3): energy 2.8e-8 relative, |H - H0| 5e-13 relative; the plain explicit update
// (w += dt I^-1 (T - w x I w) with the lagged w, e <- e * exp(dt w / 2)) drifts 2.3e-3 in energy
// and 1.3e-3 in H, first order. A spatial scene's rows: the point-coincidence group (eq. 6, as in
// 2-D), a . d rows (m) and a . u perpendicularity rows (dimensionless), each with its own kp, cp
// (per row: translational rows one value, rotational rows another; Python plans them).
//
// Penalties that follow the effective masses (set_follow; the default when kp comes from dt):
// joint j's effective masses m_eff (translational rows) and I_eff (rotational rows) change with
// the configuration (the robot's arm: its transverse rows act at body 2's centre, at the lever
// arm Y2 from body 1's centre, so m_eff falls from 59 to 6 kg as Y2 goes from 0.75 to 3.8 m and the
// critical step at t0's kp from 4.2e-5 to 1.5e-5 s). Every kCheckEvery steps each group's kp and cp
// are scaled by min(1, ratio / tau), ratio = m_eff(q) / m_eff(q0), tau = the safety factor: a
// joint softens only where its effective mass fell below tau of its t0 value, its frequency then
// staying within 1/sqrt(tau) of the planned one (stable: safety / sqrt(tau) < 1), and never gets
// stiffer than planned (the squeezer's masses move by a few % both ways: it is left alone). The
// robot's coupled critical step then stays within 4.13e-5 .. 4.21e-5 s (0.9 x: 3.75e-5). F_n is
// recomputed, and the penalty energy the change moves, 1/2 (kp' - kp) e^2, is booked as
// dissipated (energy the penalty model takes out), so the balance stays exact.
//
// Instability criterion (checked every step for separation; every kCheckEvery steps and at every
// output for energy and finiteness, so that runs of any length are covered): the run stops when a
// joint's penalty deflection exceeds max_separation (translational rows, m) or max_angle
// (rotational rows, rad), when the energy balance (with the shadow kinetic energy, ExTotals) has
// moved by more than energy_growth x (|K0| + |V0| + V_pen0 + |W| + |D| + |K| + |V| + V_pen) from its
// start value, when K + V_pen + V_springs exceeds kRunaway x (|K0| + |V0| + V_pen0 + |W| + |D| +
// |V_gravity - V_gravity0| + the energy floor) (a linear mode above its limit keeps the shadow
// balance: its energy grows instead; a legitimate run at 0.9995 of the critical step swings by
// 1e3 at most), when the dampers
// have fed more than energy_growth x (|K0| + |V0| + V_pen0 + |W| + max(|K| + |V| + V_pen)) into the
// motion (D < 0: a damper above its stability limit, e.g. a 1 kg particle on a 1000 N s/m damper
// at dt > m/c = 1e-3 s, keeps the balance exact while K and -D grow together by 1e9 per 0.02 s,
// which the balance test alone never sees), or when a state value is not finite. The state stays
// at the failing step. In a scene without physical dampers every
// joule dissipated went into the penalty dampers: when that exceeds max_dissipation x
// (|K0| + |V0| + V_pen0 + |W| + max(|K| + |V| + V_pen)) (checked with the energy) the penalties have
// absorbed the motion (a jammed mechanism: the stiff squeezer's preload at dt = 4e-6 loses 902 of
// 1436 J in 0.05 s), and the run stops too. (|K| + |V| + V_pen: the largest value seen so far, so
// that a pendulum at rest at its turning point does not look like a small energy.)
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

// A spatial joint on the fast path, as a composition of row kinds (the rows of
// joints/spatial_joints.hpp, in their order): np = 3 point-coincidence rows d = p1 - p0 (eq. 6),
// nd = 2 rows a0 . d, b0 . d, nr = 2 rows a0 . u1, b0 . u1 (+ a0 . m1 when 3), with a0 = R0 n0,
// b0 = R0 (u0 x n0), u1 = R1 u1, m1 = R1 m1. Body-frame vectors in the bodies' principal frames;
// on the ground (body 0 only: g0) they are world vectors, used as they are.
struct ExJoint3 {
  int j = 0, b0 = 0, b1 = 0, row = 0, np = 0, nd = 0, nr = 0;
  bool g0 = false, z0 = false, z1 = false;  // body 0 is the ground; s0, s1 are the centres
  double s0[3] = {0, 0, 0}, s1[3] = {0, 0, 0};
  double n0[3] = {1, 0, 0}, c0[3] = {0, 1, 0}, u1[3] = {0, 0, 1}, m1[3] = {0, 1, 0};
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
  std::vector<int> motion_;   // per joint: joint_motion() of its type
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

// trailing rotational (dimensionless) rows of a joint type (joint_list.hpp)
int joint_rot_rows(int type);
int joint_point_rows(int type);

}  // namespace twinbody
