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
#include "twinbody/joint_list.hpp"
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
        if (m.dim == 2) {  // planar revolute: theta1 - theta0 (continuous: the bodies' angles), w1 - w0
          if (p.comp != 1) break;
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
  if (m.dim == 2) {
    if (p.comp != 1) return 0;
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

// d(law i)/dy at t as (column, value) pairs (a column may repeat); returns their number
int law_gradient(const Model& m, const Data& d, const DaeLayout& L, int i, double t, const double* y, int* col,
                 double* val) {
  const TimeLaw& law = m.laws[i];
  double x[kLawMaxVars];
  law_slots(d, law, x);
  using D = Dual<kLawMaxVars>;
  D xs[kLawMaxVars];
  const int nvars = static_cast<int>(law.vars.size());
  for (int k = 0; k < nvars; ++k) xs[k] = D(x[k], kLawMaxVars, k);
  const D u = law.eval_segment_t<D>(law.segment(t), t, xs);
  int n = 0;
  for (int k = 0; k < nvars; ++k) {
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
