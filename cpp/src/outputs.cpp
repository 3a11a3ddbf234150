#include "twinbody/outputs.hpp"
#include "twinbody/spatial_forces.hpp"

#include <algorithm>
#include <cmath>
#include <utility>
#include <vector>

#include "twinbody/joint_list.hpp"

namespace twinbody {

// joint coordinates of a planar joint: translation u . (p1 - p0) along its axis u = R0 u0 (a
// prismatic joint's; the others have u0 = z, no planar part: 0), relative rotation theta1 - theta0,
// and their rates
static void planar_coordinates(const Data& d, const JointDef& def, double* c) {
  const BodyFrame &f0 = d.frame(def.body[0]), &f1 = d.frame(def.body[1]);
  joints::planar_translation(def, f0, f1, c[0], c[2]);
  c[1] = std::atan2(f0.c * f1.s - f0.s * f1.c, f0.c * f1.c + f0.s * f1.s);
  c[3] = f1.w - f0.w;
}

// G v of a one-row joint (a motion): the rate of its coordinate
static double row_rate(const Model& m, const Data& d, int j, const double* v) {
  const JointDef& def = m.joints[j];
  double Gv = 0.0;
  for (int k = 0; k < 2; ++k)
    if (def.body[k] != kGround)
      for (int c = 0; c < d.joints[j].G[k].cols(); ++c) Gv += d.joints[j].G[k](0, c) * v[m.bodies[def.body[k]].iv + c];
  return Gv;
}

// R[c] += sign G(r, c) lambda_r over the joint's rows r in order, c < the body's columns (G is
// row-major, as wide as its columns: 2 a planar particle, 3 a planar body or a spatial particle,
// 6 a spatial body): the counts known at compile time (the loop over runtime sizes cost ~250
// instructions a joint, most of a planar reaction)
template <int Cols, int Rows>
static void reaction_sum(const double* G, double sign, const double* lam, double* R) {
  for (int c = 0; c < Cols; ++c)
    for (int r = 0; r < Rows; ++r) R[c] += sign * G[r * Cols + c] * lam[r];
}

template <int Cols>
static void reaction_sum(const double* G, int rows, double sign, const double* lam, double* R) {
  static_assert(kMaxJointRows == 6);
  switch (rows) {
    case 1: return reaction_sum<Cols, 1>(G, sign, lam, R);
    case 2: return reaction_sum<Cols, 2>(G, sign, lam, R);
    case 3: return reaction_sum<Cols, 3>(G, sign, lam, R);
    case 4: return reaction_sum<Cols, 4>(G, sign, lam, R);
    case 5: return reaction_sum<Cols, 5>(G, sign, lam, R);
    case 6: return reaction_sum<Cols, 6>(G, sign, lam, R);
    default: return;  // (no rows: nothing to add)
  }
}

static void reaction_sum(const JointBlock& G, int rows, double sign, const double* lam, double* R) {
  static_assert(kMaxBodyDofs == 6);
  switch (G.cols()) {
    case 2: return reaction_sum<2>(G.data(), rows, sign, lam, R);
    case 3: return reaction_sum<3>(G.data(), rows, sign, lam, R);
    case 6: return reaction_sum<6>(G.data(), rows, sign, lam, R);
    default: return;  // (the ground: no columns)
  }
}

// The energies and springs alone of a planar scene without probes (the MBD path's check): the
// frames of the springs' bodies only (the others keep stale values: every other entry point updates
// the frames first), the energies from q and v (the expressions of kinetic_energy and
// potential_energy over frames that copy them: the same bits)
static void planar_energy_outputs(const Model& m, Data& d, double t, const double* q, const double* v,
                                  OutputRow& out, unsigned mask) {
  for (const Spring& sp : m.springs)
    for (int k = 0; k < 2; ++k)
      if (sp.body[k] != kGround) update_frame(m, d, sp.body[k], q, v);
  if (mask & kOutSprings)
    for (size_t i = 0; i < m.springs.size(); ++i) spring_values(m, d, static_cast<int>(i), t, out.spring + 4 * i);
  if (!(mask & kOutEnergy)) return;
  out.energy[0] = planar_kinetic_sum(m, d, v);
  out.energy[1] = planar_potential(m, d, t, q, mask & kOutSprings ? out.spring : nullptr);
}

void eval_outputs(const Model& m, Data& d, double t, const double* q, const double* v, const double* lambda,
                  OutputRow& out, unsigned mask) {
  if (m.dim == 2 && m.probes.empty() && v && (mask & ~(kOutEnergy | kOutSprings)) == 0u)
    return planar_energy_outputs(m, d, t, q, v, out, mask);
  update_frames(m, d, q, v);
  const int nj = m.scene_joints(), ntq = static_cast<int>(m.torques.size()), na = static_cast<int>(m.actuators.size());
  const bool motions = m.nmotions > 0 && (mask & (kOutDrives | kOutPower));
  if (mask & kOutViolations) {  // C and G v: every joint's rows
    eval_joints(m, d, t);
  } else {  // G alone (the same expressions: the reactions of the scene's joints, the motions' rates)
    const int from = mask & kOutReactions ? 0 : nj, to = motions ? static_cast<int>(m.joints.size()) : nj;
    for (int j = from; j < to; ++j) eval_joint_G(m, d, j);
  }
  if (mask & kOutPower) eval_forces(m, d, t);
  const int dim = m.dim, nt = dim == 3 ? 3 : 1;
  double motion_power = 0.0;  // motions: -lambda along their coordinate, power -lambda (G v)
  if (motions)
    for (int j = nj; j < static_cast<int>(m.joints.size()); ++j) {
      const double f = -lambda[m.joints[j].row], p = f * row_rate(m, d, j, v);
      motion_power += p;
      if (mask & kOutDrives) {
        out.drive[ntq + na + (j - nj)] = f;
        out.drive_power[ntq + na + (j - nj)] = p;
      }
    }
  if (mask & (kOutReactions | kOutCoordinates | kOutViolations | kOutActuators)) {
    for (int j = 0; j < nj; ++j) {
      const JointDef& def = m.joints[j];
      const int k = def.body[1] != kGround ? 1 : 0;
      if (mask & kOutReactions) {
        // generalized constraint force on body k is -G_k^T lambda; report body[0] on body[1]
        const JointEval& e = d.joints[j];
        const double sign = k == 1 ? -1.0 : 1.0;
        const JointBlock& G = e.G[k];
        double R[6] = {0, 0, 0, 0, 0, 0};
        reaction_sum(G, def.rows, sign, lambda + def.row, R);
        double* F = out.reaction_force + dim * j;
        double* M = out.reaction_torque + nt * j;
        if (dim == 2) {
          const Vec2 P = d.frame(def.body[k]).offset(def.s[k]);
          F[0] = R[0], F[1] = R[1];
          M[0] = R[2] - (P.x() * R[1] - P.y() * R[0]);
        } else {
          const auto& f = d.frame3(def.body[k]);
          const Vec3 Fw(R[0], R[1], R[2]);
          const Vec3 Mw = f.R * Vec3(R[3], R[4], R[5]) - (f.R * def.s[k]).cross(Fw);
          for (int i = 0; i < 3; ++i) F[i] = Fw[i], M[i] = Mw[i];
        }
      }
      if (mask & kOutCoordinates) {
        double* c4 = out.coordinates + 4 * j;
        if (dim == 2)
          planar_coordinates(d, def, c4);
        else
          joints::spatial_coordinates(def, d.frame3(def.body[0]), d.frame3(def.body[1]), c4);
      }
      if (mask & kOutActuators) {
        double* AF = out.actuator_force + dim * j;
        double* AM = out.actuator_torque + nt * j;
        std::fill(AF, AF + dim, 0.0);
        std::fill(AM, AM + nt, 0.0);
      }
      if (mask & kOutViolations) {
        const JointEval& e = d.joints[j];
        double vmax = 0.0, vdmax = 0.0;
        for (int r = 0; r < def.rows; ++r) {
          vmax = std::max(vmax, std::abs(e.C[r]));
          vdmax = std::max(vdmax, std::abs(e.Cd[r]));
        }
        out.violation[j] = vmax;
        out.velocity_violation[j] = vdmax;
      }
    }
  }
  if (mask & (kOutActuators | kOutDrives)) {
    for (size_t i = 0; i < m.actuators.size(); ++i) {
      const Actuator& a = m.actuators[i];
      const JointDef& def = m.joints[a.joint];
      const double val = law_value(m, d, a.law, t);
      if (mask & kOutDrives) {
        out.drive[ntq + i] = val;
        double c4[4];  // the rate of the joint coordinate the actuator drives
        if (dim == 2)
          planar_coordinates(d, def, c4);
        else
          joints::spatial_coordinates(def, d.frame3(def.body[0]), d.frame3(def.body[1]), c4);
        out.drive_power[ntq + i] = val * c4[a.kind == 0 ? 2 : 3];
      }
      if (!(mask & kOutActuators)) continue;
      if (dim == 3) {
        const Vec3 u = d.frame3(def.body[0]).R * def.u[0];
        double* X = a.kind == 0 ? out.actuator_force + 3 * a.joint : out.actuator_torque + 3 * a.joint;
        for (int c = 0; c < 3; ++c) X[c] += val * u[c];
      } else if (a.kind == 1) {
        out.actuator_torque[a.joint] += val;
      }
    }
  }
  if (mask & kOutSprings)
    for (size_t i = 0; i < m.springs.size(); ++i) spring_values(m, d, static_cast<int>(i), t, out.spring + 4 * i);
  if (mask & kOutDrives)
    for (int i = 0; i < ntq; ++i) {
      const Torque& tq = m.torques[i];
      out.drive[i] = law_value(m, d, tq.law, t);
      double w = 0.0;  // the rate of the body's rotation against the reaction body, about the torque's axis
      if (dim == 3) {
        const Vec3 wb = tq.body == kGround ? Vec3::Zero() : Vec3(d.frame3(tq.body).R * d.frame3(tq.body).w);
        const Vec3 wr = tq.reaction == kGround ? Vec3::Zero() : Vec3(d.frame3(tq.reaction).R * d.frame3(tq.reaction).w);
        w = tq.axis.dot(wb - wr);
      } else {
        w = d.frame(tq.body).w - d.frame(tq.reaction).w;
      }
      out.drive_power[i] = out.drive[i] * w;
    }
  if (mask & kOutEnergy) {
    out.energy[0] = kinetic_energy(m, d);
    out.energy[1] = potential_energy(m, d, t);
  }
  if (mask & kOutPower) {
    out.energy[2] = d.power + motion_power;
    out.energy[3] = d.dissipation;
  }
}

void eval_output_rows(const Model& m, Data& d, long n, const double* t, RowsIn q, RowsIn v, RowsIn lambda,
                      RowsIn inputs, const OutputArrays& o, unsigned mask) {
  struct Held {  // the inputs as set now come back however the loop ends
    std::vector<double>& into;
    std::vector<double> was;
    ~Held() { into = std::move(was); }
  } held{d.input, d.input};
  const long ni = static_cast<long>(d.input.size()), nj = m.scene_joints(),
             ns = static_cast<long>(m.springs.size()),
             nd = static_cast<long>(m.torques.size() + m.actuators.size() + m.nmotions);
  const long dim = m.dim, nt = dim == 3 ? 3 : 1;
  double e4[4];
  for (long i = 0; i < n; ++i) {
    auto at_row = [i](double* p, long width) { return p ? p + i * width : nullptr; };
    OutputRow row{at_row(o.reaction_force, nj * dim), at_row(o.reaction_torque, nj * nt),
                  at_row(o.actuator_force, nj * dim), at_row(o.actuator_torque, nj * nt),
                  at_row(o.coordinates, nj * 4),      at_row(o.violation, nj),
                  at_row(o.velocity_violation, nj),   at_row(o.spring, ns * 4),
                  at_row(o.drive, nd),                at_row(o.drive_power, nd),
                  e4};
    if (inputs.p) std::copy(inputs.row(i), inputs.row(i) + ni, d.input.begin());
    eval_outputs(m, d, t[i], q.row(i), v.row(i), lambda.row(i), row, mask);
    if (o.energy) o.energy[2 * i] = e4[0], o.energy[2 * i + 1] = e4[1];
    if (o.power) o.power[2 * i] = e4[2], o.power[2 * i + 1] = e4[3];
  }
}

}  // namespace twinbody
