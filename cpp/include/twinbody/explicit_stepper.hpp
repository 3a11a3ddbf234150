// The FE stepper, written once over the body kind (explicit_kinds.hpp: PlanarKind, SpatialKind):
// the step loop, the penalty, spring and drive loops, the start, record and the checks are
// FeStepper<Kind>'s (explicit.cpp); what the coordinates change (the body update rules, the mass
// application, the joint-frame kinematics, the fast joint kernel) is the kind's. The set-up
// (bodies, elements, the fast-path joints) is in explicit_setup.cpp, the penalties that follow the
// effective masses in explicit_follow.cpp, the state snapshot in explicit_state.cpp, the run loop
// over output rows in explicit_run.cpp.
#pragma once
#include <vector>

#include "explicit.hpp"
#include "explicit_kinds.hpp"

namespace twinbody {

template <class Kind>
class FeStepper final : public ExplicitStepper {
 public:
  using Body = typename Kind::Body;
  using Joint = typename Kind::Joint;

  explicit FeStepper(const Model& m);  // explicit_setup.cpp

  void set_penalty(const double* kp, const double* cp, const double* offset, bool generic) override;
  void set_limits(double max_separation, double energy_growth, double direction_floor, double max_angle,
                  double max_dissipation, double energy_floor) override;
  void set_follow(bool follow, double threshold) override {
    follow_ = follow;
    follow_tau_ = threshold;
  }
  const std::vector<double>& kp() const override { return kp_; }
  const std::vector<double>& cp() const override { return cp_; }
  void reset(double t0, const double* q, const double* v, double dt) override;
  long advance(long nsteps) override;
  ExTotals record(double* q, double* v, double* a, double* lam, double* e) override;
  double time() const override { return t0_ + static_cast<double>(n_) * dt_; }
  long step_count() const override { return n_; }
  double dt() const override { return dt_; }
  ExStatus status() const override { return status_; }
  int fail_joint() const override { return fail_joint_; }
  double fail_value() const override { return fail_value_; }
  double energy_balance() override;
  void check_output(const ExTotals& t, const double* q, const double* v) override;
  const Model& model() const override { return m_; }
  void set_input(int k, double value) override;
  std::vector<double> snapshot() const override;
  void restore(const double* s, size_t n) override;

 private:
  // (t, bodies) => forces F_n with their damper and drive parts; in record mode also lambda, e and
  // the energies (which do not depend on KickLaws' mode); kStep: the evaluation of a step (a spring
  // free-length law's work over it). The last step of advance() runs both: its lambda, e and
  // energies (lam_tmp_, e_tmp_, rec_tot_; rec_n_ = that step) serve record() at that step.
  template <bool kRecord, bool kStep = !kRecord>
  void eval_forces(double t, double* lam, double* e, ExTotals* tot);
  void eval_generic(double t, double* lam, double* e, double& vpen, bool record, ExFlags& fl);
  void init_elements();  // explicit_setup.cpp
  void check_energy();
  void check_totals(const ExTotals& t);
  int worst_joint(double* value);
  void sync_frames();         // stepper state => d_.frames / frames3 (explicit_follow.cpp)
  void group_masses(double* mt, double* mr);  // per joint: current m_eff, I_eff (state of the stepper)
  void follow_masses();
  void push_penalty();  // kp_, cp_ into the fast-path structs
  // drive law i as the kick applies it: KickLaws' value, or a state law at t and d_.probe
  double drive(int i, double t, double h) {
    return m_.state_law(i) ? law_value(m_, d_, i, t) : laws_.value(i, t, h);
  }
  void right_accelerations(double* a);
  void record_bodies(double* q, double* v, double* a, ExTotals& tot) const;

  const Model& m_;
  Data d_;
  std::vector<Body> b_;  // bodies, then the ground slot
  typename Kind::Principal pr_;
  std::vector<Joint> fast_;   // joints on the fast path
  std::vector<int> generic_;  // joints on the generic path
  std::vector<int> nrot_;     // per joint: trailing rotational rows
  std::vector<int> motion_;   // per joint: JointInfo::motion of its type
  // the motions' anchor power at the last force evaluation (a work rate like F_drive . v_n)
  double anchor_power_ = 0.0;
  std::vector<double> kp_, cp_, off_;  // per row, in use
  std::vector<double> kp_set_, cp_set_;  // per row, as set (at q0)
  std::vector<double> m_ref_, m_now_;    // per joint: m_eff, I_eff at q0 and now (2 each)
  bool follow_ = false;
  double follow_tau_ = 1.0;
  std::vector<ExSpring> springs_;
  std::vector<ExTorque> torques_;
  std::vector<ExForce> forces_;
  std::vector<ExActuator3> act3_;        // spatial actuators (planar ones are torques)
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
  std::vector<double> v0_;  // reset(): the given velocities (Kind::kV0 per body)
  long rec_n_ = -1;     // the step whose record-mode quantities lam_tmp_, e_tmp_, rec_tot_ hold (-1: none)
  ExTotals rec_tot_;
  int sep_flag_ = -1;  // joint whose deflection exceeded the limit in the last force evaluation
  double sep_val_ = 0;
  ExStatus status_ = ExStatus::Ok;
  int fail_joint_ = -1;
  double fail_value_ = 0;
};

// the member functions defined in one file, for both kinds
#define TWINBODY_FE_KINDS(X) X(PlanarKind) X(SpatialKind)

}  // namespace twinbody
