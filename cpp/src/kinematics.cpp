// Body frames, coordinate rates and the mass matrix.
#include <cmath>

#include "twinbody/kernels.hpp"

namespace twinbody {

// (q, v) => the frame of body b
void update_frame(const Model& m, Data& d, int b, const double* q, const double* v) {
  const Body& body = m.bodies[b];
  if (body.kind == BodyKind::Spatial) {
    d.frames3[b] = spatial::make_frame<double>(q + body.iq, v ? v + body.iv : nullptr);
    return;
  }
  if (body.kind == BodyKind::Particle) {  // identity rotation, zero angular velocity
    const double* qb = q + body.iq;
    const double* vb = v ? v + body.iv : nullptr;
    if (m.dim == 3) {
      auto& f = d.frames3[b];
      f.r = Vec3(qb[0], qb[1], qb[2]);
      f.v = vb ? Vec3(vb[0], vb[1], vb[2]) : Vec3::Zero();
    } else {
      BodyFrame& f = d.frames[b];
      f.r = Vec2(qb[0], qb[1]);
      f.v = vb ? Vec2(vb[0], vb[1]) : Vec2::Zero();
    }
    return;
  }
  BodyFrame& f = d.frames[b];
  const double* qb = q + body.iq;
  f.r = Vec2(qb[0], qb[1]);
  const double theta = qb[2];  // read once: the compiler then makes cos and sin one sincos call
  f.c = std::cos(theta);       // (f.c could alias qb[2]: it read it again for sin, two calls)
  f.s = std::sin(theta);
  if (v) {
    const double* vb = v + body.iv;
    f.v = Vec2(vb[0], vb[1]);
    f.w = vb[2];
  } else {
    f.v.setZero();
    f.w = 0.0;
  }
}

// (q, v) => frames
void update_frames(const Model& m, Data& d, const double* q, const double* v) {
  for (size_t b = 0; b < m.bodies.size(); ++b) update_frame(m, d, static_cast<int>(b), q, v);
  if (!m.probes.empty()) eval_probes(m, d, q, v);
}

// (noinline: one compiled body for every caller, also under link-time optimization; the whole sum
// in it, a call a body cost ~30 instructions more than the term)
[[gnu::noinline]] double planar_kinetic_sum(const Model& m, const Data& d, const double* v) {
  double T = 0.0;
  for (const Body& b : m.bodies) {
    const bool particle = b.kind == BodyKind::Particle;
    double vx, vy, w;
    if (v) {
      const double* vb = v + b.iv;
      vx = vb[0], vy = vb[1], w = particle ? 0.0 : vb[2];
    } else {
      const BodyFrame& f = d.frames[&b - m.bodies.data()];
      vx = f.v.x(), vy = f.v.y(), w = particle ? 0.0 : f.w;
    }
    const double v2 = vx * vx + vy * vy;
    T += particle ? 0.5 * b.mass * v2 : 0.5 * (b.mass * v2 + b.inertia * w * w);
  }
  return T;
}

[[gnu::noinline]] double spring_potential(double k, double L, double L0) { return 0.5 * k * (L - L0) * (L - L0); }

void mass_diagonal(const Model& m, double* out) {
  for (const Body& b : m.bodies) {
    if (b.kind == BodyKind::Particle) {
      for (int i = 0; i < b.nv; ++i) out[b.iv + i] = b.mass;
      continue;
    }
    if (b.kind == BodyKind::Spatial) {  // diagonal of diag(m I3, J): J's off-diagonal terms are added apart
      for (int i = 0; i < 3; ++i) out[b.iv + i] = b.mass;
      for (int i = 0; i < 3; ++i) out[b.iv + 3 + i] = b.inertia3(i, i);
      continue;
    }
    out[b.iv] = b.mass;
    out[b.iv + 1] = b.mass;
    out[b.iv + 2] = b.inertia;
  }
}

// (q, v) => q' = N(q) v: planar bodies and particles q' = v; spatial r' = v, e' = 1/2 L(e)^T w_B
void coordinate_rates(const Model& m, const double* q, const double* v, double* qdot) {
  for (const Body& b : m.bodies) {
    if (b.kind != BodyKind::Spatial) {
      for (int i = 0; i < b.nq; ++i) qdot[b.iq + i] = v[b.iv + i];
      continue;
    }
    for (int i = 0; i < 3; ++i) qdot[b.iq + i] = v[b.iv + i];
    const Eigen::Vector4d e(q[b.iq + 3], q[b.iq + 4], q[b.iq + 5], q[b.iq + 6]);
    const Eigen::Vector4d ed = 0.5 * spatial::Lmat<double>(e).transpose() * Vec3(v[b.iv + 3], v[b.iv + 4], v[b.iv + 5]);
    for (int i = 0; i < 4; ++i) qdot[b.iq + 3 + i] = ed[i];
  }
}

// the whole mass matrix (nv x nv, row-major): the diagonal, and spatial bodies' inertia blocks J
void mass_matrix(const Model& m, double* M) {
  const int nv = m.nv;
  for (int i = 0; i < nv; ++i)
    for (int k = 0; k < nv; ++k) M[i * nv + k] = i == k ? m.mass[i] : 0.0;
  for (const Body& b : m.bodies)
    if (b.kind == BodyKind::Spatial)
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) M[(b.iv + 3 + r) * nv + b.iv + 3 + c] = b.inertia3(r, c);
}

std::vector<std::pair<int, Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>> inertia_blocks(const Model& m) {
  std::vector<std::pair<int, Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>> out;
  for (const Body& b : m.bodies)
    if (b.kind == BodyKind::Spatial) out.emplace_back(b.iv + 3, b.inertia3);
  return out;
}

double kinetic_energy(const Model& m, const Data& d) {
  if (m.dim == 2) return planar_kinetic_sum(m, d, nullptr);
  double T = 0.0;
  for (size_t b = 0; b < m.bodies.size(); ++b) {
    if (m.bodies[b].kind == BodyKind::Particle) {
      T += 0.5 * m.bodies[b].mass * d.frames3[b].v.squaredNorm();
      continue;
    }
    const auto& f = d.frames3[b];  // (a spatial scene's bodies are spatial or particles: Model::add_body)
    T += 0.5 * (m.bodies[b].mass * f.v.squaredNorm() + f.w.dot(m.bodies[b].inertia3 * f.w));
  }
  return T;
}

}  // namespace twinbody
