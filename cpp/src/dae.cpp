// The DAE residual and Jacobian of the MBD path (see dae.hpp for the equations).
#include "twinbody/dae.hpp"

#include <algorithm>
#include <stdexcept>
#include <string>

#include "twinbody/dae_system.hpp"

#include <Eigen/Dense>
#include <Eigen/SparseLU>
#include <cmath>
#include "twinbody/forces_jacobian.hpp"

namespace twinbody {

DaeLayout make_layout(const Model& m, Formulation f, double alpha, double beta, const std::vector<int>& removed_rows) {
  DaeLayout L;
  if (!removed_rows.empty()) {
    L.removed.assign(m.nc, 0);
    for (int r : removed_rows) {
      if (r < 0 || r >= m.nc) throw std::invalid_argument("removed constraint row " + std::to_string(r) + " out of range");
      L.removed[r] = 1;
    }
  }
  L.form = f;
  L.alpha = alpha;
  L.beta = beta;
  L.iq = 0;
  L.iv = m.nq;
  L.il = m.nq + m.nv;
  int n = L.il + m.nc;
  if (f == Formulation::GGL) {
    L.im = n;
    n += m.nc;
  }
  if (m.nnorm > 0) {
    L.in = n;
    n += m.nnorm;
  }
  if (m.has_drives()) L.iw = n++;
  if (m.has_dampers()) L.id = n++;
  L.n = n;
  return L;
}

// minus the motions' power: sum over motion rows of lambda (G v) (the motion exerts -G^T lambda)
static double motion_work_rate(const Model& m, const Data& d, const double* lam, const double* v) {
  double s = 0.0;
  for (int j = m.scene_joints(); j < static_cast<int>(m.joints.size()); ++j) {
    const JointDef& def = m.joints[j];
    for (int k = 0; k < 2; ++k) {
      if (def.body[k] == kGround) continue;
      const double* vk = v + m.bodies[def.body[k]].iv;
      const JointBlock& G = d.joints[j].G[k];
      for (int c = 0; c < G.cols(); ++c) s += lam[def.row] * G(0, c) * vk[c];
    }
  }
  return s;
}

// kinematic rows q' - N(q) v (+ B^T mu) and dynamic rows M v' - Q, per body
static void body_rows(const Model& m, const Data& d, const DaeLayout& L, const double* y, const double* yp,
                      double* r) {
  for (const Body& b : m.bodies) {
    const double* qd = yp + L.iq + b.iq;
    const double* v = y + L.iv + b.iv;
    const double* a = yp + L.iv + b.iv;
    double* rq = r + L.iq + b.iq;
    double* rv = r + L.iv + b.iv;
    if (b.kind == BodyKind::Planar) {  // q' = v, M v' = Q (fixed trip counts: the hot planar path)
      for (int i = 0; i < 3; ++i) rq[i] = qd[i] - v[i];
      for (int i = 0; i < 3; ++i) rv[i] = m.mass[b.iv + i] * a[i] - d.Q[b.iv + i];
      continue;
    }
    if (b.kind == BodyKind::Particle) {
      for (int i = 0; i < b.nq; ++i) rq[i] = qd[i] - v[i];
      for (int i = 0; i < b.nv; ++i) rv[i] = b.mass * a[i] - d.Q[b.iv + i];
      continue;
    }
    // spatial: r' = rdot, e' = 1/2 L(e)^T w_B - 2 e mu_norm;  m a = F, J w' = M_B - w x J w (in Q)
    const Eigen::Map<const Eigen::Vector4d> e(y + L.iq + b.iq + 3);
    const Eigen::Map<const Vec3> w(v + 3), wd(a + 3);
    const double mu_n = y[L.in + b.inorm];
    const Eigen::Vector4d ke = Eigen::Map<const Eigen::Vector4d>(qd + 3) - 0.5 * spatial::Lmat<double>(e).transpose() * w + 2.0 * mu_n * e;
    for (int i = 0; i < 3; ++i) rq[i] = qd[i] - v[i];
    for (int i = 0; i < 4; ++i) rq[3 + i] = ke[i];
    for (int i = 0; i < 3; ++i) rv[i] = b.mass * a[i] - d.Q[b.iv + i];
    const Vec3 Jwd = b.inertia3 * wd;
    for (int i = 0; i < 3; ++i) rv[3 + i] = Jwd[i] - d.Q[b.iv + 3 + i];
    r[L.in + b.inorm] = e.squaredNorm() - 1.0;
  }
}

// GGL: kinematic rows += B^T mu, B = dC/dq in the q coordinates (spatial: B_e = G_w 2 L(e))
static void add_BT(const Model& m, const Data& d, const DaeLayout& L, const double* y, double* r) {
  const double* mu = y + L.im;
  for (size_t j = 0; j < m.joints.size(); ++j) {
    const JointDef& def = m.joints[j];
    const JointEval& e = d.joints[j];
    for (int k = 0; k < 2; ++k) {
      if (def.body[k] == kGround) continue;
      const Body& b = m.bodies[def.body[k]];
      double* rq = r + L.iq + b.iq;
      if (b.kind != BodyKind::Spatial) {  // planar bodies, particles: N = I, accumulate in place
        for (int c = 0; c < b.nv; ++c) {  // same arithmetic order as the spatial branch below
          double g = 0.0;
          for (int row = 0; row < def.rows; ++row) g += e.G[k](row, c) * mu[def.row + row];
          rq[c] += g;
        }
        continue;
      }
      double g[6] = {0, 0, 0, 0, 0, 0};
      for (int c = 0; c < b.nv; ++c)
        for (int row = 0; row < def.rows; ++row) g[c] += e.G[k](row, c) * mu[def.row + row];
      for (int c = 0; c < 3; ++c) rq[c] += g[c];
      const Eigen::Map<const Eigen::Vector4d> eq(y + L.iq + b.iq + 3);
      const Eigen::Vector4d ge = 2.0 * spatial::Lmat<double>(eq).transpose() * Vec3(g[3], g[4], g[5]);
      for (int c = 0; c < 4; ++c) rq[3 + c] += ge[c];
    }
  }
}

// (t, y, y') => F
void dae_residual(const Model& m, Data& d, const DaeLayout& L, double t, const double* y, const double* yp,
                  double* r) {
  update_frames(m, d, y + L.iq, y + L.iv);
  eval_joints(m, d, t);
  eval_forces(m, d, t);
  body_rows(m, d, L, y, yp, r);
  if (L.im >= 0) add_BT(m, d, L, y, r);
  add_GT(m, d, y + L.il, 1.0, r + L.iv);
  if (L.form == Formulation::Index1) apply_G(m, d, yp + L.iv, r + L.il);
  const double a2 = 2.0 * L.alpha, b2 = L.beta * L.beta;
  for (size_t j = 0; j < m.joints.size(); ++j) {
    const JointDef& def = m.joints[j];
    const JointEval& e = d.joints[j];
    for (int i = 0; i < def.rows; ++i) {
      const int row = def.row + i;
      if (L.is_removed(row)) {
        r[L.il + row] = y[L.il + row];
        if (L.im >= 0) r[L.im + row] = y[L.im + row];
        continue;
      }
      switch (L.form) {
        case Formulation::GGL:
          r[L.il + row] = e.C[i];
          r[L.im + row] = e.Cd[i];
          break;
        case Formulation::Index1:
          r[L.il + row] += -e.gamma[i] + a2 * e.Cd[i] + b2 * e.C[i];
          break;
        case Formulation::Index3:
          r[L.il + row] = e.C[i];
          break;
      }
    }
  }
  if (L.iw >= 0) r[L.iw] = yp[L.iw] - d.power + motion_work_rate(m, d, y + L.il, y + L.iv);
  if (L.id >= 0) r[L.id] = yp[L.id] - d.dissipation;
}

// (t, y, y', cj) => dF/dy + cj dF/dy'
template <class Acc>
void dae_jacobian(const Model& m, Data& d, const DaeLayout& L, double t, const double* y, const double* yp,
                  double cj, Acc& acc) {
  if (m.dim == 3) return dae_jacobian_spatial(m, d, L, t, y, yp, cj, acc);
  const double* q = y + L.iq;
  const double* v = y + L.iv;
  const double* a = yp + L.iv;
  update_frames(m, d, q, v);
  eval_joints(m, d, t);
  const double* mass = m.mass.data();
  for (int i = 0; i < m.nq; ++i) {
    acc.add(L.iq + i, L.iq + i, cj);
    acc.add(L.iq + i, L.iv + i, -1.0);
  }
  for (int i = 0; i < m.nv; ++i) acc.add(L.iv + i, L.iv + i, cj * mass[i]);
  add_force_jacobian(m, d, t, L.iv, L.iq, L.iv, L.iw, L.id, -1.0, acc);
  if (!m.probes.empty()) add_state_law_jacobian(m, d, L, t, y, acc);
  if (L.iw >= 0) acc.add(L.iw, L.iw, cj);
  if (L.id >= 0) acc.add(L.id, L.id, cj);

  const double a2 = 2.0 * L.alpha, b2 = L.beta * L.beta;
  JointSecond s1, s2;
  const bool second = !L.first_order;
  by_value(acc, true);
  for (size_t j = 0; j < m.joints.size(); ++j) {
    const JointDef& def = m.joints[j];
    const JointEval& e = d.joints[j];
    const double* lam = y + L.il + def.row;
    if (second) {  // (first-order: s1, s2 unused; the entries they give are left out of the pattern)
      joint_second(m, d, static_cast<int>(j), lam, L.form == Formulation::Index1 ? a : v, s1);
      if (L.form == Formulation::GGL) joint_second(m, d, static_cast<int>(j), y + L.im + def.row, nullptr, s2);
      if (L.form == Formulation::Index1) joint_second(m, d, static_cast<int>(j), lam, v, s2);
    }
    const bool motion_work = L.iw >= 0 && static_cast<int>(j) >= m.scene_joints();
    if (motion_work) {  // the work row's lambda (G v): d/dlambda = G v, d/dv = lambda G, d/dq = lambda d(G v)/dq
      double Gv = 0.0;
      for (int k = 0; k < 2; ++k)
        if (def.body[k] != kGround)
          for (int c = 0; c < e.G[k].cols(); ++c) Gv += e.G[k](0, c) * v[m.bodies[def.body[k]].iv + c];
      acc.add(L.iw, L.il + def.row, Gv);
    }
    const JointSecond& sv = L.form == Formulation::Index1 ? s2 : s1;  // u = v
    for (int k = 0; k < 2; ++k) {
      if (def.body[k] == kGround) continue;
      const Body& bk = m.bodies[def.body[k]];
      const JointBlock& G = e.G[k];
      if (motion_work)
        for (int c = 0; c < bk.nv; ++c) {
          acc.add(L.iw, L.iv + bk.iv + c, lam[0] * G(0, c));
          if (second) acc.add(L.iw, L.iq + bk.iq + c, lam[0] * sv.Du[k](0, c));
        }
      for (int r = 0; r < def.rows; ++r) {
        const int row = def.row + r;
        const bool removed = L.is_removed(row);
        for (int c = 0; c < bk.nv; ++c) {
          acc.add(L.iv + bk.iv + c, L.il + row, G(r, c));  // G^T lambda in the dynamics
          if (removed) {
            if (L.form == Formulation::GGL) acc.add(L.iq + bk.iq + c, L.im + row, G(r, c));
            continue;
          }
          switch (L.form) {
            case Formulation::GGL:
              acc.add(L.il + row, L.iq + bk.iq + c, G(r, c));        // dC/dq
              acc.add(L.iq + bk.iq + c, L.im + row, G(r, c));        // G^T mu in the kinematics
              acc.add(L.im + row, L.iv + bk.iv + c, G(r, c));        // d(G v)/dv
              if (second) acc.add(L.im + row, L.iq + bk.iq + c, s1.Du[k](r, c));  // d(G v)/dq
              break;
            case Formulation::Index3:
              acc.add(L.il + row, L.iq + bk.iq + c, G(r, c));
              break;
            case Formulation::Index1:
              acc.add(L.il + row, L.iv + bk.iv + c, (cj + a2) * G(r, c) - (second ? s1.Dgv[k](r, c) : 0.0));
              if (second)
                acc.add(L.il + row, L.iq + bk.iq + c,
                        s1.Du[k](r, c) - s1.Dgq[k](r, c) + a2 * s2.Du[k](r, c) + b2 * G(r, c));
              else if (b2 != 0.0)  // (first-order: only beta's term; without it no entry, as spatial)
                acc.add(L.il + row, L.iq + bk.iq + c, b2 * G(r, c));
              break;
          }
        }
      }
      for (int l = 0; l < 2 && second; ++l) {  // d(G^T w)/dq terms
        if (def.body[l] == kGround) continue;
        const Body& bl = m.bodies[def.body[l]];
        for (int r = 0; r < bk.nv; ++r)
          for (int c = 0; c < bl.nq; ++c) {
            acc.add(L.iv + bk.iv + r, L.iq + bl.iq + c, s1.Hw[k][l](r, c));
            if (L.form == Formulation::GGL) acc.add(L.iq + bk.iq + r, L.iq + bl.iq + c, s2.Hw[k][l](r, c));
          }
      }
    }
  }
  by_value(acc, false);
  add_removed_rows(L, acc);
}

template void dae_jacobian<DenseAcc>(const Model&, Data&, const DaeLayout&, double, const double*, const double*,
                                     double, DenseAcc&);
template void dae_jacobian<DenseColAcc>(const Model&, Data&, const DaeLayout&, double, const double*, const double*,
                                        double, DenseColAcc&);
template void dae_jacobian<SparseAcc>(const Model&, Data&, const DaeLayout&, double, const double*, const double*,
                                      double, SparseAcc&);
template void dae_jacobian<PatternAcc>(const Model&, Data&, const DaeLayout&, double, const double*,
                                       const double*, double, PatternAcc&);

void DaeSystem::analyse_sparsity() {
  // the pattern at two generic states (irregular values: no symmetry that zeroes an entry, such as
  // w x w; every structural entry is added regardless of its value but the joints', accum.hpp)
  const int n = layout.n;
  PatternAcc pat;
  for (int s = 0; s < 2; ++s) {
    Vec y(n), yp(n);
    for (int i = 0; i < n; ++i) {
      y[i] = 0.3 + 0.2 * std::sin(1.7 * i + 0.4 + s);
      yp[i] = 0.2 + 0.1 * std::cos(2.3 * i + 0.9 * s);
    }
    dae_jacobian(model, data, layout, 0.0, y.data(), yp.data(), 1.0 + s, pat);
  }
  auto& e = pat.entries;
  std::sort(e.begin(), e.end(),
            [](auto& a, auto& b) { return a.second != b.second ? a.second < b.second : a.first < b.first; });
  e.erase(std::unique(e.begin(), e.end()), e.end());
  colptr.assign(n + 1, 0);
  rowind.clear();
  for (auto& rc : e) {
    colptr[rc.second + 1]++;
    rowind.push_back(rc.first);
  }
  for (int c = 0; c < n; ++c) colptr[c + 1] += colptr[c];
}

void DaeSystem::set_sparsity(const int* c, long ncolptr, const int* r, long nnz) {
  const int n = layout.n;
  bool ok = ncolptr == n + 1 && c[0] == 0 && c[n] == nnz;
  for (int j = 0; ok && j < n; ++j) ok = c[j] <= c[j + 1];
  for (long k = 0; ok && k < nnz; ++k) ok = r[k] >= 0 && r[k] < n;
  if (!ok)
    throw std::invalid_argument("set_sparsity: not a CSC pattern of " + std::to_string(n) +
                                " columns (colptr of n + 1 nondecreasing offsets from 0 to len(rowind))");
  colptr.assign(c, c + n + 1);
  rowind.assign(r, r + nnz);
}

void DaeSystem::pack(double t, const double* q, const double* v, const double* a, const double* lambda,
                     const double* energy, double* y, double* yp) {
  const DaeLayout& L = layout;
  std::fill(y, y + L.n, 0.0);
  std::fill(yp, yp + L.n, 0.0);
  std::copy(q, q + model.nq, y + L.iq);
  coordinate_rates(model, q, v, yp + L.iq);
  std::copy(v, v + model.nv, y + L.iv);
  std::copy(a, a + model.nv, yp + L.iv);
  std::copy(lambda, lambda + model.nc, y + L.il);
  if (energy) {
    if (L.iw >= 0) y[L.iw] = energy[L.iw];
    if (L.id >= 0) y[L.id] = energy[L.id];
  }
  if (L.iw >= 0 || L.id >= 0) {
    update_frames(model, data, q, v);
    eval_forces(model, data, t);
    if (L.iw >= 0) yp[L.iw] = data.power;
    if (L.id >= 0) yp[L.id] = data.dissipation;
  }
}

void DaeSystem::restart_vectors(double t, const double* y_last, double* y, double* yp) {
  const double* q = y_last + layout.iq;
  const double* v = y_last + layout.iv;
  std::vector<double> a(model.nv), lam(model.nc);
  accelerations(t, q, v, a.data(), lam.data());
  pack(t, q, v, a.data(), lam.data(), y_last, y, yp);
}

std::vector<int> DaeSystem::removed_rows() const {
  std::vector<int> out;
  for (int r = 0; r < static_cast<int>(layout.removed.size()); ++r)
    if (layout.removed[r]) out.push_back(r);
  return out;
}

double DaeSystem::initial_step(double t, const double* y, const double* yp, double rtol, const double* atol) {
  const int n = layout.n;
  Vec w(n), y1(n), r(n), r0(n), dy(n);
  for (int i = 0; i < n; ++i) w[i] = 1.0 / (rtol * std::abs(y[i]) + atol[i]);
  const auto wrms = [&](const double* v) {
    double s = 0.0;
    for (int i = 0; i < n; ++i) s += (v[i] * w[i]) * (v[i] * w[i]);
    return std::sqrt(s / n);
  };
  const double ypnorm = wrms(yp);
  if (!(ypnorm > 0.0) || !std::isfinite(ypnorm)) return 0.0;
  double delta = 0.5 / ypnorm;
  // the Newton matrix: dense LU up to kDense unknowns, else the sparse LU on the fixed pattern
  constexpr int kDense = 300;
  if (n > kDense && colptr.empty()) analyse_sparsity();
  // F at the start itself: what the start leaves of its rows (an assembly's 1e-12) is not y''
  dae_residual(model, data, layout, t, y, yp, r0.data());
  for (int pass = 0; pass < 2; ++pass) {
    for (int i = 0; i < n; ++i) y1[i] = y[i] + delta * yp[i];
    dae_residual(model, data, layout, t + delta, y1.data(), yp, r.data());
    r -= r0;
    if (n <= kDense) {
      Eigen::MatrixXd J = Eigen::MatrixXd::Zero(n, n);
      DenseColAcc acc{J.data(), n};
      dae_jacobian(model, data, layout, t + delta, y1.data(), yp, 1.0 / delta, acc);
      dy = J.partialPivLu().solve(-r);
    } else {
      std::vector<double> x(rowind.size(), 0.0);
      SparseAcc acc{colptr.data(), rowind.data(), x.data()};
      dae_jacobian(model, data, layout, t + delta, y1.data(), yp, 1.0 / delta, acc);
      const Eigen::Map<const Eigen::SparseMatrix<double>> J(n, n, static_cast<long>(x.size()), colptr.data(),
                                                            rowind.data(), x.data());
      Eigen::SparseLU<Eigen::SparseMatrix<double>> lu(J);
      if (lu.info() != Eigen::Success) return 0.0;
      dy = lu.solve(-r);
    }
    const double e = wrms(dy.data());
    if (!(e > 0.0) || !std::isfinite(e)) return 0.0;
    const double h = delta * std::sqrt(0.5 / e);
    // Once more at delta = h where the first pass was past the range where dy ~ delta^2 y'' (h <
    // delta), and always on GGL and index 3: their J(cj) has a condition ~ cj^2 (index 2 and 3
    // rows), so at IDA's own delta (~1e-9 s at rtol 1e-8) the solve leaves dy at the level of its
    // rounding (two starts 1e-12 apart gave 2.6e-5 and 2.1e-5 s); index 1's ~ cj leaves 1e-7.
    if (pass == 1 || (h >= delta && layout.form == Formulation::Index1)) return h;
    delta = h;
  }
  return delta;
}

std::vector<int> DaeSystem::kinematic_unknowns() const {
  std::vector<int> out;
  if (layout.form == Formulation::GGL) return out;
  for (int i = 0; i < model.nq; ++i) out.push_back(layout.iq + i);
  if (layout.in >= 0)
    for (int i = 0; i < model.nnorm; ++i) out.push_back(layout.in + i);
  return out;
}

}  // namespace twinbody
