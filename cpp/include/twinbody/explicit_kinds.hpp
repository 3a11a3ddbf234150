// The FE stepper's body kinds (explicit_stepper.hpp: FeStepper<Kind> is written once over them):
// what differs between a planar body (x, y, theta; velocities vx, vy, w) and a spatial one (r, the
// unit quaternion of its principal frame, the body-frame angular momentum Pi; velocities v, w).
// A kind supplies its body record, its fast-path joint record and kernel, and the arithmetic that
// depends on the coordinates:
//
//   kick, drift          the body update rules (planar: I w' = T, theta += dt w; spatial: NO_SQUISH,
//                        the applied torque in the kick, the free body's exact rotations in the drift)
//   penalty<kRecord>     the fast joint kernel (planar: point coincidence, eq. 6; spatial: point,
//                        a . d and a . u rows), forces -G^T lambda onto both bodies
//   spring_points, add_tension, add_torque, add_point_force, add_generalized
//                        the joint-frame kinematics of the force elements and their forces
//   load, start_update, start_power, record_body, drive_part, add_right
//                        the body coordinates <-> the stepper's state, the mass application
//   sync_frame, probes   the stepper's state => the core's frames (eval_joints, the state laws)
//   inv_mass             M^-1 in G M^-1 G^T (the effective masses)
//
// Every function keeps the floating-point operations of the kind's arithmetic in their order
// (tools/bitwise_check.py: the refactor into one stepper changed no bit).
#pragma once
#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <vector>

#include "kernels.hpp"
#include "penalty.hpp"

namespace twinbody {

// One planar body as the stepper holds it (AoS). Ground: a slot with zero inverse mass and inertia
// after the bodies, so that the loops need no branches.
struct ExBody {
  double x = 0, y = 0, th = 0;     // q_n
  double vx = 0, vy = 0, w = 0;    // v_{n-1/2} (after the kick: v_{n+1/2})
  double pvx = 0, pvy = 0, pw = 0; // predicted v_n = v_{n-1/2} + dt/2 a_{n-1} (physical dampers)
  double c = 1, s = 0;             // cos, sin of th
  double fx = 0, fy = 0, tq = 0;   // F_n, total (world force, torque)
  double dfx = 0, dfy = 0, dtq = 0;  // damper part of F_n (penalty and spring dampers)
  double pfx = 0, pfy = 0, ptq = 0;  // drive part of F_n (torques, point forces)
  double im = 0, iI = 0;           // 1/m, 1/I (ground slot: 0)
  double gx = 0, gy = 0;           // m g
};

// A spatial body (principal frame). Forces and torques are accumulated in the world frame, torques
// about the centre of mass; the kick takes them to the body frame.
struct ExBody3 {
  double r[3] = {0, 0, 0}, v[3] = {0, 0, 0};  // q_n, v_{n-1/2}
  double pv[3] = {0, 0, 0}, pwW[3] = {0, 0, 0};  // predicted v_n, world w_n (physical dampers)
  double dp[3] = {0, 0, 0};                   // dt/2 R^T T_{n-1}: the predictor's angular momentum step
  double e[4] = {1, 0, 0, 0};                 // principal frame to world
  double p[3] = {0, 0, 0};                    // body-frame angular momentum I w (before the kick)
  double R[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};  // R(e), row-major
  double wW[3] = {0, 0, 0};                   // world angular velocity R I^-1 p
  double f[3] = {}, t[3] = {}, df[3] = {}, dt[3] = {}, pf[3] = {}, pt[3] = {};  // F_n: total, damper part, drive part (world)
  double im = 0, iI[3] = {0, 0, 0}, I[3] = {0, 0, 0};  // 1/m, principal 1/I and I (ground: 0)
  double mg[3] = {0, 0, 0};
};

// A planar point-coincidence joint (revolute): the planar fast path of the penalty loop.
struct ExPoint {
  int j = 0, b0 = 0, b1 = 0, row = 0;  // joint index, stepper body slots, first row
  double s0x = 0, s0y = 0, s1x = 0, s1y = 0;
  double ox = 0, oy = 0;  // offset c
  double kp = 0, cp = 0;
};

// A spatial joint on the fast path, as a composition of row kinds in this order, read from the
// joint type's rows() (explicit_setup.cpp, RowKinds): np = 3 point-coincidence rows, the components
// of d = p1 - p0 (eq. 6); nd rows a . d (a fixed in body 0); nr rows a . u (a fixed in body 0, u in
// body 1). The distinct body-0 vectors are va[0 .. na), the body-1 vectors vu[0 .. nu); row r uses
// va[ia[r]] (and vu[iu[r]]). Body-frame vectors in the bodies' principal frames; on the ground
// (body 0 only: g0) they are world vectors, used as they are.
struct ExJoint3 {
  static constexpr int kMaxVectors = 3;
  int j = 0, b0 = 0, b1 = 0, row = 0, np = 0, nd = 0, nr = 0, na = 0, nu = 0;
  bool g0 = false, z0 = false, z1 = false;  // body 0 is the ground; s0, s1 are the centres
  double s0[3] = {0, 0, 0}, s1[3] = {0, 0, 0};
  double va[kMaxVectors][3] = {}, vu[kMaxVectors][3] = {};
  int ia[kMaxJointRows] = {}, iu[kMaxJointRows] = {};
  double kp[kMaxJointRows] = {}, cp[kMaxJointRows] = {}, off[kMaxJointRows] = {};
};

// The force elements as the stepper holds them (body points and axes: planar in the body frame,
// spatial in the principal frame; s[2] unused in 2-D)
struct ExSpring {  // its law: the Model's spring i (forces/spring.hpp); k, c: a linear spring's (a law's: 0)
  int i = 0, b0 = 0, b1 = 0, law = -1;
  bool applied = false;  // a tension law: its force is an applied force (drive work), not a spring's
  double s0[3] = {0, 0, 0}, s1[3] = {0, 0, 0};
  double k = 0, c = 0, L0 = 0, L0_prev = 0;
};

struct ExTorque {  // torque law on b, reaction on r (also planar revolute actuators)
  int b = 0, r = 0, law = -1;
  double axis[3] = {0, 0, 1};  // spatial: world axis
};

struct ExForce {  // point force: law k gives the world component k at s (body frame)
  int b = 0, law[3] = {-1, -1, -1};
  double s[3] = {0, 0, 0};
};

// A spatial actuator: force (kind 0) along or torque (kind 1) about u = R0 u0, law(t) on body 1
// (at its joint point), the reaction on body 0. (Planar actuators are torques: ExTorque.)
struct ExActuator3 {
  int b0 = 0, b1 = 0, kind = 0, law = -1;
  bool g0 = false, z0 = false, z1 = false;  // body 0 is the ground; s0, s1 are the centres
  double u0[3] = {0, 0, 1}, s0[3] = {0, 0, 0}, s1[3] = {0, 0, 0};
};

// the deflection limits of a force evaluation and the joint that exceeded one (the largest ratio)
struct ExFlags {
  double eps2, lim2, ang2;
  int flag = -1;
  double flag_val = 0.0;
  // record mode: the largest |F|^2 of the scene's joints j < nj, F the translational force of a
  // joint's penalty on its body (the Result's reaction_force; NaN kept once seen, as np.max)
  int nj = 0;
  double react2 = 0.0;
  void check(int j, double et2, double er2) {
    if (!(et2 <= lim2) || !(er2 <= ang2)) {
      const double v = std::max(et2 / lim2, er2 / ang2);
      if (!(v <= flag_val)) flag_val = v;
      flag = j;
    }
  }
  void reaction(int j, double f2) {
    if (j < nj && (f2 > react2 || f2 != f2)) react2 = f2;
  }
};

namespace fe {

// a0 b0 + a1 b1 (+ a2 b2), left to right
template <int D>
inline double dot(const double* a, const double* b) {
  double s = a[0] * b[0];
  for (int k = 1; k < D; ++k) s += a[k] * b[k];
  return s;
}

// ---- small fixed-size helpers (row-major 3x3) ----
inline void mul(const double* R, const double* x, double* y) {  // y = R x
  y[0] = R[0] * x[0] + R[1] * x[1] + R[2] * x[2];
  y[1] = R[3] * x[0] + R[4] * x[1] + R[5] * x[2];
  y[2] = R[6] * x[0] + R[7] * x[1] + R[8] * x[2];
}
inline void mul_t(const double* R, const double* x, double* y) {  // y = R^T x
  y[0] = R[0] * x[0] + R[3] * x[1] + R[6] * x[2];
  y[1] = R[1] * x[0] + R[4] * x[1] + R[7] * x[2];
  y[2] = R[2] * x[0] + R[5] * x[1] + R[8] * x[2];
}
inline void cross(const double* a, const double* b, double* c) {
  c[0] = a[1] * b[2] - a[2] * b[1];
  c[1] = a[2] * b[0] - a[0] * b[2];
  c[2] = a[0] * b[1] - a[1] * b[0];
}
inline double dot3(const double* a, const double* b) { return dot<3>(a, b); }

// R(e), body (principal) to world, spatial.hpp's formula
inline void rotation(const double* e, double* R) {
  const double e0 = e[0], e1 = e[1], e2 = e[2], e3 = e[3];
  const double d = e0 * e0 - e1 * e1 - e2 * e2 - e3 * e3;
  R[0] = d + 2 * e1 * e1;
  R[1] = 2 * (e1 * e2 - e0 * e3);
  R[2] = 2 * (e1 * e3 + e0 * e2);
  R[3] = 2 * (e1 * e2 + e0 * e3);
  R[4] = d + 2 * e2 * e2;
  R[5] = 2 * (e2 * e3 - e0 * e1);
  R[6] = 2 * (e1 * e3 - e0 * e2);
  R[7] = 2 * (e2 * e3 + e0 * e1);
  R[8] = d + 2 * e3 * e3;
}

// Hamilton product c = a * b (R(a * b) = R(a) R(b))
inline void qmul(const double* a, const double* b, double* c) {
  c[0] = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3];
  c[1] = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2];
  c[2] = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1];
  c[3] = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0];
}

// cos and sin of a half angle b without a libm call where b is small: Taylor to b^2 / b^3 below
// 1e-4 (next terms < 5e-18 of 1, 1e-22), to b^4 / b^5 below 1e-3 (< 2e-21), to b^8 / b^9 below
// 0.05 (< 3e-20)
inline void half_cos_sin(double b, double& c, double& s) {
  const double b2 = b * b, ab = std::abs(b);
  if (ab < 1e-4) {
    c = 1.0 - 0.5 * b2;
    s = b * (1.0 - b2 * (1.0 / 6.0));
  } else if (ab < 1e-3) {
    c = 1.0 - b2 * (0.5 - b2 * (1.0 / 24.0));
    s = b * (1.0 - b2 * ((1.0 / 6.0) - b2 * (1.0 / 120.0)));
  } else if (ab < 0.05) {
    c = 1.0 - b2 * (1.0 / 2) * (1.0 - b2 * (1.0 / 12) * (1.0 - b2 * (1.0 / 30) * (1.0 - b2 * (1.0 / 56))));
    s = b * (1.0 - b2 * (1.0 / 6) * (1.0 - b2 * (1.0 / 20) * (1.0 - b2 * (1.0 / 42) * (1.0 - b2 * (1.0 / 72)))));
  } else {
    c = std::cos(b);
    s = std::sin(b);
  }
}

// The exact flow of Pi_k^2 / (2 I_k) for time tau: rotation about the principal axis k by
// a = tau w_k; Pi turns about e_k by -a (body frame), e <- e * (cos a/2, sin a/2 e_k).
template <int K>
inline void axis_flow(double* p, double* e, const double* iI, double tau) {
  constexpr int I = (K + 1) % 3, J = (K + 2) % 3;
  const double a = tau * p[K] * iI[K];
  double c2, s2;
  half_cos_sin(0.5 * a, c2, s2);
  const double c = c2 * c2 - s2 * s2, s = 2.0 * s2 * c2;
  const double pi = p[I], pj = p[J];
  p[I] = c * pi + s * pj;
  p[J] = -s * pi + c * pj;
  const double e0 = e[0], ek = e[1 + K], ei = e[1 + I], ej = e[1 + J];
  e[0] = c2 * e0 - s2 * ek;
  e[1 + K] = c2 * ek + s2 * e0;
  e[1 + I] = c2 * ei + s2 * ej;
  e[1 + J] = c2 * ej - s2 * ei;
}

// add a world force F at world offset P (from the centre) to a body's total, with part accumulators
inline void add_at(double* f, double* t, const double* P, const double* F) {
  double m[3];
  cross(P, F, m);
  for (int i = 0; i < 3; ++i) {
    f[i] += F[i];
    t[i] += m[i];
  }
}

}  // namespace fe

// ================================================================================================
// Planar bodies: q = (x, y, theta), v = (vx, vy, w); M = diag(m, m, I). A particle: 1/I = 0, no angle.
struct PlanarKind {
  static constexpr int kDim = 2;  // world components of a force
  static constexpr int kNv = 3;   // velocities of a rigid body (generalized force components)
  static constexpr int kV0 = 3;   // per body in the start's fixed point (v_0)
  // max_angle bounds the rotational rows of spatial joints; a planar joint's rows are all held
  // to max_separation (fast and generic paths)
  static constexpr bool kAngleLimit = false;
  using Body_ = twinbody::Body;  // the model's body
  using Body = ExBody;
  using Joint = ExPoint;
  struct Principal {};  // planar bodies need no principal frames

  static void clear(Body& b) {
    b.fx = b.gx;
    b.fy = b.gy;
    b.tq = 0.0;
    b.dfx = b.dfy = b.dtq = 0.0;
    b.pfx = b.pfy = b.ptq = 0.0;
  }

  // v_{n+1/2} = v_{n-1/2} + dt M^-1 F_n; adds F_drive . v_n and F_damp . v_n
  static void kick(Body& B, double dt, double& drive_power, double& damp_power) {
    const double ax = B.im * B.fx, ay = B.im * B.fy, al = B.iI * B.tq;
    const double h = 0.5 * dt;
    const double vmx = B.vx + h * ax, vmy = B.vy + h * ay, wm = B.w + h * al;  // v_n
    drive_power += B.pfx * vmx + B.pfy * vmy + B.ptq * wm;
    damp_power += B.dfx * vmx + B.dfy * vmy + B.dtq * wm;
    B.vx += dt * ax;
    B.vy += dt * ay;
    B.w += dt * al;
    B.pvx = B.vx + h * ax;  // v~_{n+1} for the physical dampers of F_{n+1}
    B.pvy = B.vy + h * ay;
    B.pw = B.w + h * al;
  }
  // q_{n+1} = q_n + dt v_{n+1/2}, and the rotation at q_{n+1}
  static void drift(Body& B, double dt) {
    B.x += dt * B.vx;
    B.y += dt * B.vy;
    B.th += dt * B.w;
    B.c = std::cos(B.th);
    B.s = std::sin(B.th);
  }

  // The point-coincidence fast path (eq. 6: lambda = kp e + cp (e_hat . d_dot) e_hat), -G^T lambda:
  // -lambda at P1 on body 1, +lambda at P0 on body 0
  template <bool kRecord>
  static void penalty(const Joint& p, Body* B, ExFlags& fl, double* lam, double* e, double& vpen) {
    Body& A = B[p.b0];
    Body& C = B[p.b1];
    const double P0x = A.c * p.s0x - A.s * p.s0y, P0y = A.s * p.s0x + A.c * p.s0y;
    const double P1x = C.c * p.s1x - C.s * p.s1y, P1y = C.s * p.s1x + C.c * p.s1y;
    const double ex = C.x + P1x - A.x - P0x - p.ox;
    const double ey = C.y + P1y - A.y - P0y - p.oy;
    const double ddx = C.vx - C.w * P1y - A.vx + A.w * P0y;
    const double ddy = C.vy + C.w * P1x - A.vy - A.w * P0x;
    const double e2 = ex * ex + ey * ey;
    fl.check(p.j, e2, 0.0);
    const double g = penalty::point_gain(p.cp, e2, ex * ddx + ey * ddy, fl.eps2);
    double ldx, ldy;
    const double lx = penalty::point_row(p.kp, g, ex, ldx), ly = penalty::point_row(p.kp, g, ey, ldy);
    C.fx -= lx;
    C.fy -= ly;
    C.tq -= P1x * ly - P1y * lx;
    A.fx += lx;
    A.fy += ly;
    A.tq += P0x * ly - P0y * lx;
    C.dfx -= ldx;
    C.dfy -= ldy;
    C.dtq -= P1x * ldy - P1y * ldx;
    A.dfx += ldx;
    A.dfy += ldy;
    A.dtq += P0x * ldy - P0y * ldx;
    if constexpr (kRecord) {
      lam[p.row] = lx;
      lam[p.row + 1] = ly;
      e[p.row] = ex;
      e[p.row + 1] = ey;
      vpen += penalty::energy(p.kp, e2);
      fl.reaction(p.j, lx * lx + ly * ly);
    }
  }
  static void set_gains(Joint& p, const double* kp, const double* cp, int) {
    p.kp = kp[0];
    p.cp = cp[0];
  }

  // world offset of a body point s from the centre
  static void point(const Body& A, const double* s, double* P) {
    P[0] = A.c * s[0] - A.s * s[1];
    P[1] = A.s * s[0] + A.c * s[1];
  }
  // a spring's points P0 (on A), P1 (on C), d = p1 - p0 and its rate at the predicted velocities
  static void spring_points(const Body& A, const Body& C, const ExSpring& s, double* P0, double* P1, double* d,
                            double* dd) {
    point(A, s.s0, P0);
    point(C, s.s1, P1);
    d[0] = C.x + P1[0] - A.x - P0[0];
    d[1] = C.y + P1[1] - A.y - P0[1];
    dd[0] = C.pvx - C.pw * P1[1] - A.pvx + A.pw * P0[1];
    dd[1] = C.pvy + C.pw * P1[0] - A.pvy - A.pw * P0[0];
  }
  // tension f (fd of it the damper's; all of it drive work when applied): +f u at P0 on A, -f u at P1 on C
  static void add_tension(Body& A, Body& C, const double* P0, const double* P1, const double* u, double f, double fd,
                          bool applied) {
    add_force(A, P0, f * u[0], f * u[1]);
    add_force(C, P1, -f * u[0], -f * u[1]);
    if (applied) tension_part<&Body::pfx, &Body::pfy, &Body::ptq>(A, C, P0, P1, u, f);
    tension_part<&Body::dfx, &Body::dfy, &Body::dtq>(A, C, P0, P1, u, fd);
  }
  // torque T (a drive) on b, -T on r (the axis is the plane's normal)
  static void add_torque(Body& b, Body& r, double T, const double*) {
    b.tq += T;
    b.ptq += T;
    r.tq -= T;
    r.ptq -= T;
  }
  // a drive force F at the body point s
  static void add_point_force(Body& A, const double* s, const double* F) {
    double P[2];
    point(A, s, P);
    add_force(A, P, F[0], F[1]);
    A.pfx += F[0];
    A.pfy += F[1];
    A.ptq += P[0] * F[1] - P[1] * F[0];
  }
  // a generalized force (kNv: force, torque) and its damper part on body b (a particle: f[2] = 0)
  static void add_generalized(Body& B, const Data&, int, const double* f, const double* fd) {
    B.fx += f[0];
    B.fy += f[1];
    B.tq += f[2];
    B.dfx += fd[0];
    B.dfy += fd[1];
    B.dtq += fd[2];
  }
  static double gravity_potential(const Body& B) { return B.gx * B.x + B.gy * B.y; }

  // (q, v of one body) => the body record; v0 := its v_0 (kV0 values)
  static void load(Body& B, const Body_& body, const double* q, const double* v, const Principal&, int, double* v0) {
    const bool rigid = body.rigid();
    B.x = q[body.iq];
    B.y = q[body.iq + 1];
    B.th = rigid ? q[body.iq + 2] : 0.0;
    B.c = std::cos(B.th);
    B.s = std::sin(B.th);
    B.vx = v[body.iv];
    B.vy = v[body.iv + 1];
    B.w = rigid ? v[body.iv + 2] : 0.0;
    B.pvx = B.vx;  // the physical dampers of F_0 see v_0
    B.pvy = B.vy;
    B.pw = B.w;
    v0[0] = B.vx;
    v0[1] = B.vy;
    v0[2] = B.w;
  }
  // one pass of the start's fixed point: v_{-1/2} = v_0 - dt/2 M^-1 F_0
  static void start_update(Body& B, const double* v0, double h, double& change, double& size) {
    const double vv[3] = {v0[0] - h * B.im * B.fx, v0[1] - h * B.im * B.fy, v0[2] - h * B.iI * B.tq};
    change = std::max({change, std::abs(vv[0] - B.vx), std::abs(vv[1] - B.vy), std::abs(vv[2] - B.w)});
    size = std::max({size, std::abs(vv[0]), std::abs(vv[1]), std::abs(vv[2])});
    B.vx = vv[0];
    B.vy = vv[1];
    B.w = vv[2];
  }
  // the first half kick's powers at (v_{-1/2} + v_0)/2
  static void start_power(const Body& B, double h, double& drive, double& damp) {
    const double vmx = B.vx + 0.5 * h * B.im * B.fx;
    const double vmy = B.vy + 0.5 * h * B.im * B.fy;
    const double wm = B.w + 0.5 * h * B.iI * B.tq;
    drive += B.pfx * vmx + B.pfy * vmy + B.ptq * wm;
    damp += B.dfx * vmx + B.dfy * vmy + B.dtq * wm;
  }
  // q_n, v_n, a_n of one body (any pointer may be null), K(v_n), the shadow K and the powers over
  // the first half of kick n
  static void record_body(const Body& B, const Body_& body, const Principal&, int, double h, double dt, double* q,
                          double* v, double* a, double& drive, double& damp, double& K, double& Ks) {
    const double ax = B.im * B.fx, ay = B.im * B.fy, al = B.iI * B.tq;
    const double vx = B.vx + h * ax, vy = B.vy + h * ay, w = B.w + h * al;  // v_n
    const double mx = 0.5 * (B.vx + vx), my = 0.5 * (B.vy + vy), mw = 0.5 * (B.w + w);
    drive += B.pfx * mx + B.pfy * my + B.ptq * mw;
    damp += B.dfx * mx + B.dfy * my + B.dtq * mw;
    K += 0.5 * (body.mass * (vx * vx + vy * vy) + body.inertia * w * w);
    Ks += 0.5 * (body.mass * (B.vx * (B.vx + dt * ax) + B.vy * (B.vy + dt * ay)) + body.inertia * B.w * (B.w + dt * al));
    const bool rigid = body.rigid();  // a particle has no angle, rate or angular acceleration
    if (q) {
      q[body.iq] = B.x;
      q[body.iq + 1] = B.y;
      if (rigid) q[body.iq + 2] = B.th;
    }
    if (v) {
      v[body.iv] = vx;
      v[body.iv + 1] = vy;
      if (rigid) v[body.iv + 2] = w;
    }
    if (a) {
      a[body.iv] = ax;
      a[body.iv + 1] = ay;
      if (rigid) a[body.iv + 2] = al;
    }
  }
  // the drive part of F_n (6 values)
  static void drive_part(const Body& B, double* d) {
    d[0] = B.pfx, d[1] = B.pfy, d[2] = B.ptq;
  }
  // a += M^-1 (drive part now - d)
  static void add_right(const Body& B, const Body_& body, const Principal&, int, const double* d, double* a) {
    a[body.iv] += B.im * (B.pfx - d[0]);
    a[body.iv + 1] += B.im * (B.pfy - d[1]);
    if (body.rigid()) a[body.iv + 2] += B.iI * (B.ptq - d[2]);
  }
  // the core's frame of body i (velocities v_{n-1/2})
  static void sync_frame(const Body& B, Data& d, const Principal&, int i, bool) {
    BodyFrame& f = d.frames[i];
    f.r = Vec2(B.x, B.y);
    f.c = B.c;
    f.s = B.s;
    f.v = Vec2(B.vx, B.vy);
    f.w = B.w;
  }
  // d.probe at q_n and the predicted v~_n (explicit_follow.cpp)
  static void probes(const Model& m, Data& d, const Body* B, int ground, const Principal&);
  // (G M^-1 G^T)_rs of body b's block
  static double inv_mass(const Model& m, const Principal&, int b, const JointBlock& G, int r, int s) {
    const Body_& body = m.bodies[b];
    double acc = 0.0;
    for (int c = 0; c < G.cols(); ++c) acc += G(r, c) * G(s, c) / m.mass[body.iv + c];
    return acc;
  }

 private:
  static void add_force(Body& B, const double* P, double Fx, double Fy) {
    B.fx += Fx;
    B.fy += Fy;
    B.tq += P[0] * Fy - P[1] * Fx;
  }
  // a part f of a spring's tension (f u at P0 on A, -f u at P1 on C) into one of the bodies' parts of
  // F_n (X, Y, Q: the damper's dfx, dfy, dtq or the drive's pfx, pfy, ptq)
  template <double ExBody::*X, double ExBody::*Y, double ExBody::*Q>
  static void tension_part(Body& A, Body& C, const double* P0, const double* P1, const double* u, double f) {
    A.*X += f * u[0];
    A.*Y += f * u[1];
    A.*Q += f * (P0[0] * u[1] - P0[1] * u[0]);
    C.*X -= f * u[0];
    C.*Y -= f * u[1];
    C.*Q -= f * (P1[0] * u[1] - P1[1] * u[0]);
  }
};

// ================================================================================================
// Spatial bodies (paper eq. 2): r, v (world), the unit quaternion e of the principal frame, the
// body-frame angular momentum Pi = I w_B; the model's coordinates are r and the body frame's
// quaternion (e_principal = e_body * pq), velocities v and w_B. A particle: 1/I = 0.
struct SpatialKind {
  static constexpr int kDim = 3;
  static constexpr int kNv = 6;
  static constexpr int kV0 = 6;  // v_0 and Pi_0
  static constexpr bool kAngleLimit = true;
  using Body_ = twinbody::Body;  // the model's body
  using Body = ExBody3;
  using Joint = ExJoint3;
  // per body: principal axes P (original body frame <- principal), their quaternion pq, J^-1
  struct Principal {
    std::vector<Eigen::Matrix3d> P;
    std::vector<Eigen::Vector4d> pq;
    std::vector<Eigen::Matrix3d> Jinv;
    std::vector<unsigned char> axes;  // 1: P is not the identity (an inertia with products), else the body frame
  };

  static void clear(Body& b) {
    for (int k = 0; k < 3; ++k) {
      b.f[k] = b.mg[k];
      b.t[k] = b.df[k] = b.dt[k] = b.pf[k] = b.pt[k] = 0.0;
    }
  }

  // kick: v += dt F/m, Pi += dt R^T T (applied torque only); adds F_drive . v_n, F_damp . v_n
  static void kick(Body& B, double dt, double& drive_power, double& damp_power) {
    using namespace fe;
    const double h = 0.5 * dt;
    double TB[3];
    mul_t(B.R, B.t, TB);
    double vm[3], wm[3], wWm[3];
    for (int i = 0; i < 3; ++i) {
      vm[i] = B.v[i] + h * B.im * B.f[i];
      wm[i] = B.iI[i] * (B.p[i] + h * TB[i]);
    }
    mul(B.R, wm, wWm);
    drive_power += dot3(B.pf, vm) + dot3(B.pt, wWm);
    damp_power += dot3(B.df, vm) + dot3(B.dt, wWm);
    for (int i = 0; i < 3; ++i) {
      B.v[i] += dt * B.im * B.f[i];
      B.p[i] += dt * TB[i];
      B.pv[i] = B.v[i] + h * B.im * B.f[i];  // v~_{n+1} for the physical dampers of F_{n+1}
      B.dp[i] = h * TB[i];
    }
  }
  // drift: r += dt v; the free rigid body for dt (symmetric splitting 1, 2, 3, 2, 1); R and wW at q_{n+1}
  static void drift(Body& B, double dt) {
    using namespace fe;
    for (int i = 0; i < 3; ++i) B.r[i] += dt * B.v[i];
    const double h = 0.5 * dt;
    axis_flow<0>(B.p, B.e, B.iI, h);
    axis_flow<1>(B.p, B.e, B.iI, h);
    axis_flow<2>(B.p, B.e, B.iI, dt);
    axis_flow<1>(B.p, B.e, B.iI, h);
    axis_flow<0>(B.p, B.e, B.iI, h);
    const double n2 = B.e[0] * B.e[0] + B.e[1] * B.e[1] + B.e[2] * B.e[2] + B.e[3] * B.e[3];
    const double sc = 1.5 - 0.5 * n2;  // 1/sqrt(n2) to O((n2 - 1)^2): n2 - 1 is rounding
    for (int i = 0; i < 4; ++i) B.e[i] *= sc;
    rotation(B.e, B.R);
    const double w[3] = {B.iI[0] * B.p[0], B.iI[1] * B.p[1], B.iI[2] * B.p[2]};
    mul(B.R, w, B.wW);
    // predicted w_{n+1} (physical dampers): half a kick of the torque further (dp in the frame
    // before the drift's rotation: an O(dt^2) difference)
    const double wp[3] = {B.iI[0] * (B.p[0] + B.dp[0]), B.iI[1] * (B.p[1] + B.dp[1]), B.iI[2] * (B.p[2] + B.dp[2])};
    mul(B.R, wp, B.pwW);
  }

  // the fast kernel of each composition (explicit.cpp, with the stepper's loops that call it)
  template <bool kRecord>
  static void penalty(const Joint& J, Body* B, ExFlags& fl, double* lam, double* e, double& vpen);
  static void set_gains(Joint& x, const double* kp, const double* cp, int rows) {
    for (int r = 0; r < rows; ++r) {
      x.kp[r] = kp[r];
      x.cp[r] = cp[r];
    }
  }

  static void point(const Body& A, const double* s, double* P) { fe::mul(A.R, s, P); }
  static void spring_points(const Body& A, const Body& C, const ExSpring& s, double* P0, double* P1, double* d,
                            double* dd) {
    using namespace fe;
    double w0[3], w1[3];
    mul(A.R, s.s0, P0);
    mul(C.R, s.s1, P1);
    cross(A.pwW, P0, w0);  // the predicted full-step velocities
    cross(C.pwW, P1, w1);
    for (int i = 0; i < 3; ++i) {
      d[i] = C.r[i] + P1[i] - A.r[i] - P0[i];
      dd[i] = C.pv[i] + w1[i] - A.pv[i] - w0[i];
    }
  }
  static void add_tension(Body& A, Body& C, const double* P0, const double* P1, const double* u, double f, double fd,
                          bool applied) {
    using fe::add_at;
    const double F[3] = {f * u[0], f * u[1], f * u[2]}, mF[3] = {-F[0], -F[1], -F[2]};
    const double D[3] = {fd * u[0], fd * u[1], fd * u[2]}, mD[3] = {-D[0], -D[1], -D[2]};
    add_at(A.f, A.t, P0, F);
    add_at(C.f, C.t, P1, mF);
    add_at(A.df, A.dt, P0, D);
    add_at(C.df, C.dt, P1, mD);
    if (applied) {
      add_at(A.pf, A.pt, P0, F);
      add_at(C.pf, C.pt, P1, mF);
    }
  }
  static void add_torque(Body& b, Body& r, double T, const double* axis) {
    for (int i = 0; i < 3; ++i) {
      const double x = T * axis[i];
      b.t[i] += x;
      b.pt[i] += x;
      r.t[i] -= x;
      r.pt[i] -= x;
    }
  }
  static void add_point_force(Body& A, const double* s, const double* F) {
    double P[3];
    fe::mul(A.R, s, P);
    fe::add_at(A.f, A.t, P, F);
    fe::add_at(A.pf, A.pt, P, F);
  }
  // an actuator's value on its bodies (ExActuator3)
  static void add_actuator(Body& A, Body& C, const ExActuator3& a, double val) {
    using namespace fe;
    double u[3];
    if (a.g0)
      for (int i = 0; i < 3; ++i) u[i] = a.u0[i];
    else
      mul(A.R, a.u0, u);
    const double X[3] = {val * u[0], val * u[1], val * u[2]}, mX[3] = {-X[0], -X[1], -X[2]};
    if (a.kind == 0) {  // force along u: on body 1 at its joint point, the reaction on body 0 at its
      if (a.z1) {
        for (int i = 0; i < 3; ++i) C.f[i] += X[i], C.pf[i] += X[i];
      } else {
        double P1[3];
        mul(C.R, a.s1, P1);
        add_at(C.f, C.t, P1, X);
        add_at(C.pf, C.pt, P1, X);
      }
      if (a.z0 || a.g0) {  // the ground's point: no torque to account for
        for (int i = 0; i < 3; ++i) A.f[i] += mX[i], A.pf[i] += mX[i];
      } else {
        double P0[3];
        mul(A.R, a.s0, P0);
        add_at(A.f, A.t, P0, mX);
        add_at(A.pf, A.pt, P0, mX);
      }
    } else {  // torque about u
      for (int i = 0; i < 3; ++i) {
        C.t[i] += X[i];
        C.pt[i] += X[i];
        A.t[i] -= X[i];
        A.pt[i] -= X[i];
      }
    }
  }
  // body-frame generalized torque tau_B (conjugate to w_B) is the world torque R tau_B
  static void add_generalized(Body& B, const Data& d, int b, const double* f, const double* fd) {
    const Eigen::Matrix3d& R = d.frames3[b].R;
    const Vec3 tw = R * Vec3(f[3], f[4], f[5]), tdw = R * Vec3(fd[3], fd[4], fd[5]);
    for (int i = 0; i < 3; ++i) {
      B.f[i] += f[i];
      B.t[i] += tw[i];
      B.df[i] += fd[i];
      B.dt[i] += tdw[i];
    }
  }
  static double gravity_potential(const Body& B) { return fe::dot3(B.mg, B.r); }

  static void load(Body& B, const Body_& body, const double* q, const double* v, const Principal& pr, int i,
                   double* v0) {
    using namespace fe;
    const double* qb = q + body.iq;
    const double* vb = v + body.iv;
    if (!body.rigid()) {  // a particle: identity orientation, no angular momentum
      for (int k = 0; k < 3; ++k) {
        B.r[k] = qb[k];
        B.v[k] = B.pv[k] = vb[k];
        v0[k] = B.v[k];
      }
      return;
    }
    double eb[4] = {qb[3], qb[4], qb[5], qb[6]};
    const double n = std::sqrt(eb[0] * eb[0] + eb[1] * eb[1] + eb[2] * eb[2] + eb[3] * eb[3]);
    for (double& x : eb) x /= n;
    const double pq[4] = {pr.pq[i][0], pr.pq[i][1], pr.pq[i][2], pr.pq[i][3]};
    qmul(eb, pq, B.e);
    rotation(B.e, B.R);
    const Vec3 wp = pr.P[i].transpose() * Vec3(vb[3], vb[4], vb[5]);
    for (int k = 0; k < 3; ++k) {
      B.r[k] = qb[k];
      B.v[k] = vb[k];
      B.p[k] = B.I[k] * wp[k];
      v0[k] = B.v[k];
      v0[3 + k] = B.p[k];
    }
    const double w[3] = {wp[0], wp[1], wp[2]};
    mul(B.R, w, B.wW);
    for (int k = 0; k < 3; ++k) {  // the physical dampers of F_0 see v_0
      B.pv[k] = B.v[k];
      B.pwW[k] = B.wW[k];
    }
  }
  // v_{-1/2} = v_0 - dt/2 M^-1 F_0 (Pi: in the body frame at q0)
  static void start_update(Body& B, const double* v0, double h, double& change, double& size) {
    using namespace fe;
    double TB[3];
    mul_t(B.R, B.t, TB);
    for (int k = 0; k < 3; ++k) {
      const double vk = v0[k] - h * B.im * B.f[k];
      const double pk = v0[3 + k] - h * TB[k];
      change = std::max({change, std::abs(vk - B.v[k]), std::abs(B.iI[k] * (pk - B.p[k]))});
      size = std::max({size, std::abs(vk), std::abs(B.iI[k] * pk)});
      B.v[k] = vk;
      B.p[k] = pk;
    }
    const double w[3] = {B.iI[0] * B.p[0], B.iI[1] * B.p[1], B.iI[2] * B.p[2]};
    mul(B.R, w, B.wW);
  }
  static void start_power(const Body& B, double h, double& drive, double& damp) {
    using namespace fe;
    double TB[3], vm[3], wm[3], wWm[3];
    mul_t(B.R, B.t, TB);
    for (int k = 0; k < 3; ++k) {
      vm[k] = B.v[k] + 0.5 * h * B.im * B.f[k];
      wm[k] = B.iI[k] * (B.p[k] + 0.5 * h * TB[k]);
    }
    mul(B.R, wm, wWm);
    drive += dot3(B.pf, vm) + dot3(B.pt, wWm);
    damp += dot3(B.df, vm) + dot3(B.dt, wWm);
  }
  // q_n, v_n, a_n in the model's coordinates (body frames, not principal)
  static void record_body(const Body& B, const Body_& body, const Principal& pr, int i, double h, double dt, double* q,
                          double* v, double* a, double& drive, double& damp, double& K, double& Ks) {
    using namespace fe;
    double TB[3], vn[3], pn[3], wn[3], vmid[3], wmid[3], wWmid[3];
    mul_t(B.R, B.t, TB);
    for (int k = 0; k < 3; ++k) {
      vn[k] = B.v[k] + h * B.im * B.f[k];
      pn[k] = B.p[k] + h * TB[k];
      wn[k] = B.iI[k] * pn[k];
      vmid[k] = 0.5 * (B.v[k] + vn[k]);
      wmid[k] = B.iI[k] * 0.5 * (B.p[k] + pn[k]);
    }
    mul(B.R, wmid, wWmid);
    drive += dot3(B.pf, vmid) + dot3(B.pt, wWmid);
    damp += dot3(B.df, vmid) + dot3(B.dt, wWmid);
    K += 0.5 * (body.mass * dot3(vn, vn) + dot3(pn, wn));
    for (int k = 0; k < 3; ++k)  // 1/2 v_{n-1/2} . M v_{n+1/2}, rotation with the momenta around the kick
      Ks += 0.5 * (body.mass * B.v[k] * (B.v[k] + dt * B.im * B.f[k]) + B.iI[k] * B.p[k] * (B.p[k] + dt * TB[k]));
    if (!body.rigid()) {  // a particle: position, velocity, acceleration only
      for (int k = 0; k < 3; ++k) {
        if (q) q[body.iq + k] = B.r[k];
        if (v) v[body.iv + k] = vn[k];
        if (a) a[body.iv + k] = B.im * B.f[k];
      }
      return;
    }
    // a body whose frame is principal (P = I: a diagonal inertia) skips the products with P, which
    // would give the same numbers (up to the sign of a zero)
    const bool axes = pr.axes[i];
    if (q) {
      for (int k = 0; k < 3; ++k) q[body.iq + k] = B.r[k];
      if (axes) {
        const double pc[4] = {pr.pq[i][0], -pr.pq[i][1], -pr.pq[i][2], -pr.pq[i][3]};
        qmul(B.e, pc, q + body.iq + 3);
      } else {
        for (int k = 0; k < 4; ++k) q[body.iq + 3 + k] = B.e[k];
      }
    }
    const double* P = pr.P[i].data();  // column-major: P x in the order of Eigen's 3 x 3 product
    const auto times_P = [P, axes](const double* x, double* y) {
      if (!axes) {
        for (int r = 0; r < 3; ++r) y[r] = x[r];
        return;
      }
      for (int r = 0; r < 3; ++r) y[r] = P[r] * x[0] + P[3 + r] * x[1] + P[6 + r] * x[2];
    };
    if (v) {
      double w[3];
      times_P(wn, w);
      for (int k = 0; k < 3; ++k) {
        v[body.iv + k] = vn[k];
        v[body.iv + 3 + k] = w[k];
      }
    }
    if (a) {  // Euler: J w' = T_B - w x J w, at v_n
      double g[3], x[3], al[3];
      cross(wn, pn, g);
      for (int k = 0; k < 3; ++k) x[k] = B.iI[k] * (TB[k] - g[k]);
      times_P(x, al);
      for (int k = 0; k < 3; ++k) {
        a[body.iv + k] = B.im * B.f[k];
        a[body.iv + 3 + k] = al[k];
      }
    }
  }
  static void drive_part(const Body& B, double* d) {
    for (int k = 0; k < 3; ++k) d[k] = B.pf[k], d[3 + k] = B.pt[k];
  }
  static void add_right(const Body& B, const Body_& body, const Principal& pr, int i, const double* d, double* a) {
    const Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> R(B.R);
    const Vec3 dT = R.transpose() * Vec3(B.pt[0] - d[3], B.pt[1] - d[4], B.pt[2] - d[5]);
    const Vec3 al = pr.P[i] * Vec3(B.iI[0] * dT[0], B.iI[1] * dT[1], B.iI[2] * dT[2]);
    for (int k = 0; k < 3; ++k) {
      a[body.iv + k] += B.im * (B.pf[k] - d[k]);
      if (body.rigid()) a[body.iv + 3 + k] += al[k];
    }
  }
  // the core's frame of body i: positions, rotations; velocities v_{n-1/2}, w of Pi, or with
  // `predicted` the predicted full-step v~_n, w~_n of the physical dampers
  static void sync_frame(const Body& B, Data& d, const Principal& pr, int i, bool predicted) {
    auto& f = d.frames3[i];
    const Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> Rp(B.R);
    f.r = Vec3(B.r[0], B.r[1], B.r[2]);
    f.R = Rp * pr.P[i].transpose();
    if (predicted) {
      f.v = Vec3(B.pv[0], B.pv[1], B.pv[2]);
      f.w = f.R.transpose() * Vec3(B.pwW[0], B.pwW[1], B.pwW[2]);
    } else {
      f.v = Vec3(B.v[0], B.v[1], B.v[2]);
      f.w = pr.P[i] * Vec3(B.iI[0] * B.p[0], B.iI[1] * B.p[1], B.iI[2] * B.p[2]);
    }
  }
  static void probes(const Model& m, Data& d, const Body* B, int ground, const Principal& pr) {
    for (int i = 0; i < ground; ++i) sync_frame(B[i], d, pr, i, true);
    eval_probes(m, d, nullptr, nullptr);
  }
  static double inv_mass(const Model& m, const Principal& pr, int b, const JointBlock& G, int r, int s) {
    const Body_& body = m.bodies[b];
    double acc = 0.0;
    for (int c = 0; c < 3; ++c) acc += G(r, c) * G(s, c) / body.mass;
    const Eigen::Matrix3d& Ji = pr.Jinv[b];
    if (body.rigid())
      for (int c = 0; c < 3; ++c)
        for (int c2 = 0; c2 < 3; ++c2) acc += G(r, 3 + c) * Ji(c, c2) * G(s, 3 + c2);
    return acc;
  }
};

}  // namespace twinbody
