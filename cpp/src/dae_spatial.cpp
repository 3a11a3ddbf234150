// The IDA Jacobian of spatial scenes. Element by element (body, joint, force element), the same
// templated code the residual runs is evaluated with forward-mode automatic differentiation over
// the coordinates and velocities of the element's (at most two) bodies, x = [q0, v0, q1, v1]
// (26 seeds); terms linear in multipliers and in y' are added directly.
#include "twinbody/dae.hpp"
#include "twinbody/dual.hpp"
#include "twinbody/joint_list.hpp"
#include "twinbody/spatial_forces.hpp"

namespace twinbody {

namespace {

namespace sp = spatial;

// The seeded state of an element's bodies, and where each seed lives in y. Seeds per rigid body
// that is not the ground: 13 (7 coordinates + 6 velocities) or 7 (coordinates only, for
// quantities whose velocity dependence is linear and known, such as G v); per particle 6 or 3.
// The derivative vectors hold Bodies x PerBody seeds rounded up to a multiple of 4 (whole AVX
// registers: the robot's Jacobian 72 -> 42 us against 14 and 26); nseeds the count in use (the
// rest stay zero).
template <int Bodies, int PerBody = 13>
struct Element {
  static constexpr int kSeeds = (Bodies * PerBody + 3) / 4 * 4;
  static constexpr int N = kSeeds;
  using AD = Dual<N>;
  static constexpr bool kSeedsV = PerBody == 13;
  int body[2];
  sp::Frame<AD> f[2];
  sp::Q4<AD> e[2];  // quaternions (ground, particles: unused)
  int col[kSeeds];  // column in y of seed k
  int nseeds = 0;

  Element(const Model& m, const DaeLayout& L, int b0, int b1, const double* y) : body{b0, b1} {
    int off = 0;
    for (int k = 0; k < 2; ++k) {
      if (body[k] == kGround) continue;
      const Body& b = m.bodies[body[k]];
      if (!b.rigid()) {  // particle: (r, rdot), identity rotation, zero angular velocity
        for (int i = 0; i < 3; ++i) {
          f[k].r[i] = AD(y[L.iq + b.iq + i], N, off + i);
          col[off + i] = L.iq + b.iq + i;
          if constexpr (kSeedsV) {
            f[k].v[i] = AD(y[L.iv + b.iv + i], N, off + 3 + i);
            col[off + 3 + i] = L.iv + b.iv + i;
          } else {
            f[k].v[i] = AD(y[L.iv + b.iv + i]);
          }
        }
        off += kSeedsV ? 6 : 3;
        continue;
      }
      AD q[7], v[6];
      for (int i = 0; i < 7; ++i) {
        q[i] = AD(y[L.iq + b.iq + i], N, off + i);
        col[off + i] = L.iq + b.iq + i;
      }
      for (int i = 0; i < 6; ++i) {
        if constexpr (kSeedsV) {
          v[i] = AD(y[L.iv + b.iv + i], N, off + 7 + i);
          col[off + 7 + i] = L.iv + b.iv + i;
        } else {
          v[i] = AD(y[L.iv + b.iv + i]);
        }
      }
      f[k] = sp::make_frame<AD>(q, v);
      e[k] = sp::Q4<AD>(q[3], q[4], q[5], q[6]);
      off += PerBody;
    }
    nseeds = off;
  }

  // an active zero: sums start from it (fixed-size derivatives: all zero)
  AD zero() const { return AD(0.0); }

  // add scale * d(value)/dx to row `row` (fixed-size derivatives: a constant has zeros)
  template <class Acc>
  void add(Acc& acc, int row, const AD& value, double scale = 1.0) const {
    for (int k = 0; k < nseeds; ++k) acc.add(row, col[k], scale * value.derivatives()[k]);
  }
};

template <class J, class E>
void eval_rows(const JointDef& def, const E& el, sp::Rows<typename E::AD>& o) {
  if constexpr (J::kDim == 3) J::eval(def, el.f[0], el.f[1], o);
}

template <class E>
void joint_rows_ad(const JointDef& def, const E& el, sp::Rows<typename E::AD>& o) {
  switch (def.type) {
#define TB_JOINT_AD(id, T, kw, dim)    \
  case id:                              \
    eval_rows<joints::T, E>(def, el, o); \
    break;
    TWINBODY_JOINT_TYPES(TB_JOINT_AD)
#undef TB_JOINT_AD
    default:
      break;
  }
}

// the generalized forces of one force element, as a function of its bodies' states
template <class E, class Acc>
void add_gen_force(const Model& m, const DaeLayout& L, const E& el, const sp::GenForce<typename E::AD>& g, Acc& acc) {
  for (int k = 0; k < 2; ++k) {
    if (el.body[k] == kGround) continue;
    const Body& b = m.bodies[el.body[k]];
    for (int c = 0; c < b.nv; ++c) el.add(acc, L.iv + b.iv + c, g.Q[k][c], -1.0);
  }
  if (L.iw >= 0) el.add(acc, L.iw, g.power, -1.0);
  if (L.id >= 0) el.add(acc, L.id, g.dissipation, -1.0);
}

// the generalized forces of one force element
template <class E, class Acc>
void force_element_n(const Model& m, const Data& d, const DaeLayout& L, double t, const Spring& s, const E& el, Acc& acc) {
  sp::GenForce<typename E::AD> g;
  sp::spring_force(s, el.f[0], el.f[1], s.length_law >= 0 ? m.laws[s.length_law].eval(t) : s.L0, g);
  add_gen_force(m, L, el, g, acc);
}
template <class E, class Acc>
void force_element_n(const Model& m, const Data& d, const DaeLayout& L, double t, const Torque& tq, const E& el, Acc& acc) {
  sp::GenForce<typename E::AD> g;
  sp::torque_force(tq.axis, el.f[0], el.f[1], law_value(m, d, tq.law, t), g);
  add_gen_force(m, L, el, g, acc);
}
template <class E, class Acc>
void force_element_n(const Model& m, const Data& d, const DaeLayout& L, double t, const PointForce& pf, const E& el, Acc& acc) {
  sp::GenForce<typename E::AD> g;
  sp::point_force(pf.s, Vec3(law_value(m, d, pf.law[0], t), law_value(m, d, pf.law[1], t), law_value(m, d, pf.law[2], t)), el.f[0], g);
  add_gen_force(m, L, el, g, acc);
}
template <class E, class Acc>
void force_element_n(const Model& m, const Data& d, const DaeLayout& L, double t, const Actuator& a, const E& el, Acc& acc) {
  sp::GenForce<typename E::AD> g;
  sp::actuator_force(m.joints[a.joint], a.kind, el.f[0], el.f[1], law_value(m, d, a.law, t), g);
  add_gen_force(m, L, el, g, acc);
}

// one joint: G^T lambda in the dynamics, B^T mu in the kinematics (GGL), its constraint rows
template <class E, class Acc>
void joint_element(const Model& m, const DaeLayout& L, const JointDef& def, const E& el, const double* y,
                   const double* yp, double cj, Acc& acc) {
  const double a2 = 2.0 * L.alpha, b2 = L.beta * L.beta;
  using AD = typename E::AD;
  {
    sp::Rows<AD> o;
    joint_rows_ad(def, el, o);
    const double* lam = y + L.il + def.row;
    const double* mu = L.im >= 0 ? y + L.im + def.row : nullptr;
    for (int k = 0; k < 2; ++k) {
      if (def.body[k] == kGround) continue;
      const Body& b = m.bodies[def.body[k]];
      const Eigen::Matrix<AD, 6, 6>& G = k == 0 ? o.G0 : o.G1;
      for (int c = 0; c < b.nv; ++c) {  // dynamics: G^T lambda
        AD s = el.zero();
        for (int r = 0; r < def.rows; ++r) {
          s += G(r, c) * lam[r];
          acc.add(L.iv + b.iv + c, L.il + def.row + r, G(r, c).value());
        }
        el.add(acc, L.iv + b.iv + c, s);
      }
      if (mu) {  // GGL kinematics: B^T mu,  B = [G_r, G_w 2 L(e)] (a particle: B = G_r)
        for (int c = 0; c < 3; ++c) {
          AD s = el.zero();
          for (int r = 0; r < def.rows; ++r) {
            s += G(r, c) * mu[r];
            acc.add(L.iq + b.iq + c, L.im + def.row + r, G(r, c).value());
          }
          el.add(acc, L.iq + b.iq + c, s);
        }
      }
      if (mu && b.rigid()) {
        const sp::Q4<AD>& e = el.e[k];
        const Eigen::Matrix<AD, 3, 4> Lk = sp::Lmat<AD>(e);
        for (int i = 0; i < 4; ++i) {
          AD s = el.zero();
          for (int r = 0; r < def.rows; ++r) {
            AD Bri = el.zero();
            for (int c = 0; c < 3; ++c) Bri += G(r, 3 + c) * 2.0 * Lk(c, i);
            s += Bri * mu[r];
            acc.add(L.iq + b.iq + 3 + i, L.im + def.row + r, Bri.value());
          }
          el.add(acc, L.iq + b.iq + 3 + i, s);
        }
      }
    }
    for (int r = 0; r < def.rows; ++r) {
      const int row = def.row + r;
      if (L.is_removed(row)) continue;  // lambda_row = 0 (add_removed_rows)
      switch (L.form) {
        case Formulation::GGL:
          el.add(acc, L.il + row, o.C[r]);
          el.add(acc, L.im + row, o.Cd[r]);  // d/dq (and d/dv when v is seeded)
          if constexpr (!E::kSeedsV) {       // d(G v)/dv = G
            for (int k = 0; k < 2; ++k) {
              if (def.body[k] == kGround) continue;
              const Body& b = m.bodies[def.body[k]];
              const Eigen::Matrix<AD, 6, 6>& G = k == 0 ? o.G0 : o.G1;
              for (int c = 0; c < b.nv; ++c) acc.add(L.im + row, L.iv + b.iv + c, G(r, c).value());
            }
          }
          break;
        case Formulation::Index3:
          el.add(acc, L.il + row, o.C[r]);
          break;
        case Formulation::Index1: {
          AD s = el.zero();
          s += -o.gamma[r];
          s += a2 * o.Cd[r];
          s += b2 * o.C[r];
          for (int k = 0; k < 2; ++k) {
            if (def.body[k] == kGround) continue;
            const Body& b = m.bodies[def.body[k]];
            const Eigen::Matrix<AD, 6, 6>& G = k == 0 ? o.G0 : o.G1;
            for (int c = 0; c < b.nv; ++c) {
              s += G(r, c) * yp[L.iv + b.iv + c];
              acc.add(L.il + row, L.iv + b.iv + c, cj * G(r, c).value());
            }
          }
          el.add(acc, L.il + row, s);
          break;
        }
      }
    }
  }

}

template <class Elem, class Acc>
void force_element(const Model& m, const Data& d, const DaeLayout& L, double t, const Elem& x, int b0, int b1,
                   const double* y, Acc& acc) {
  if (b0 == kGround && b1 == kGround) return;
  if (b0 == kGround || b1 == kGround)
    force_element_n(m, d, L, t, x, Element<1>(m, L, b0, b1, y), acc);
  else
    force_element_n(m, d, L, t, x, Element<2>(m, L, b0, b1, y), acc);
}

}  // namespace

template <class Acc>
void dae_jacobian_spatial(const Model& m, Data& d, const DaeLayout& L, double t, const double* y, const double* yp,
                          double cj, Acc& acc) {
  // bodies: kinematics, inertia, gyroscopic terms, normalization (by hand: simple and exact)
  for (const Body& b : m.bodies) {
    const int rq = L.iq + b.iq, rv = L.iv + b.iv;
    for (int i = 0; i < 3; ++i) {
      acc.add(rq + i, rq + i, cj);
      acc.add(rq + i, rv + i, -1.0);
      acc.add(rv + i, rv + i, cj * b.mass);
    }
    if (!b.rigid()) continue;  // a particle: r' = rdot, m rdot' = F
    const Eigen::Map<const Eigen::Vector4d> e(y + rq + 3);
    const Eigen::Map<const Vec3> w(y + rv + 3);
    const double mu_n = y[L.in + b.inorm];
    const Eigen::Matrix<double, 3, 4> Le = sp::Lmat<double>(e);
    for (int i = 0; i < 4; ++i) {
      // ke = e' - 1/2 L(e)^T w + 2 mu_n e;  L(e)^T w is linear in e
      Eigen::Vector4d ei = Eigen::Vector4d::Zero();
      ei[i] = 1.0;
      const Eigen::Vector4d col = -0.5 * sp::Lmat<double>(ei).transpose() * w;
      for (int r = 0; r < 4; ++r) acc.add(rq + 3 + r, rq + 3 + i, col[r] + (r == i ? cj + 2.0 * mu_n : 0.0));
      acc.add(rq + 3 + i, L.in + b.inorm, 2.0 * e[i]);
      acc.add(L.in + b.inorm, rq + 3 + i, 2.0 * e[i]);
      for (int c = 0; c < 3; ++c) acc.add(rq + 3 + i, rv + 3 + c, -0.5 * Le(c, i));
    }
    // J w' + w x J w: d/dw = [w]x J - [J w]x
    const Eigen::Matrix3d Dg = sp::skew<double>(w) * b.inertia3 - sp::skew<double>(Vec3(b.inertia3 * w));
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) acc.add(rv + 3 + r, rv + 3 + c, cj * b.inertia3(r, c) + Dg(r, c));
  }

  // joints: index-1 rows depend non-linearly on v (gamma): seed q and v; otherwise q only
  for (const JointDef& def : m.joints) {
    const bool one = def.body[0] == kGround || def.body[1] == kGround;
    if (L.form == Formulation::Index1) {
      if (one)
        joint_element(m, L, def, Element<1>(m, L, def.body[0], def.body[1], y), y, yp, cj, acc);
      else
        joint_element(m, L, def, Element<2>(m, L, def.body[0], def.body[1], y), y, yp, cj, acc);
    } else {
      if (one)
        joint_element(m, L, def, Element<1, 7>(m, L, def.body[0], def.body[1], y), y, yp, cj, acc);
      else
        joint_element(m, L, def, Element<2, 7>(m, L, def.body[0], def.body[1], y), y, yp, cj, acc);
    }
  }
  if (!m.probes.empty()) update_frames(m, d, y + L.iq, y + L.iv);  // the probes the state laws read
  for (const Spring& sp_ : m.springs) force_element(m, d, L, t, sp_, sp_.body[0], sp_.body[1], y, acc);
  for (const Torque& tq : m.torques) force_element(m, d, L, t, tq, tq.body, tq.reaction, y, acc);
  for (const PointForce& pf : m.forces) force_element(m, d, L, t, pf, pf.body, kGround, y, acc);
  for (const Actuator& a : m.actuators)
    force_element(m, d, L, t, a, m.joints[a.joint].body[0], m.joints[a.joint].body[1], y, acc);
  if (!m.probes.empty()) add_state_law_jacobian(m, d, L, t, y, acc);
  if (L.iw >= 0) acc.add(L.iw, L.iw, cj);
  if (L.id >= 0) acc.add(L.id, L.id, cj);
  add_removed_rows(L, acc);
}

template void dae_jacobian_spatial<DenseAcc>(const Model&, Data&, const DaeLayout&, double, const double*,
                                             const double*, double, DenseAcc&);
template void dae_jacobian_spatial<DenseColAcc>(const Model&, Data&, const DaeLayout&, double, const double*, const double*,
                                                double, DenseColAcc&);
template void dae_jacobian_spatial<SparseAcc>(const Model&, Data&, const DaeLayout&, double, const double*,
                                              const double*, double, SparseAcc&);
template void dae_jacobian_spatial<PatternAcc>(const Model&, Data&, const DaeLayout&, double, const double*,
                                               const double*, double, PatternAcc&);

}  // namespace twinbody
