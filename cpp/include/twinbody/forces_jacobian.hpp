// Derivatives of the applied forces, the drive power and the damper dissipation with respect to
// q and v, added through an accumulator (accum.hpp) for the IDA Jacobian.
//
// Spring (planar), d = p1 - p0, L = |d|, u = d/L, Ld = u . dd/dt, f(L, Ld) (forces/spring.hpp) with
// the tangents k = df/dL, c = df/dLd (a linear spring's stiffness and damping), F = f u:
//   dF = Kd dd + Kv d(dd/dt),  Kd = (f/L)(I - u u^T) + k u u^T + c u ((I - u u^T) dd/dt / L)^T,  Kv = c u u^T
//   Q0 = (F, Q0 . F), Q1 = (-F, -Q1 . F);  dQ_k/dtheta_k gets the extra term -+P_k . F.
//   dd/dq_k = +-G_k, d(dd/dt)/dtheta_k = -+P_k w_k, d(dd/dt)/dv_k = +-G_k   (upper sign body 1)
// A linear spring's damper dissipates D = c Ld^2; a law's force has the power P = -f Ld (its
// dependence on the scene's probes: state_laws.cpp).
// A particle's blocks are the first two rows / columns (its P is zero, it has no theta).
#pragma once
#include "forces/spring.hpp"
#include "kernels.hpp"

namespace twinbody {

// rows of Q: row_v + iv;  columns: col_q + iq (q-derivatives), col_v + iv (v-derivatives).
// Adds  scale * dQ/dq, scale * dQ/dv  and, when row_power/row_diss >= 0, scale * dP/d(q,v) and
// scale * dD/d(q,v) to those rows.
template <class Acc>
void add_force_jacobian(const Model& m, const Data& d, double t, int row_v, int col_q, int col_v,
                        int row_power, int row_diss, double scale, Acc& acc) {
  for (size_t i = 0; i < m.springs.size(); ++i) {
    const Spring& sp = m.springs[i];
    const SpringState s = spring_state(m, d, static_cast<int>(i), t);
    const SpringTangent tg = spring_tangent(m, sp, d.probe.data(), s.L, s.Ld, s.L0, t);
    const BodyFrame* f[2] = {&d.frame(sp.body[0]), &d.frame(sp.body[1])};
    const Vec2 P[2] = {s.P0, s.P1};
    const Vec2 Qv[2] = {Vec2(-s.P0.y(), s.P0.x()), Vec2(-s.P1.y(), s.P1.x())};
    const Vec2 ddot = f[1]->v + Qv[1] * f[1]->w - f[0]->v - Qv[0] * f[0]->w;
    const Mat2 uu = s.u * s.u.transpose();
    const Mat2 Ip = Mat2::Identity() - uu;
    const double Linv = s.L > 0.0 ? 1.0 / s.L : 0.0;
    const Vec2 dLd_dd = Ip * ddot * Linv;  // d(Ld)/dd
    const Mat2 Kd = s.f * Linv * Ip + tg.kt * uu + tg.ct * s.u * dLd_dd.transpose();
    const Mat2 Kv = tg.ct * uu;
    const Vec2 F = s.f * s.u;
    for (int l = 0; l < 2; ++l) {  // derivative with respect to body l
      if (sp.body[l] == kGround) continue;
      const double sl = l == 1 ? 1.0 : -1.0;
      const Body& bl = m.bodies[sp.body[l]];
      // dd/dq_l (2x3), d(ddot)/dq_l (2x3), d(ddot)/dv_l (2x3)
      Eigen::Matrix<double, 2, 3> Dq, Ddq, Ddv;
      Dq << sl, 0, sl * Qv[l].x(), 0, sl, sl * Qv[l].y();
      Ddq.setZero();
      Ddq.col(2) = -sl * P[l] * f[l]->w;
      Ddv = Dq;
      const Eigen::Matrix<double, 2, 3> dFq = Kd * Dq + Kv * Ddq;
      const Eigen::Matrix<double, 2, 3> dFv = Kv * Ddv;
      for (int k = 0; k < 2; ++k) {  // force on body k
        if (sp.body[k] == kGround) continue;
        const double sk = k == 0 ? 1.0 : -1.0;  // body 0 gets +F, body 1 gets -F
        const Body& bk = m.bodies[sp.body[k]];
        Eigen::Matrix<double, 3, 3> dQq, dQv;
        dQq.topRows<2>() = sk * dFq;
        dQq.row(2) = sk * Qv[k].transpose() * dFq;
        dQv.topRows<2>() = sk * dFv;
        dQv.row(2) = sk * Qv[k].transpose() * dFv;
        if (k == l) dQq(2, 2) += sk * (-P[k].dot(F));
        for (int r = 0; r < bk.nv; ++r)  // a particle has no theta row / column (its P is zero)
          for (int c = 0; c < bl.nv; ++c) {
            acc.add(row_v + bk.iv + r, col_q + bl.iq + c, scale * dQq(r, c));
            acc.add(row_v + bk.iv + r, col_v + bl.iv + c, scale * dQv(r, c));
          }
      }
      const Eigen::Matrix<double, 1, 3> dLdq = dLd_dd.transpose() * Dq + s.u.transpose() * Ddq;
      const Eigen::Matrix<double, 1, 3> dLdv = s.u.transpose() * Ddv;
      if (row_diss >= 0 && sp.law < 0 && sp.c != 0.0) {  // D = c Ld^2
        for (int c = 0; c < bl.nv; ++c) {
          acc.add(row_diss, col_q + bl.iq + c, scale * 2.0 * sp.c * s.Ld * dLdq(c));
          acc.add(row_diss, col_v + bl.iv + c, scale * 2.0 * sp.c * s.Ld * dLdv(c));
        }
      }
      if (row_power >= 0 && sp.law >= 0) {  // P = -f Ld, dL/dq_l = u^T Dq
        const Eigen::Matrix<double, 1, 3> dLq = s.u.transpose() * Dq;
        const Eigen::Matrix<double, 1, 3> dPq = -(tg.kt * dLq + tg.ct * dLdq) * s.Ld - s.f * dLdq;
        const Eigen::Matrix<double, 1, 3> dPv = -(tg.ct * s.Ld + s.f) * dLdv;
        for (int c = 0; c < bl.nv; ++c) {
          acc.add(row_power, col_q + bl.iq + c, scale * dPq(c));
          acc.add(row_power, col_v + bl.iv + c, scale * dPv(c));
        }
      }
    }
  }
  for (const PointForce& pf : m.forces) {
    if (pf.body == kGround) continue;
    const Body& b = m.bodies[pf.body];
    const BodyFrame& f = d.frames[pf.body];
    const Vec2 F(law_value(m, d, pf.law[0], t), law_value(m, d, pf.law[1], t));
    const Vec2 P = f.offset(pf.s);
    const Vec2 Qp(-P.y(), P.x());
    const bool rot = b.nv == 3;  // particles: no theta column
    if (rot) acc.add(row_v + b.iv + 2, col_q + b.iq + 2, scale * (-P.dot(F)));
    if (row_power >= 0) {  // P = F . (v + Qp w)
      if (rot) acc.add(row_power, col_q + b.iq + 2, scale * (-P.dot(F) * f.w));
      acc.add(row_power, col_v + b.iv, scale * F.x());
      acc.add(row_power, col_v + b.iv + 1, scale * F.y());
      if (rot) acc.add(row_power, col_v + b.iv + 2, scale * F.dot(Qp));
    }
  }
  if (row_power >= 0) {
    for (const Actuator& a : m.actuators) {
      const JointDef& j = m.joints[a.joint];
      const double T = law_value(m, d, a.law, t);
      for (int k = 0; k < 2; ++k)
        if (j.body[k] != kGround && m.bodies[j.body[k]].rigid()) acc.add(row_power, col_v + m.bodies[j.body[k]].iv + 2, scale * (k == 1 ? T : -T));
    }
    for (const Torque& tq : m.torques) {
      const double T = law_value(m, d, tq.law, t);
      if (tq.body != kGround && m.bodies[tq.body].rigid()) acc.add(row_power, col_v + m.bodies[tq.body].iv + 2, scale * T);
      if (tq.reaction != kGround && m.bodies[tq.reaction].rigid()) acc.add(row_power, col_v + m.bodies[tq.reaction].iv + 2, -scale * T);
    }
  }
}

}  // namespace twinbody
