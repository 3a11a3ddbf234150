// Applied forces and energies of spatial scenes (the force elements are in spatial_forces.hpp).
#include "twinbody/forces/spring.hpp"
#include "twinbody/kernels.hpp"
#include "twinbody/spatial_forces.hpp"

namespace twinbody {

using spatial::GenForce;

static void add_gen(const Model& m, Data& d, int body, const spatial::V6<double>& Q) {
  if (body == kGround) return;
  if (m.bodies[body].rigid())
    d.Q.segment<6>(m.bodies[body].iv) += Q;
  else  // a particle: the force only (its moment about the centre is zero)
    d.Q.segment<3>(m.bodies[body].iv) += Q.head<3>();
}

// (t, frames) => Q (gravity, gyroscopic terms, springs, torques, point forces, actuators), power, dissipation
void eval_forces_spatial(const Model& m, Data& d, double t) {
  d.Q.setZero();
  d.power = 0.0;
  d.dissipation = 0.0;
  for (size_t b = 0; b < m.bodies.size(); ++b) {
    const Body& body = m.bodies[b];
    const auto& f = d.frames3[b];
    d.Q.segment<3>(body.iv) += body.mass * m.gravity;
    if (body.rigid()) d.Q.segment<3>(body.iv + 3) -= f.w.cross(body.inertia3 * f.w);
  }
  for (const Spring& sp : m.springs) {
    GenForce<double> g;
    spatial::spring_force(m, sp, d.probe.data(), d.frame3(sp.body[0]), d.frame3(sp.body[1]), free_length(m, sp, t),
                          t, g);
    add_gen(m, d, sp.body[0], g.Q[0]);
    add_gen(m, d, sp.body[1], g.Q[1]);
    d.dissipation += g.dissipation;
    d.power += g.power;
  }
  for (const Torque& tq : m.torques) {
    GenForce<double> g;
    spatial::torque_force(tq.axis, d.frame3(tq.body), d.frame3(tq.reaction), law_value(m, d, tq.law, t), g);
    add_gen(m, d, tq.body, g.Q[0]);
    add_gen(m, d, tq.reaction, g.Q[1]);
    d.power += g.power;
  }
  for (const PointForce& pf : m.forces) {
    GenForce<double> g;
    const Vec3 F(law_value(m, d, pf.law[0], t), law_value(m, d, pf.law[1], t), law_value(m, d, pf.law[2], t));
    spatial::point_force(pf.s, F, d.frame3(pf.body), g);
    add_gen(m, d, pf.body, g.Q[0]);
    d.power += g.power;
  }
  for (const Actuator& a : m.actuators) {
    const JointDef& j = m.joints[a.joint];
    GenForce<double> g;
    spatial::actuator_force(j, a.kind, d.frame3(j.body[0]), d.frame3(j.body[1]), law_value(m, d, a.law, t), g);
    add_gen(m, d, j.body[0], g.Q[0]);
    add_gen(m, d, j.body[1], g.Q[1]);
    d.power += g.power;
  }
}

double potential_energy_spatial(const Model& m, const Data& d, double t) {
  double V = 0.0;
  for (size_t b = 0; b < m.bodies.size(); ++b) V -= m.bodies[b].mass * m.gravity.dot(d.frames3[b].r);
  for (size_t i = 0; i < m.springs.size(); ++i) {
    if (m.springs[i].law >= 0) continue;  // no potential: its work is drive work (forces/spring.hpp)
    double s[4];
    spring_values(m, d, static_cast<int>(i), t, s);
    V += 0.5 * m.springs[i].k * (s[0] - s[3]) * (s[0] - s[3]);
  }
  return V;
}

void spring_values(const Model& m, const Data& d, int i, double t, double out[4]) {
  const Spring& sp = m.springs[i];
  if (m.dim == 2) {
    const SpringState s = spring_state(m, d, i, t);
    out[0] = s.L, out[1] = s.Ld, out[2] = s.f, out[3] = s.L0;
    return;
  }
  GenForce<double> g;
  out[3] = free_length(m, sp, t);
  spatial::spring_force(m, sp, d.probe.data(), d.frame3(sp.body[0]), d.frame3(sp.body[1]), out[3], t, g, &out[0],
                        &out[1], &out[2]);
}

void spring_rates(const Model& m, const Data& d, double* out) {
  for (size_t i = 0; i < m.springs.size(); ++i) {
    double sv[4];
    spring_values(m, d, static_cast<int>(i), 0.0, sv);  // Ld is geometric: t-free
    out[i] = sv[1];
  }
}

void spring_tangents(const Model& m, const Data& d, double t, double* kt, double* ct) {
  for (size_t i = 0; i < m.springs.size(); ++i) {
    double sv[4];
    spring_values(m, d, static_cast<int>(i), t, sv);
    const SpringTangent g = spring_tangent(m, m.springs[i], d.probe.data(), sv[0], sv[1], sv[3], t);
    kt[i] = g.kt;
    ct[i] = g.ct;
  }
}

}  // namespace twinbody
