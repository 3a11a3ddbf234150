// Generalized forces of spatial force elements, templated on the scalar (double in the residual,
// dual numbers in the FE path's linearization; the IDA Jacobian's derivatives: dae_spatial.cpp).
// Body velocity coordinates (rdot_W, w_B): a world force F at body point s gives (F, s x R^T F);
// a world torque tau gives (0, R^T tau).
#pragma once
#include "forces/spring.hpp"
#include "model.hpp"
#include "spatial.hpp"

namespace twinbody::spatial {

template <class T>
using V6 = Eigen::Matrix<T, 6, 1>;

template <class T>
struct GenForce {
  V6<T> Q[2] = {V6<T>::Zero(), V6<T>::Zero()};  // on body[0], body[1] of the element
  T power = T(0);        // power of drives
  T dissipation = T(0);  // power dissipated by dampers
};

template <class T>
void add_force_at(const Frame<T>& f, const V3<T>& sB, const V3<T>& F, V6<T>& Q) {
  Q.template head<3>() += F;
  Q.template tail<3>() += sB.cross(f.R.transpose() * F);
}

// spring-damper between points s0 (body 0) and s1 (body 1): tension f (forces/spring.hpp); a
// linear spring's damper dissipates c Ld^2, a law's force has the power -f Ld
template <class T>
void spring_force(const Model& m, const Spring& sp, const double* probe, const Frame<T>& f0, const Frame<T>& f1,
                  double L0, double t, GenForce<T>& g, T* length = nullptr, T* rate = nullptr, T* tension = nullptr) {
  const V3<T> s0 = sp.s[0].cast<T>(), s1 = sp.s[1].cast<T>();
  const Attached<T> p0 = point(f0, s0), p1 = point(f1, s1);
  const V3<T> d = p1.x - p0.x;
  const T L = d.norm();
  const V3<T> u = L > T(0) ? V3<T>(d / L) : V3<T>(V3<T>::UnitX());
  const T Ld = u.dot(p1.xd - p0.xd);
  const T f = spring_tension<T>(m, sp, probe, L, Ld, L0, t);
  add_force_at(f0, s0, V3<T>(f * u), g.Q[0]);
  add_force_at(f1, s1, V3<T>(-f * u), g.Q[1]);
  if (sp.law >= 0)
    g.power -= f * Ld;
  else
    g.dissipation += T(sp.c) * Ld * Ld;
  if (length) *length = L;
  if (rate) *rate = Ld;
  if (tension) *tension = f;
}

// actuator along / about the joint axis u = R0 u0: force F u on body 1 at its joint point and -F u
// on body 0 at its joint point; torque T u on body 1 and -T u on body 0.
template <class T>
void actuator_force(const JointDef& j, int kind, const Frame<T>& f0, const Frame<T>& f1, double value,
                    GenForce<T>& g) {
  const V3<T> u = f0.R * V3<T>(j.u[0].cast<T>());
  if (kind == 0) {
    const V3<T> s0 = j.s[0].cast<T>(), s1 = j.s[1].cast<T>();
    const V3<T> F = T(value) * u;
    add_force_at(f1, s1, F, g.Q[1]);
    add_force_at(f0, s0, V3<T>(-F), g.Q[0]);
    g.power += F.dot(point_rate(f1, s1) - point_rate(f0, s0));
  } else {
    const V3<T> tau = T(value) * u;
    g.Q[1].template tail<3>() += f1.R.transpose() * tau;
    g.Q[0].template tail<3>() -= f0.R.transpose() * tau;
    g.power += tau.dot(f1.R * f1.w - f0.R * f0.w);
  }
}

// torque value * axis (world) on body 0 with the reaction on body 1
template <class T>
void torque_force(const Vec3& axis, const Frame<T>& f0, const Frame<T>& f1, double value, GenForce<T>& g) {
  const V3<T> tau = T(value) * V3<T>(axis.cast<T>());
  g.Q[0].template tail<3>() += f0.R.transpose() * tau;
  g.Q[1].template tail<3>() -= f1.R.transpose() * tau;
  g.power += tau.dot(f0.R * f0.w - f1.R * f1.w);
}

// joint coordinates: translation (R0 u0) . (p1 - p0), rotation from R0 n0 to R1 n1 about R0 u0
// (atan2: in (-pi, pi]), and their rates (outputs.hpp's coordinates; state laws' q() and qd())
template <class T>
void joint_coordinates(const JointDef& def, const Frame<T>& f0, const Frame<T>& f1, T* c) {
  using std::atan2;
  const Attached<T> p0 = point(f0, V3<T>(def.s[0].cast<T>())), p1 = point(f1, V3<T>(def.s[1].cast<T>()));
  const Attached<T> u = vector(f0, V3<T>(def.u[0].cast<T>()));
  const V3<T> a = f0.R * def.n[0].cast<T>(), b = f1.R * def.n[1].cast<T>();
  const V3<T> dp = p1.x - p0.x;
  c[0] = u.x.dot(dp);
  c[1] = atan2(u.x.dot(a.cross(b)), a.dot(b));
  c[2] = u.xd.dot(dp) + u.x.dot(p1.xd - p0.xd);
  c[3] = u.x.dot(f1.R * f1.w - f0.R * f0.w);
}

// world force F at body point s
template <class T>
void point_force(const Vec3& sB, const Vec3& F, const Frame<T>& f, GenForce<T>& g) {
  const V3<T> s = sB.cast<T>(), Fw = F.cast<T>();
  add_force_at(f, s, Fw, g.Q[0]);
  g.power += Fw.dot(point_rate(f, s));
}

}  // namespace twinbody::spatial
