// State laws (timefn.hpp, "State laws"): the probes' values at a state, and the part of the MBD
// Jacobian that comes from a law's dependence on the state.
//
// A drive element's generalized force is linear in its law's value u: Q = u Qhat(q, v), power
// P = u Phat(q, v). The force Jacobians (forces_jacobian.hpp, dae_spatial.cpp) differentiate Q at
// a fixed u; this adds Qhat (du/dy) and Phat (du/dy), with du/dy = sum_k (du/dx_k)(dx_k/dy): the
// law's partial derivatives du/dx_k by its evaluator on dual numbers (exact), the probes'
// dx_k/dy in closed form (bodies, planar joints) or by forward-mode differentiation of the
// joint-coordinate code (spatial joints, spatial_forces.hpp's joint_coordinates).
#include "twinbody/dae.hpp"
#include "twinbody/dual.hpp"
#include "twinbody/forces/spring.hpp"
#include "twinbody/joint_list.hpp"
#include "twinbody/joints/prismatic2d.hpp"
#include "twinbody/spatial_forces.hpp"

namespace twinbody {

namespace sp = spatial;

// planar: from q and v; spatial: from the frames in d (q, v unused)
void eval_probes(const Model& m, Data& d, const double* q, const double* v) {
  for (size_t i = 0; i < m.probes.size(); ++i) {
    const Probe& p = m.probes[i];
    double x = 0.0;
    switch (p.kind) {
      case ProbeKind::BodyQ:  // spatial: from the frames (the FE path passes no q, v)
        x = m.dim == 3 ? d.frames3[p.index].r[p.comp] : q[m.bodies[p.index].iq + p.comp];
        break;
      case ProbeKind::BodyV:
        x = m.dim == 3 ? d.frames3[p.index].v[p.comp] : (v ? v[m.bodies[p.index].iv + p.comp] : 0.0);
        break;
      case ProbeKind::JointQ:
      case ProbeKind::JointQd: {
        const JointDef& def = m.joints[p.index];
        const bool rate = p.kind == ProbeKind::JointQd;
        if (m.dim == 2 && p.comp == 0) {  // planar prismatic: the translation u . d and its rate
          double c, cd;
          joints::planar_translation(def, d.frame(def.body[0]), d.frame(def.body[1]), c, cd);
          x = rate ? cd : c;
        } else if (m.dim == 2) {  // planar revolute: theta1 - theta0 (continuous: the bodies' angles), w1 - w0
          for (int k = 0; k < 2; ++k) {
            const int b = def.body[k];
            if (b == kGround || !m.bodies[b].rigid()) continue;
            const double a = rate ? (v ? v[m.bodies[b].iv + 2] : 0.0) : q[m.bodies[b].iq + 2];
            x += k == 1 ? a : -a;
          }
        } else {
          double c[4];
          joints::spatial_coordinates(def, d.frame3(def.body[0]), d.frame3(def.body[1]), c);
          x = c[(rate ? 2 : 0) + p.comp];
        }
        break;
      }
      case ProbeKind::Input: x = d.input[p.index]; break;
    }
    d.probe[i] = x;
  }
}

namespace {

constexpr int kProbeSeeds = 26;  // two spatial rigid bodies, (q, v) each: 13 + 13
constexpr int kMaxGrad = kLawMaxVars * kProbeSeeds;

// d(probe)/dy as (column, value) pairs; returns their number (<= kProbeSeeds)
int probe_gradient(const Model& m, const Data& d, const DaeLayout& L, const Probe& p, const double* y, int* col,
                   double* val) {
  switch (p.kind) {
    case ProbeKind::BodyQ:
      col[0] = L.iq + m.bodies[p.index].iq + p.comp;
      val[0] = 1.0;
      return 1;
    case ProbeKind::BodyV:
      col[0] = L.iv + m.bodies[p.index].iv + p.comp;
      val[0] = 1.0;
      return 1;
    case ProbeKind::Input:  // held between restarts: a constant to IDA
      return 0;
    case ProbeKind::JointQ:
    case ProbeKind::JointQd:
      break;
  }
  const JointDef& def = m.joints[p.index];
  const bool rate = p.kind == ProbeKind::JointQd;
  int n = 0;
  if (m.dim == 2 && p.comp == 0) {  // the planar translation, by forward differentiation of its code
    using AD = Dual<12>;
    PlanarFrame<AD> f[2];
    for (int k = 0; k < 2; ++k) {
      const int b = def.body[k];
      if (b == kGround) {
        f[k].r = PlanarFrame<AD>::V2(AD(d.ground.r.x()), AD(d.ground.r.y()));
        f[k].c = AD(d.ground.c);
        f[k].s = AD(d.ground.s);
        continue;
      }
      const Body& body = m.bodies[b];
      AD qa[3], va[3];
      for (int i = 0; i < body.nv; ++i) {
        qa[i] = AD(y[L.iq + body.iq + i], 12, n);
        col[n++] = L.iq + body.iq + i;
        va[i] = AD(y[L.iv + body.iv + i], 12, n);
        col[n++] = L.iv + body.iv + i;
      }
      f[k].r = PlanarFrame<AD>::V2(qa[0], qa[1]);
      f[k].v = PlanarFrame<AD>::V2(va[0], va[1]);
      if (body.rigid()) {
        f[k].c = cos(qa[2]);
        f[k].s = sin(qa[2]);
        f[k].w = va[2];
      }
    }
    AD c, cd;
    joints::planar_translation(def, f[0], f[1], c, cd);
    const AD& r = rate ? cd : c;
    for (int i = 0; i < n; ++i) val[i] = r.d[i];
    return n;
  }
  if (m.dim == 2) {
    for (int k = 0; k < 2; ++k) {
      const int b = def.body[k];
      if (b == kGround || !m.bodies[b].rigid()) continue;
      col[n] = rate ? L.iv + m.bodies[b].iv + 2 : L.iq + m.bodies[b].iq + 2;
      val[n++] = k == 1 ? 1.0 : -1.0;
    }
    return n;
  }
  using AD = Dual<kProbeSeeds>;
  sp::Frame<AD> f[2];
  for (int k = 0; k < 2; ++k) {
    const int b = def.body[k];
    if (b == kGround) continue;
    const Body& body = m.bodies[b];
    const int nq = body.rigid() ? 7 : 3, nv = body.rigid() ? 6 : 3;
    AD qa[7], va[6];
    for (int i = 0; i < nq; ++i) {
      qa[i] = AD(y[L.iq + body.iq + i], kProbeSeeds, n);
      col[n++] = L.iq + body.iq + i;
    }
    for (int i = 0; i < nv; ++i) {
      va[i] = AD(y[L.iv + body.iv + i], kProbeSeeds, n);
      col[n++] = L.iv + body.iv + i;
    }
    if (body.rigid()) {
      f[k] = sp::make_frame<AD>(qa, va);
    } else {
      f[k].r = sp::V3<AD>(qa[0], qa[1], qa[2]);
      f[k].v = sp::V3<AD>(va[0], va[1], va[2]);
    }
  }
  AD c[4];
  joints::spatial_coordinates(def, f[0], f[1], c);
  const AD& r = c[(rate ? 2 : 0) + p.comp];
  for (int i = 0; i < n; ++i) val[i] = r.d[i];
  (void)d;
  return n;
}

// d(law i)/dy at t through the scene's probes, as (column, value) pairs (a column may repeat);
// returns their number. own: a spring law's deflection and rate (their part: the spring's
// Jacobian, forces/spring.hpp), else null.
int law_gradient(const Model& m, const Data& d, const DaeLayout& L, int i, double t, const double* y, int* col,
                 double* val, const double* own = nullptr) {
  const TimeLaw& law = m.laws[i];
  double x[kLawMaxVars];
  spring_slots<double>(law, d.probe.data(), own ? own[0] : 0.0, own ? own[1] : 0.0, x);
  using D = Dual<kLawMaxVars>;
  D xs[kLawMaxVars];
  const int nvars = static_cast<int>(law.vars.size());
  for (int k = 0; k < nvars; ++k) xs[k] = D(x[k], kLawMaxVars, k);
  const D u = law.eval_segment_t<D>(law.segment(t), t, xs);
  int n = 0;
  for (int k = 0; k < nvars; ++k) {
    if (law.vars[k] < 0) continue;  // the spring's own slots
    const int np = probe_gradient(m, d, L, m.probes[law.vars[k]], y, col + n, val + n);
    for (int j = 0; j < np; ++j) val[n + j] *= u.d[k];
    n += np;
  }
  return n;
}

// rows of a unit generalized force Qhat on a body (nv of them), its power Phat
struct UnitForce {
  int body[2] = {kGround, kGround};
  double Q[2][6] = {{0, 0, 0, 0, 0, 0}, {0, 0, 0, 0, 0, 0}};
  double P = 0.0;
};

template <class Acc>
void add_outer(const Model& m, const DaeLayout& L, const UnitForce& e, int n, const int* col, const double* val,
               Acc& acc) {
  for (int k = 0; k < 2; ++k) {
    if (e.body[k] == kGround) continue;
    const Body& b = m.bodies[e.body[k]];
    for (int r = 0; r < b.nv; ++r)
      for (int j = 0; j < n; ++j) acc.add(L.iv + b.iv + r, col[j], -e.Q[k][r] * val[j]);
  }
  if (L.iw >= 0)
    for (int j = 0; j < n; ++j) acc.add(L.iw, col[j], -e.P * val[j]);
}

void from_gen(const sp::GenForce<double>& g, int b0, int b1, UnitForce& e) {
  e.body[0] = b0;
  e.body[1] = b1;
  for (int k = 0; k < 2; ++k)
    for (int r = 0; r < 6; ++r) e.Q[k][r] = g.Q[k][r];
  e.P = g.power;
}

// planar: a unit torque on b (rigid), the opposite on r
UnitForce planar_torque(const Model& m, const Data& d, int b, int r) {
  UnitForce e;
  const int bs[2] = {b, r};
  for (int k = 0; k < 2; ++k) {
    if (bs[k] == kGround || !m.bodies[bs[k]].rigid()) continue;
    e.body[k] = bs[k];
    e.Q[k][2] = k == 0 ? 1.0 : -1.0;
    e.P += (k == 0 ? 1.0 : -1.0) * d.frames[bs[k]].w;
  }
  return e;
}

// a unit tension of spring i: +u on body 0 at its point, -u on body 1 at its, the power -Ld; own
// gets the deflection and its rate
UnitForce spring_unit(const Model& m, const Data& d, int i, double t, double* own) {
  const Spring& s = m.springs[i];
  UnitForce e;
  if (m.dim == 2) {
    const SpringState st = spring_state(m, d, i, t);
    const Vec2 P[2] = {st.P0, st.P1};
    for (int k = 0; k < 2; ++k) {
      if (s.body[k] == kGround) continue;
      const double sg = k == 0 ? 1.0 : -1.0;
      e.body[k] = s.body[k];
      e.Q[k][0] = sg * st.u.x();
      e.Q[k][1] = sg * st.u.y();
      e.Q[k][2] = sg * (P[k].x() * st.u.y() - P[k].y() * st.u.x());  // a particle has no third row (nv = 2)
    }
    e.P = -st.Ld;
    own[0] = st.L - st.L0;
    own[1] = st.Ld;
    return e;
  }
  const sp::Frame<double>&f0 = d.frame3(s.body[0]), &f1 = d.frame3(s.body[1]);
  const sp::Attached<double> p0 = sp::point(f0, Vec3(s.s[0])), p1 = sp::point(f1, Vec3(s.s[1]));
  const Vec3 dx = p1.x - p0.x;
  const double Ln = dx.norm();
  const Vec3 u = Ln > 0.0 ? Vec3(dx / Ln) : Vec3(Vec3::UnitX());
  sp::GenForce<double> g;
  sp::add_force_at(f0, Vec3(s.s[0]), u, g.Q[0]);
  sp::add_force_at(f1, Vec3(s.s[1]), Vec3(-u), g.Q[1]);
  from_gen(g, s.body[0], s.body[1], e);
  own[1] = u.dot(p1.xd - p0.xd);
  e.P = -own[1];
  own[0] = Ln - free_length(m, s, t);
  return e;
}

bool reads_probes(const TimeLaw& law) {
  for (int v : law.vars)
    if (v >= 0) return true;
  return false;
}

}  // namespace

template <class Acc>
void add_state_law_jacobian(const Model& m, const Data& d, const DaeLayout& L, double t, const double* y, Acc& acc) {
  int col[kMaxGrad];
  double val[kMaxGrad];
  const bool planar = m.dim == 2;
  for (const Torque& tq : m.torques) {
    if (!m.state_law(tq.law)) continue;
    UnitForce e;
    if (planar) {
      e = planar_torque(m, d, tq.body, tq.reaction);
    } else {
      sp::GenForce<double> g;
      sp::torque_force(tq.axis, d.frame3(tq.body), d.frame3(tq.reaction), 1.0, g);
      from_gen(g, tq.body, tq.reaction, e);
    }
    add_outer(m, L, e, law_gradient(m, d, L, tq.law, t, y, col, val), col, val, acc);
  }
  for (const Actuator& a : m.actuators) {
    if (!m.state_law(a.law)) continue;
    const JointDef& j = m.joints[a.joint];
    UnitForce e;
    if (planar) {
      e = planar_torque(m, d, j.body[1], j.body[0]);
    } else {
      sp::GenForce<double> g;
      sp::actuator_force(j, a.kind, d.frame3(j.body[0]), d.frame3(j.body[1]), 1.0, g);
      from_gen(g, j.body[0], j.body[1], e);
    }
    add_outer(m, L, e, law_gradient(m, d, L, a.law, t, y, col, val), col, val, acc);
  }
  for (size_t i = 0; i < m.springs.size(); ++i) {  // a tension law's dependence on the scene's probes
    const int law = m.springs[i].law;
    if (law < 0 || !reads_probes(m.laws[law])) continue;
    double own[2];
    const UnitForce e = spring_unit(m, d, static_cast<int>(i), t, own);
    add_outer(m, L, e, law_gradient(m, d, L, law, t, y, col, val, own), col, val, acc);
  }
  for (const PointForce& pf : m.forces) {
    if (pf.body == kGround) continue;
    for (int c = 0; c < m.dim; ++c) {
      if (!m.state_law(pf.law[c])) continue;
      UnitForce e;
      e.body[0] = pf.body;
      if (planar) {
        const BodyFrame& f = d.frames[pf.body];
        const Vec2 P = f.offset(pf.s), F(c == 0 ? 1.0 : 0.0, c == 1 ? 1.0 : 0.0);
        e.Q[0][c] = 1.0;
        e.Q[0][2] = P.x() * F.y() - P.y() * F.x();  // a particle has no third row (nv = 2)
        e.P = F.dot(f.v + Vec2(-P.y(), P.x()) * f.w);
      } else {
        sp::GenForce<double> g;
        sp::point_force(pf.s, Vec3::Unit(c), d.frame3(pf.body), g);
        from_gen(g, pf.body, kGround, e);
      }
      add_outer(m, L, e, law_gradient(m, d, L, pf.law[c], t, y, col, val), col, val, acc);
    }
  }
}

template void add_state_law_jacobian<DenseAcc>(const Model&, const Data&, const DaeLayout&, double, const double*,
                                               DenseAcc&);
template void add_state_law_jacobian<DenseColAcc>(const Model&, const Data&, const DaeLayout&, double,
                                                  const double*, DenseColAcc&);
template void add_state_law_jacobian<SparseAcc>(const Model&, const Data&, const DaeLayout&, double, const double*,
                                                SparseAcc&);
template void add_state_law_jacobian<PatternAcc>(const Model&, const Data&, const DaeLayout&, double,
                                                 const double*, PatternAcc&);

}  // namespace twinbody
