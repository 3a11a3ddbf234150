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
//   F_{n+1}   = F(t_{n+1}, q_{n+1}, v_{n+1/2})  the velocity in every damping term (penalty and
//                                             spring dampers) is the half step before: explicit
// Full-step velocities (outputs): v_n = v_{n-1/2} + dt/2 M^-1 F_n = (v_{n-1/2} + v_{n+1/2}) / 2.
// Start: v_{-1/2} = v_0 - dt/2 M^-1 F(t_0, q_0, v_{-1/2}), by fixed-point iteration (the dampers
// see v_{-1/2} as at every other step, and the reported v_0 is the given one).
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
// Body update rules. A body kind supplies kick (velocity from its generalized force) and drift
// (position and orientation); the stepper calls them per body. Planar: I w' = T, theta += dt w.
// A spatial body (unit quaternion, body-frame angular velocity w_B, paper eq. 2) would kick by
//   w_B += dt I^-1 (R^T T_W - w_B x (I w_B))    and drift by   quat <- quat * exp(dt w_B / 2)
// (renormalized), its penalty and force loops taking the rotation matrix instead of (cos, sin).
//
// Instability criterion (checked every step for separation, every kCheckEvery steps for energy):
// the run stops when a joint's penalty deflection |e| exceeds max_separation, when the energy
// balance has moved by more than energy_growth x (|K0| + |V0| + V_pen0 + |W| + D) from its start
// value, or when a state value is not finite. The state stays at the failing step.
#pragma once
#include <cstdint>
#include <vector>

#include "kernels.hpp"

namespace twinbody {

// One body as the stepper holds it (AoS, one cache line pair per body). Ground: a slot with zero
// inverse mass and inertia after the bodies, so that the loops need no branches.
struct ExBody {
  double x = 0, y = 0, th = 0;     // q_n
  double vx = 0, vy = 0, w = 0;    // v_{n-1/2} (after the kick: v_{n+1/2})
  double c = 1, s = 0;             // cos, sin of th
  double fx = 0, fy = 0, tq = 0;   // F_n, total (world force, torque)
  double dfx = 0, dfy = 0, dtq = 0;  // damper part of F_n (penalty and spring dampers)
  double pfx = 0, pfy = 0, ptq = 0;  // drive part of F_n (torques, point forces)
  double im = 0, iI = 0;           // 1/m, 1/I (ground slot: 0)
  double gx = 0, gy = 0;           // m g
};

// A planar point-coincidence joint (revolute): the fast path of the penalty loop.
struct ExPoint {
  int j = 0, b0 = 0, b1 = 0, row = 0;  // joint index, stepper body slots, first row
  double s0x = 0, s0y = 0, s1x = 0, s1y = 0;
  double ox = 0, oy = 0;  // offset c
  double kp = 0, cp = 0;
};

struct ExSpring {
  int b0 = 0, b1 = 0, law = -1;
  double s0x = 0, s0y = 0, s1x = 0, s1y = 0;
  double k = 0, c = 0, L0 = 0, L0_prev = 0;
};

struct ExTorque {
  int b = 0, r = 0, law = -1;
};

struct ExForce {
  int b = 0, law[2] = {-1, -1};
  double sx = 0, sy = 0;
};

enum class ExStatus : int { Ok = 0, Separation = 1, Energy = 2, NotFinite = 3 };

// What an output row holds besides q, v, a, lambda, e.
struct ExTotals {
  double work = 0, dissipated = 0, penalty_energy = 0, kinetic = 0, potential = 0;
};

class ExplicitStepper {
 public:
  static constexpr int kCheckEvery = 256;

  explicit ExplicitStepper(const Model& m);

  // Penalty parameters per joint (kp, cp) and offsets per row (nc); generic = route every joint
  // through eval_joints() and its G blocks instead of the specialised point-coincidence loop.
  void set_penalty(const double* kp, const double* cp, const double* offset, bool generic);
  void set_limits(double max_separation, double energy_growth, double direction_floor);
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
  const Model& model() const { return m_; }

 private:
  template <bool kRecord>
  void eval_forces(double t, double* lam, double* e, ExTotals* tot);
  void eval_generic(double* lam, double* e, double& vpen, bool record, int& flag, double& flag_val);
  void check_energy();
  int worst_joint(double* value);

  const Model& m_;
  Data d_;
  std::vector<ExBody> b_;  // bodies, then the ground slot
  std::vector<ExPoint> pts_;
  std::vector<int> generic_;  // joints on the generic path
  std::vector<double> kp_, cp_, off_;  // per joint, per joint, per row
  std::vector<ExSpring> springs_;
  std::vector<ExTorque> torques_;
  std::vector<ExForce> forces_;
  std::vector<double> lam_tmp_, e_tmp_;  // nc scratch (generic path)
  int ground_ = 0;
  double t0_ = 0, dt_ = 0;
  long n_ = 0;
  double work_ = 0, diss_ = 0;  // through the whole kick n-1 (plus the start correction)
  double max_sep2_ = 1e300, energy_growth_ = 0.5, e_ref_ = 0, e_scale_ = 0, eps2_ = 0;
  std::vector<double> v0_;  // reset(): the given velocities (3 per body)
  int sep_flag_ = -1;  // joint whose deflection exceeded the limit in the last force evaluation
  double sep_val_ = 0;
  ExStatus status_ = ExStatus::Ok;
  int fail_joint_ = -1;
  double fail_value_ = 0;
};

// (t, q, v, kp, cp, offsets) => the linearized model at that state, as triplets in velocity
// coordinates: K = -dF/dq (penalty kp G^T G plus the geometric term d(G^T lambda)/dq, springs and
// point forces from add_force_jacobian) and C = -dF/dv (penalty cp G^T G: the isotropic bound of the
// eq. 6 damping, which acts only along d_hat; spring dampers).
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
// spring w_s = G_s M^-1 G_s^T along the spring (inverse effective masses)
void inverse_effective_masses(const Model& m, Data& d, const double* q, std::vector<double>& W,
                              std::vector<double>& ws);

}  // namespace twinbody
