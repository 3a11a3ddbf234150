// Stage kernels of the core, free functions over (const Model&, Data&). None of them allocates,
// except the set-up queries at the end (marked: they return fresh containers).
#pragma once
#include <tuple>
#include <utility>
#include <vector>

#include "accum.hpp"
#include "data.hpp"
#include "joints/meta.hpp"

namespace twinbody {

// (q, v) => Data.frames            (v may be null: velocities set to zero)
void update_frames(const Model& m, Data& d, const double* q, const double* v);
// (q, v) => the frame of body b alone (no probes: what G needs)
void update_frame(const Model& m, Data& d, int b, const double* q, const double* v);

// (t, frames) => Data.joints: C, G blocks, G v, gamma (t enters the motion rows only: their law
// L(t) in C, L'(t) in G v, L''(t) in gamma; G and every derivative with respect to q, v are t-free)
void eval_joints(const Model& m, Data& d, double t);
// (frames) => Data.joints[j].G alone (G is t-free): the passage monitor's minor (minor.cpp)
void eval_joint_G(const Model& m, Data& d, int j);

// out(nv) += scale * G^T w         (w: nc multipliers)
void add_GT(const Model& m, const Data& d, const double* w, double scale, double* out);

// out(nc) = G u                    (u: nv)
void apply_G(const Model& m, const Data& d, const double* u, double* out);

// Data.joints => out(nc): one per-row quantity of every joint (&JointEval::C, Cd or gamma)
void joint_row_values(const Model& m, const Data& d, double (JointEval::*field)[kMaxJointRows], double* out);
// per joint (nj) => per row (nc): out[row_j + r] = per_joint[j] for each of joint j's rows r
void expand_joint_values(const Model& m, const double* per_joint, double* out);

// (frames, w, u) => joint second-order blocks of joint j (w: that joint's rows, u: nv vector or null)
void joint_second(const Model& m, const Data& d, int j, const double* w, const double* u, JointSecond& o);

// (q, v, frames) => Data.probe: the state the laws read (update_frames calls it; state_laws.cpp)
void eval_probes(const Model& m, Data& d, const double* q, const double* v);

// the state slots of law L from Data.probe
inline void law_slots(const Data& d, const TimeLaw& L, double* x) {
  for (size_t k = 0; k < L.vars.size(); ++k) x[k] = d.probe[L.vars[k]];
}

// whether law i (-1: none, 0) has one value at every time and state: one segment, one constant
inline bool constant_law(const Model& m, int i) {
  if (i < 0) return true;
  const TimeLaw& L = m.laws[i];
  return L.seg_t0.size() == 1 && L.constant_segment(0);
}

// law i (i < 0: 0) at t and the state in Data.probe
inline double law_value(const Model& m, const Data& d, int i, double t) {
  if (i < 0) return 0.0;
  const TimeLaw& L = m.laws[i];
  if (!L.has_state()) return L.eval(t);
  double x[kLawMaxVars];
  law_slots(d, L, x);
  return L.eval(t, x);
}

// (t, frames) => Data.Q (applied generalized forces), Data.power, Data.dissipation
void eval_forces(const Model& m, Data& d, double t);

// spatial scenes: the same two kernels (spatial.cpp)
void eval_forces_spatial(const Model& m, Data& d, double t);
double potential_energy_spatial(const Model& m, const Data& d, double t);
// spring i's length, rate, tension and free length at t (either dimension)
void spring_values(const Model& m, const Data& d, int i, double t, double out[4]);
// (frames) => out(ns): every spring's length rate Ld (spring_values' out[1]; t-free)
void spring_rates(const Model& m, const Data& d, double* out);
// (t, frames, Data.probe) => per spring the tangents kt = df/dL, ct = df/dLd of its tension law
// f(L, Ld, t) (forces/spring.hpp: spring_tangent at spring_values' L, Ld, L0)
void spring_tangents(const Model& m, const Data& d, double t, double* kt, double* ct);

// diagonal of the (constant) mass matrix in velocity coordinates
void mass_diagonal(const Model& m, double* out);
// the whole mass matrix M (nv x nv, row-major; spatial bodies' inertia blocks in full)
void mass_matrix(const Model& m, double* M);
// (q, v) => q' = N(q) v (planar N = I; spatial e' = 1/2 L(e)^T w_B)
void coordinate_rates(const Model& m, const double* q, const double* v, double* qdot);

// every entry of G = dC/dv as the joints' blocks in d hold it (eval_joints or eval_joint_G done):
// f(row, column, value) for each joint block entry (zeros too)
template <class F>
void for_each_G_block_entry(const Model& m, const Data& d, F&& f) {
  for (size_t j = 0; j < m.joints.size(); ++j) {
    const auto& def = m.joints[j];
    for (int k = 0; k < 2; ++k) {
      if (def.body[k] == kGround) continue;
      const int iv = m.bodies[def.body[k]].iv;
      const auto& B = d.joints[j].G[k];
      for (int r = 0; r < def.rows; ++r)
        for (int c = 0; c < B.cols(); ++c) f(def.row + r, iv + c, B(r, c));
    }
  }
}

// (q) => every entry of G = dC/dv: f(row, column, value) for each joint block entry (zeros too)
template <class F>
void for_each_G_entry(const Model& m, Data& d, const double* q, F&& f) {
  update_frames(m, d, q, nullptr);
  eval_joints(m, d, 0.0);  // G only
  for_each_G_block_entry(m, d, f);
}

// (frames) => kinetic energy, potential energy (springs at free length L0(t), gravity)
double kinetic_energy(const Model& m, const Data& d);
double potential_energy(const Model& m, const Data& d, double t);
// A planar scene's kinetic energy (from v, or null: the frames' velocities), a spring's potential
// and planar_potential below, each compiled once (kinematics.cpp, forces.cpp: noinline) for every
// caller (kinetic_energy, potential_energy, the energy rows of eval_outputs), so that a build that
// contracts them into fused multiply-adds contracts them alike: the same bits from every path
double planar_kinetic_sum(const Model& m, const Data& d, const double* v);
double spring_potential(double k, double L, double L0);
// potential_energy of a planar scene: gravity at q's positions (null: the frames'), the springs at
// spring_rows' L and L0 (spring_values rows at the springs' current frames; null: evaluated)
double planar_potential(const Model& m, const Data& d, double t, const double* q, const double* spring_rows);

// Spring state: length, rate, tension f = k (L - L0(t)) + c Ldot; unit vector from point 0 to 1.
struct SpringState {
  double L, Ld, f, L0;
  Vec2 u, P0, P1;
};
SpringState spring_state(const Model& m, const Data& d, int i, double t);

// --- set-up queries (not hot: fresh containers) ---

// (q) => G = dC/dv (nc x nv, row-major) into G: zeroed, then every for_each_G_entry entry added
void constraint_jacobian_dense(const Model& m, Data& d, const double* q, double* G);
// (q) => the nonzeros of G = dC/dv as (row, column, value) triplets, in for_each_G_entry's order
void constraint_jacobian_coo(const Model& m, Data& d, const double* q, std::vector<int>& rows,
                             std::vector<int>& cols, std::vector<double>& vals);
// the mass matrix's spatial inertia blocks: per spatial body (first velocity index of its angular
// velocity iv + 3, its 3x3 inertia J about the centre of mass in body axes, off-diagonal included)
std::vector<std::pair<int, Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>> inertia_blocks(const Model& m);
// per joint: (number of rows, leading point-coincidence rows, trailing rotational rows) (JointInfo)
std::vector<std::tuple<int, int, int>> joint_row_groups(const Model& m);

}  // namespace twinbody
