// The Model's builder and its checks; the layout: body offsets, joint rows, the mass diagonal.
#include <algorithm>
#include <stdexcept>

#include "twinbody/joint_list.hpp"
#include "twinbody/kernels.hpp"

namespace twinbody {

namespace {

[[noreturn]] void refuse(const std::string& what) { throw std::invalid_argument(what); }

Vec3 vec(const Arr3& a) { return Vec3(a[0], a[1], a[2]); }

}  // namespace

Model::Model(int dim_, const Arr3& gravity_) : dim(dim_), gravity(vec(gravity_)) {
  if (dim != 2 && dim != 3) refuse("model: dimension must be 2 or 3, got " + std::to_string(dim));
}

void Model::add_input(double value) {
  input0.push_back(value);
  finalized = false;
}

void Model::add_probe(int kind, int index, int comp) {
  if (kind < 0 || kind > static_cast<int>(ProbeKind::Input)) refuse("probe: expected [kind 0..4, index, component]");
  probes.push_back(Probe{static_cast<ProbeKind>(kind), index, comp});
  finalized = false;
}

void Model::add_law(std::vector<double> seg_t0, std::vector<int> seg_begin, std::vector<int> op,
                    std::vector<double> arg, std::vector<int> vars) {
  laws.push_back(make_time_law(std::move(seg_t0), std::move(seg_begin), std::move(op), std::move(arg), std::move(vars),
                               static_cast<int>(probes.size())));
  finalized = false;
}

void Model::add_body(const std::string& name, bool particle, double mass_, double inertia,
                     const std::array<double, 9>& inertia3) {
  Body b;
  b.name = name;
  b.mass = mass_;
  if (particle) {
    b.kind = BodyKind::Particle;  // no inertia, no orientation
  } else if (dim == 3) {
    b.kind = BodyKind::Spatial;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) b.inertia3(r, c) = inertia3[3 * r + c];
  } else {
    b.inertia = inertia;
  }
  bodies.push_back(b);
  finalized = false;
}

namespace {

int body_index(const Model& m, int i, const std::string& what) {
  if (i < kGround || i >= static_cast<int>(m.bodies.size())) refuse(what + ": body index out of range");
  return i;
}

}  // namespace

int Model::add_joint(const std::string& name, int type, int body0, int body1, const Arr3& s0, const Arr3& s1,
                     const std::vector<double>& par) {
  const std::string what = "joint '" + name + "'";
  try {
    joint_info(type);
  } catch (const std::invalid_argument&) {
    refuse(what + ": unknown joint type id " + std::to_string(type));
  }
  if (par.size() > 8) refuse(what + ": at most 8 parameters");
  JointDef j;
  j.name = name;
  j.type = type;
  j.body[0] = body_index(*this, body0, what);
  j.body[1] = body_index(*this, body1, what);
  j.s[0] = vec(s0);
  j.s[1] = vec(s1);
  for (size_t i = 0; i < par.size(); ++i) j.par[i] = par[i];
  joints.push_back(j);
  finalized = false;
  return static_cast<int>(joints.size()) - 1;
}

void Model::set_joint_axes(int j, const Arr3& u0, const Arr3& u1, const Arr3& n0, const Arr3& n1, const Arr3& m1) {
  if (j < 0 || j >= static_cast<int>(joints.size())) refuse("set_joint_axes: joint index out of range");
  JointDef& d = joints[j];
  d.u[0] = vec(u0);
  d.u[1] = vec(u1);
  d.n[0] = vec(n0);
  d.n[1] = vec(n1);
  d.m1 = vec(m1);
}

void Model::add_spring(const std::string& name, int body0, int body1, const Arr3& s0, const Arr3& s1, double k,
                       double c, double L0, int length_law, int law) {
  Spring sp;
  sp.name = name;
  sp.body[0] = body_index(*this, body0, "spring");
  sp.body[1] = body_index(*this, body1, "spring");
  sp.s[0] = vec(s0);
  sp.s[1] = vec(s1);
  sp.k = k;
  sp.c = c;
  sp.L0 = L0;
  sp.length_law = length_law;
  sp.law = law;
  springs.push_back(sp);
  finalized = false;
}

void Model::add_torque(const std::string& name, int body, int reaction, int law, const Arr3& axis) {
  Torque t;
  t.name = name;
  t.body = body_index(*this, body, "torque");
  t.reaction = body_index(*this, reaction, "torque");
  t.law = law;
  t.axis = vec(axis);
  torques.push_back(t);
  finalized = false;
}

void Model::add_force(const std::string& name, int body, const Arr3& s, const std::vector<int>& laws_) {
  if (laws_.size() > 3) refuse("force '" + name + "': at most 3 components");
  PointForce f;
  f.name = name;
  f.body = body_index(*this, body, "force");
  f.s = vec(s);
  for (size_t i = 0; i < laws_.size(); ++i) f.law[i] = laws_[i];
  forces.push_back(f);
  finalized = false;
}

void Model::add_actuator(const std::string& name, int joint, int kind, int law) {
  if (joint < 0 || joint >= static_cast<int>(joints.size())) refuse("actuator: joint index out of range");
  actuators.push_back(Actuator{name, joint, kind, law});
  finalized = false;
}

namespace {

// every law index an element holds exists, and only a spring's tension law reads the spring's own
// slots (its deflection d and rate v: negative probe slots)
void check_laws(const Model& m) {
  const int nl = static_cast<int>(m.laws.size());
  auto check = [&](const std::string& what, int i, bool own_slots) {
    if (i < -1 || i >= nl) refuse("time law index out of range");
    if (i < 0 || own_slots) return;
    for (int v : m.laws[i].vars)
      if (v < 0) refuse(what + ": its law reads a spring's deflection or rate (d, v)");
  };
  for (const auto& s : m.springs) {
    check("spring '" + s.name + "' (free length)", s.length_law, false);
    check("spring '" + s.name + "'", s.law, true);
  }
  for (const auto& t : m.torques) check("torque '" + t.name + "'", t.law, false);
  for (const auto& a : m.actuators) check("actuator '" + a.name + "'", a.law, false);
  for (const auto& f : m.forces)
    for (int i : f.law) check("force '" + f.name + "'", i, false);
  for (const auto& j : m.joints)
    if (joint_info(j.type).motion)
      for (int k = 0; k < 3; ++k) check("motion '" + j.name + "'", static_cast<int>(j.par[k]), false);
}

// what each probe reads exists (python/twinbody/statelaw.py resolves them)
void check_probes(const Model& m) {
  for (const Probe& p : m.probes) {
    const bool body = p.kind == ProbeKind::BodyQ || p.kind == ProbeKind::BodyV;
    const bool joint = p.kind == ProbeKind::JointQ || p.kind == ProbeKind::JointQd;
    if (body && (p.index < 0 || p.index >= static_cast<int>(m.bodies.size()) || p.comp < 0 ||
                 p.comp >= (m.dim == 3 ? 3 : (m.bodies[p.index].rigid() ? 3 : 2))))
      refuse("probe: body index or component out of range");
    if (joint && (p.index < 0 || p.index >= static_cast<int>(m.joints.size()) || p.comp < 0 || p.comp > 1))
      refuse("probe: joint index or component out of range");
    if (p.kind == ProbeKind::Input && (p.index < 0 || p.index >= static_cast<int>(m.input0.size())))
      refuse("probe: input index out of range");
  }
}

}  // namespace

void Model::finalize() {
  check_laws(*this);
  check_probes(*this);
  nq = nv = nc = nnorm = 0;
  for (Body& b : bodies) {
    body_size(b.kind, dim, b.nq, b.nv);
    b.inorm = b.kind == BodyKind::Spatial ? nnorm++ : -1;
    b.iq = nq;
    b.iv = nv;
    nq += b.nq;
    nv += b.nv;
  }
  nmotions = 0;
  for (JointDef& j : joints) {
    j.rows = joint_info(j.type).rows;
    j.row = nc;
    nc += j.rows;
    if (joint_info(j.type).motion) {
      ++nmotions;
    } else if (nmotions) {
      refuse("joint '" + j.name + "' after a motion row: motions come after the joints");
    }
  }
  mass.resize(nv);
  mass_diagonal(*this, mass.data());
  finalized = true;
}

std::vector<std::array<int, 4>> Model::body_layout() const {
  std::vector<std::array<int, 4>> out;
  out.reserve(bodies.size());
  for (const Body& b : bodies) out.push_back({b.iq, b.nq, b.iv, b.nv});
  return out;
}

std::vector<std::array<int, 2>> Model::joint_rows() const {
  std::vector<std::array<int, 2>> out;
  out.reserve(joints.size());
  for (const JointDef& j : joints) out.push_back({j.row, j.rows});
  return out;
}

namespace {

template <class T, size_t N>
bool same(const T (&a)[N], const T (&b)[N]) {
  return std::equal(a, a + N, b);
}

bool same(const Body& a, const Body& b) {
  return a.name == b.name && a.kind == b.kind && a.iq == b.iq && a.iv == b.iv && a.nq == b.nq && a.nv == b.nv &&
         a.mass == b.mass && a.inertia == b.inertia && a.inertia3 == b.inertia3 && a.inorm == b.inorm;
}
bool same(const JointDef& a, const JointDef& b) {
  return a.name == b.name && a.type == b.type && same(a.body, b.body) && a.row == b.row && a.rows == b.rows &&
         same(a.s, b.s) && same(a.u, b.u) && same(a.n, b.n) && a.m1 == b.m1 && same(a.par, b.par);
}
bool same(const Spring& a, const Spring& b) {
  return a.name == b.name && same(a.body, b.body) && same(a.s, b.s) && a.k == b.k && a.c == b.c && a.L0 == b.L0 &&
         a.length_law == b.length_law && a.law == b.law;
}
bool same(const Torque& a, const Torque& b) {
  return a.name == b.name && a.body == b.body && a.reaction == b.reaction && a.law == b.law && a.axis == b.axis;
}
bool same(const PointForce& a, const PointForce& b) {
  return a.name == b.name && a.body == b.body && a.s == b.s && same(a.law, b.law);
}
bool same(const Actuator& a, const Actuator& b) {
  return a.name == b.name && a.joint == b.joint && a.kind == b.kind && a.law == b.law;
}
bool same(const TimeLaw& a, const TimeLaw& b) {
  return a.seg_t0 == b.seg_t0 && a.seg_begin == b.seg_begin && a.op == b.op && a.arg == b.arg && a.vars == b.vars;
}
bool same(const Probe& a, const Probe& b) { return a.kind == b.kind && a.index == b.index && a.comp == b.comp; }

template <class T>
bool same(const std::vector<T>& a, const std::vector<T>& b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i)
    if (!same(a[i], b[i])) return false;
  return true;
}

}  // namespace

bool operator==(const Model& a, const Model& b) {
  return a.dim == b.dim && a.gravity == b.gravity && a.input0 == b.input0 && a.finalized == b.finalized &&
         same(a.bodies, b.bodies) && same(a.joints, b.joints) && same(a.springs, b.springs) &&
         same(a.torques, b.torques) && same(a.forces, b.forces) && same(a.actuators, b.actuators) &&
         same(a.laws, b.laws) && same(a.probes, b.probes);
}

}  // namespace twinbody
