// Applied forces: springs-dampers, body torques, point forces, gravity.
#include <cmath>

#include "twinbody/dual.hpp"
#include "twinbody/forces/spring.hpp"
#include "twinbody/kernels.hpp"

namespace twinbody {

SpringState spring_state(const Model& m, const Data& d, int i, double t) {
  const Spring& sp = m.springs[i];
  const BodyFrame& f0 = d.frame(sp.body[0]);
  const BodyFrame& f1 = d.frame(sp.body[1]);
  SpringState s;
  s.P0 = f0.offset(sp.s[0]);
  s.P1 = f1.offset(sp.s[1]);
  const Vec2 dvec = f1.r + s.P1 - f0.r - s.P0;
  const Vec2 dd = f1.v + Vec2(-s.P1.y(), s.P1.x()) * f1.w - f0.v - Vec2(-s.P0.y(), s.P0.x()) * f0.w;
  s.L = dvec.norm();
  s.u = s.L > 0.0 ? Vec2(dvec / s.L) : Vec2(1.0, 0.0);
  s.Ld = s.u.dot(dd);
  s.L0 = free_length(m, sp, t);
  s.f = spring_tension<double>(m, sp, d.probe.data(), s.L, s.Ld, s.L0, t);
  return s;
}

SpringTangent spring_tangent(const Model& m, const Spring& sp, const double* probe, double L, double Ld, double L0,
                             double t) {
  if (sp.law < 0) return {sp.k * (L - L0) + sp.c * Ld, sp.k, sp.c};
  using D = Dual<2>;
  const D f = spring_tension<D>(m, sp, probe, D(L, 2, 0), D(Ld, 2, 1), L0, t);
  return {f.v, f.d[0], f.d[1]};
}

// add a world force F at world offset P (from the centre of mass) to body b's generalized forces
static inline void add_point_force(const Model& m, Data& d, int b, const Vec2& P, const Vec2& F) {
  if (b == kGround) return;
  double* Q = d.Q.data() + m.bodies[b].iv;
  Q[0] += F.x();
  Q[1] += F.y();
  if (m.bodies[b].nv == 3) Q[2] += P.x() * F.y() - P.y() * F.x();  // particles: no moment (P = 0)
}

// (t, frames) => Q, power of drives, dissipation
void eval_forces(const Model& m, Data& d, double t) {
  if (m.dim == 3) return eval_forces_spatial(m, d, t);
  d.Q.setZero();
  d.power = 0.0;
  d.dissipation = 0.0;
  for (size_t b = 0; b < m.bodies.size(); ++b) {
    double* Q = d.Q.data() + m.bodies[b].iv;
    Q[0] += m.bodies[b].mass * m.gravity.x();
    Q[1] += m.bodies[b].mass * m.gravity.y();
  }
  for (size_t i = 0; i < m.springs.size(); ++i) {
    const Spring& sp = m.springs[i];
    const SpringState s = spring_state(m, d, static_cast<int>(i), t);
    // tension pulls point 1 towards point 0: force -f u on body 1, +f u on body 0
    add_point_force(m, d, sp.body[0], s.P0, s.f * s.u);
    add_point_force(m, d, sp.body[1], s.P1, -s.f * s.u);
    if (sp.law >= 0)
      d.power -= s.f * s.Ld;  // a law's force is an applied force (forces/spring.hpp)
    else
      d.dissipation += sp.c * s.Ld * s.Ld;
  }
  for (const Torque& tq : m.torques) {
    const double T = law_value(m, d, tq.law, t);
    // torques and actuators act on rigid bodies only (the scene validation refuses particles)
    if (tq.body != kGround && m.bodies[tq.body].rigid()) {
      d.Q[m.bodies[tq.body].iv + 2] += T;
      d.power += T * d.frames[tq.body].w;
    }
    if (tq.reaction != kGround && m.bodies[tq.reaction].rigid()) {
      d.Q[m.bodies[tq.reaction].iv + 2] -= T;
      d.power -= T * d.frames[tq.reaction].w;
    }
  }
  for (const Actuator& a : m.actuators) {  // planar: a torque about a revolute joint, body[0] on body[1]
    const JointDef& j = m.joints[a.joint];
    const double T = law_value(m, d, a.law, t);
    for (int k = 0; k < 2; ++k) {
      if (j.body[k] == kGround || !m.bodies[j.body[k]].rigid()) continue;
      const double s = k == 1 ? T : -T;
      d.Q[m.bodies[j.body[k]].iv + 2] += s;
      d.power += s * d.frames[j.body[k]].w;
    }
  }
  for (const PointForce& pf : m.forces) {
    if (pf.body == kGround) continue;
    const BodyFrame& f = d.frames[pf.body];
    const Vec2 F(law_value(m, d, pf.law[0], t), law_value(m, d, pf.law[1], t));
    const Vec2 P = f.offset(pf.s);
    add_point_force(m, d, pf.body, P, F);
    d.power += F.dot(f.v + Vec2(-P.y(), P.x()) * f.w);
  }
}

// (noinline: one compiled body for every caller, kernels.hpp)
[[gnu::noinline]] double planar_potential(const Model& m, const Data& d, double t, const double* q,
                                          const double* spring_rows) {
  double V = 0.0;
  const double gx = m.gravity.x(), gy = m.gravity.y();
  for (size_t b = 0, nb = m.bodies.size(); b < nb; ++b) {
    const Body& body = m.bodies[b];
    const double* x = q ? q + body.iq : nullptr;
    V -= body.mass * (gx * (x ? x[0] : d.frames[b].r.x()) + gy * (x ? x[1] : d.frames[b].r.y()));
  }
  for (size_t i = 0; i < m.springs.size(); ++i) {
    if (m.springs[i].law >= 0) continue;  // no potential: its work is drive work
    if (spring_rows) {  // spring_values' row: L, Ld, f, L0
      V += spring_potential(m.springs[i].k, spring_rows[4 * i], spring_rows[4 * i + 3]);
    } else {
      const SpringState s = spring_state(m, d, static_cast<int>(i), t);
      V += spring_potential(m.springs[i].k, s.L, s.L0);
    }
  }
  return V;
}

double potential_energy(const Model& m, const Data& d, double t) {
  if (m.dim == 3) return potential_energy_spatial(m, d, t);
  return planar_potential(m, d, t, nullptr, nullptr);
}

}  // namespace twinbody
