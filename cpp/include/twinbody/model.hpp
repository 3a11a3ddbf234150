// Model: the scene as numbers, immutable once built (bodies, joints, forces, sizes).
// Built once from Python through the builder below (python/twinbody/model.py calls it, bound one
// to one by bind_system.cpp: names resolved to indices, ground = kGround = -1), then finalize();
// every kernel takes `const Model&`.
#pragma once
#include <array>
#include <stdexcept>
#include <string>
#include <vector>

#include "timefn.hpp"
#include "types.hpp"

namespace twinbody {

// Planar and Spatial: rigid bodies of a 2-D or 3-D scene. Particle: a point mass with no
// orientation and no inertia (in a 2-D scene (x, y), in a 3-D scene (x, y, z)); its only point is
// its centre, its frame has the identity rotation and zero angular velocity.
enum class BodyKind : int { Planar = 0, Spatial = 1, Particle = 2 };

// (nq, nv) of a body of kind k in a dim-D scene: the one definition of the coordinate layout
// (Model::finalize; Python reads it as _core.body_sizes)
inline void body_size(BodyKind k, int dim, int& nq, int& nv) {
  if (k == BodyKind::Spatial) {
    nq = 7;  // (r, e): position and unit quaternion
    nv = 6;  // (rdot, w_B)
  } else if (k == BodyKind::Particle) {
    nq = nv = dim;
  } else {
    nq = nv = 3;  // (x, y, theta), (vx, vy, omega)
  }
}

struct Body {
  std::string name;
  BodyKind kind = BodyKind::Planar;
  int iq = 0, iv = 0;    // offsets of the body's coordinates in q and velocities in v
  int nq = 3, nv = 3;    // planar: (x, y, theta), (vx, vy, omega); spatial: (r, e), (rdot, w_B);
                         // particle: (x, y[, z]) and their rates
  bool rigid() const { return kind != BodyKind::Particle; }
  double mass = 0.0;
  double inertia = 0.0;  // planar: about the centre of mass
  Eigen::Matrix3d inertia3 = Eigen::Matrix3d::Zero();  // spatial: about the centre of mass, body frame
  int inorm = -1;        // spatial: row of its quaternion normalization (e.e = 1) among the bodies'
};

// One joint: its type comes from the joint list (joint_list.hpp); the meaning of s/par is the type's.
struct JointDef {
  std::string name;
  int type = 0;
  int body[2] = {kGround, kGround};  // body[0] is the "first" body: reactions are body[0] on body[1]
  int row = 0;                        // first constraint row in the global C
  int rows = 0;
  Vec3 s[2] = {Vec3::Zero(), Vec3::Zero()};  // attachment points: body frame (ground: world frame)
  Vec3 u[2] = {Vec3::UnitZ(), Vec3::UnitZ()};  // spatial: joint axis in each body frame
  Vec3 n[2] = {Vec3::UnitX(), Vec3::UnitX()};  // spatial: reference vectors perpendicular to the axis
  Vec3 m1 = Vec3::UnitY();                      // spatial: body-1 vector along R0 (u0 x n0) at t0
  double par[8] = {0, 0, 0, 0, 0, 0, 0, 0};
};

// Point-to-point spring-damper, tension positive: f = k (L - L0(t)) + c dL/dt, or a law of the
// deflection, its rate and the state (forces/spring.hpp).
struct Spring {
  std::string name;
  int body[2] = {kGround, kGround};
  Vec3 s[2] = {Vec3::Zero(), Vec3::Zero()};
  double k = 0.0, c = 0.0, L0 = 0.0;
  int length_law = -1;  // optional time law for the free length (replaces L0)
  int law = -1;         // optional tension law (replaces k and c)
};

// Torque law(t) on `body` (spatial: about the world axis `axis`); the reaction -law(t) on
// `reaction` (or nowhere).
struct Torque {
  std::string name;
  int body = kGround, reaction = kGround;
  int law = -1;
  Vec3 axis = Vec3::UnitZ();
};

// A force along (kind 0) or a torque about (kind 1) a joint's axis, law(t), acting on the joint's
// second body, with the reaction on its first body.
struct Actuator {
  std::string name;
  int joint = 0;
  int kind = 0;
  int law = -1;
};

// Force (law_x(t), law_y(t)) in the world frame at a body point.
struct PointForce {
  std::string name;
  int body = kGround;
  Vec3 s = Vec3::Zero();
  int law[3] = {-1, -1, -1};
};

using Arr3 = std::array<double, 3>;

struct Model {
  int dim = 2;
  std::vector<Body> bodies;
  std::vector<JointDef> joints;
  std::vector<Spring> springs;
  std::vector<Torque> torques;
  std::vector<PointForce> forces;
  std::vector<Actuator> actuators;
  std::vector<TimeLaw> laws;
  std::vector<Probe> probes;  // the state the laws read (timefn.hpp, "State laws"); Data::probe holds their values
  std::vector<double> input0;  // initial values of the inputs (Data::input)
  Vec3 gravity = Vec3::Zero();
  int nq = 0, nv = 0, nc = 0;
  int nnorm = 0;  // spatial bodies: one quaternion normalization row each
  int nmotions = 0;  // the last nmotions joints are motion rows (joints/motion.hpp), one per [[motion]]
  Vec mass;  // diagonal of the (constant) mass matrix in velocity coordinates, set by finalize()

  // The builder: one call per element; the probes before the laws (a law's program reads probe
  // slots, checked against the probes there are) and the bodies before what they carry; each
  // checks its own indices and names the element it refuses. finalize() then checks what the
  // elements refer to (laws, a spring's own slots) and computes the layout.
  Model() = default;
  Model(int dim, const Arr3& gravity);
  void add_input(double value);  // input k: the k-th call (a probe of kind Input reads it)
  void add_probe(int kind, int index, int comp);
  void add_law(std::vector<double> seg_t0, std::vector<int> seg_begin, std::vector<int> op, std::vector<double> arg,
               std::vector<int> vars);
  // particle: no inertia (inertia, inertia3 ignored); else planar inertia, or spatial inertia3 (row
  // by row). Vectors come as plain arrays (Arr3: what Python's lists convert to at the least cost).
  void add_body(const std::string& name, bool particle, double mass, double inertia, const std::array<double, 9>& inertia3);
  // returns the joint's index; par: the type's parameters (at most 8, joints/meta.hpp)
  int add_joint(const std::string& name, int type, int body0, int body1, const Arr3& s0, const Arr3& s1,
                const std::vector<double>& par);
  // the axis frames of joint j (spatial joints and planar axis joints, model.py _axis_frames)
  void set_joint_axes(int j, const Arr3& u0, const Arr3& u1, const Arr3& n0, const Arr3& n1, const Arr3& m1);
  void add_spring(const std::string& name, int body0, int body1, const Arr3& s0, const Arr3& s1, double k, double c,
                  double L0, int length_law, int law);
  void add_torque(const std::string& name, int body, int reaction, int law, const Arr3& axis);
  void add_force(const std::string& name, int body, const Arr3& s, const std::vector<int>& laws);
  void add_actuator(const std::string& name, int joint, int kind, int law);

  // checks, then the layout: each body's offsets iq, iv (and inorm) and sizes, each joint's rows
  // (the one place the coordinate layout is computed: Python reads it back), the mass diagonal
  void finalize();
  std::vector<std::array<int, 4>> body_layout() const;  // (iq, nq, iv, nv) per body
  std::vector<std::array<int, 2>> joint_rows() const;   // (first row, rows) per joint, motions last
  bool finalized = false;
  // this model, for a system to copy: throws unless finalize() ran after the last element
  const Model& ready(const char* system) const {
    if (!finalized) throw std::invalid_argument(std::string(system) + ": call Model.finalize() first");
    return *this;
  }

  double law(int i, double t) const { return i < 0 ? 0.0 : laws[i].eval(t); }
  bool state_law(int i) const { return i >= 0 && laws[i].has_state(); }
  bool has_drives() const {  // elements with drive work (a spring's tension law among them)
    if (!torques.empty() || !forces.empty() || !actuators.empty() || nmotions > 0) return true;
    for (const auto& s : springs)
      if (s.law >= 0) return true;
    return false;
  }
  int scene_joints() const { return static_cast<int>(joints.size()) - nmotions; }
  bool has_dampers() const {  // linear springs with damping (a law's force is an applied force)
    for (const auto& s : springs)
      if (s.law < 0 && s.c != 0.0) return true;
    return false;
  }
};

// every element and number the same, exactly (two compilations of one scene)
bool operator==(const Model& a, const Model& b);

}  // namespace twinbody
