// The IDA Jacobian dF/dy + cj dF/dy' of spatial scenes, written out by hand (dae.hpp has F).
//
// Joints. Every row of a spatial joint type is f(x_1, .., x_m), x_p attached vectors: a point
// x = r + R s or a direction x = R s of one of the joint's bodies (the row builder of
// joints/rows.hpp: f a component of a difference, a dot product, a distance or an angle). With
// J_p = dx_p/d(rdot, w_B), X_p = dx_p/d(r, e), xd_p = J_p v, jdv_p = Gdot v's part of x_p, and the
// row's gradient g_p = df/dx_p and Hessian H_pq = d2f/dx_p dx_q:
//   G       = sum_p g_p^T J_p                          dC/dq = sum_p g_p^T X_p
//   d(G u)/dq = sum_p g_p^T d(J_p u)/dq + sum_pq (J_p u)^T H_pq X_q
//   gamma   = -(sum_p g_p . jdv_p + sum_pq xd_p^T H_pq xd_q)   (distance, angle: H depends on x, one more term)
//   d(G^T w)/dq for body k = sum_{p on k} d(J_p^T)/dq (w g_p) + J_p^T sum_q w H_pq X_q,
// where d(R c)/de, d(R^T c)/de are spatial.hpp's dR. Each attached vector (Prim) is built once
// with its derivative blocks; each row chains through them and writes its own small dense blocks
// (G, dC/dq, d(Gv)/dq, d gamma/dq, d gamma/dv per body); the multiplier terms G^T lambda and
// B^T mu are gathered per attached vector (g_p weighted, sum_q H_pq X_q weighted) and written
// when the joint is done. A motion row (joints/motion.hpp) also enters the work row, lambda (G v).
// Force elements (springs, torques, point forces, actuators) and the bodies' own rows (kinematics,
// inertia, gyroscopic terms, normalization) by hand as well, in the same (r, e), (rdot, w_B).
// These hold each drive law's value u fixed; a law that reads the state adds Qhat du/dy
// (state_laws.cpp, add_state_law_jacobian).
#include <stdexcept>
#include <string>

#include "twinbody/dae.hpp"
#include "twinbody/forces/spring.hpp"
#include "twinbody/joint_list.hpp"

namespace twinbody {

namespace {

namespace sp = spatial;
using M3 = Eigen::Matrix3d;
using M34 = sp::M34;
using M36 = Eigen::Matrix<double, 3, 6>;
using M37 = Eigen::Matrix<double, 3, 7>;
using M67 = Eigen::Matrix<double, 6, 7>;
using R6 = Eigen::Matrix<double, 1, 6>;
using R7 = Eigen::Matrix<double, 1, 7>;
using V6 = Eigen::Matrix<double, 6, 1>;

// What a formulation's Jacobian needs of the rows' second-order terms.
struct Needs {
  bool rate;   // d(G v)/dq (GGL, index-1)
  bool accel;  // d(G a)/dq, d gamma/d(q, v) (index-1)
  bool mu;     // B^T mu in the kinematic rows (GGL)
  bool second = true;  // the rows' second-order terms (false: DaeLayout::first_order)
};

// One body of an element: where its coordinates and velocities are in y (ground: none).
struct Slot {
  const sp::Frame<double>* f;
  int iq = 0, iv = 0, nq = 0, nv = 0;  // nq = 0: the ground
  bool rigid = false;                  // has (e, w_B) (not a particle, not the ground)
  Eigen::Vector4d e = Eigen::Vector4d::Zero();
  Vec3 ra = Vec3::Zero(), wa = Vec3::Zero();  // accelerations from y' (index-1)
  bool moving() const { return nq > 0; }
};

Slot make_slot(const Model& m, const Data& d, const DaeLayout& L, int body, const double* y, const double* yp) {
  Slot s;
  s.f = &d.frame3(body);
  if (body == kGround) return s;
  const Body& b = m.bodies[body];
  s.iq = L.iq + b.iq;
  s.iv = L.iv + b.iv;
  s.nq = b.nq;
  s.nv = b.nv;
  s.rigid = b.rigid();
  s.ra = Vec3(yp[s.iv], yp[s.iv + 1], yp[s.iv + 2]);
  if (s.rigid) {
    s.e = Eigen::Map<const Eigen::Vector4d>(y + s.iq + 3);
    s.wa = Vec3(yp[s.iv + 3], yp[s.iv + 4], yp[s.iv + 5]);
  }
  return s;
}

// An attached vector x = delta r + R s (delta = 1: a point, 0: a direction) of slot k, with what the
// Jacobian needs of it. Blocks over (r, e) are 3 x 7 (a particle: the first 3 columns), over
// (rdot, w_B) 3 x 6 (a particle: the first 3).
struct Prim {
  int k = 0;
  bool moving = false, rigid = false;
  Vec3 s;
  Vec3 x, xd, jdv, xa;  // value, rate J v, velocity-product term R (w x (w x s)), J a (index-1)
  M36 J;                // dx/d(rdot, w)
  M37 X;                // dx/d(r, e)
  M34 Xde, Xae, Jdve;   // d(xd)/de, d(xa)/de, d(jdv)/de
  M3 Jdvw;              // d(jdv)/dw
};

Prim make_prim(const Slot& S, int k, bool point, const Vec3& s, const Needs& n) {
  Prim p;
  const sp::Frame<double>& f = *S.f;
  p.k = k;
  p.moving = S.moving();
  p.rigid = S.rigid;
  p.s = s;
  const Vec3 ws = f.w.cross(s), wws = f.w.cross(ws);
  p.x = f.R * s;
  p.xd = f.R * ws;
  if (point) {
    p.x += f.r;
    p.xd += f.v;
  }
  p.jdv = f.R * wws;
  if (!p.moving) return p;
  p.J.setZero();
  p.X.setZero();
  if (point) {
    p.J.leftCols<3>().setIdentity();
    p.X.leftCols<3>().setIdentity();
  }
  if (n.accel) p.xa = (point ? S.ra : Vec3::Zero()) + f.R * S.wa.cross(s);
  if (!p.rigid) return p;
  p.J.rightCols<3>() = -f.R * sp::skew<double>(s);
  p.X.rightCols<4>() = sp::dR(S.e, s);
  if (n.rate) p.Xde = sp::dR(S.e, ws);
  if (n.accel) {
    p.Xae = sp::dR(S.e, S.wa.cross(s));
    p.Jdve = sp::dR(S.e, wws);
    // d(w x (w x s))/dw = (w . s) I + w s^T - 2 s w^T
    p.Jdvw = f.R * (f.w.dot(s) * M3::Identity() + f.w * s.transpose() - 2.0 * s * f.w.transpose());
  }
  return p;
}

// c_0 x_p0 + c_1 x_p1 (n terms, at most 2), or a constant (n = 0)
struct Lin {
  int n = 0;
  int p[2] = {0, 0};
  double c[2] = {0.0, 0.0};
  Vec3 x = Vec3::Zero(), xd = Vec3::Zero();
};

// a row's gradient and Hessian in the attached vectors: H_pq = h I (H null) or h H per pair
// (16 pairs: the angle row's 4 x 4)
struct RowTerms {
  struct G {
    int p;
    Vec3 g;
  } g[4];
  struct Pair {
    int p, q;
    double h;
    const M3* H;
  } pairs[16];
  int ng = 0, npairs = 0;
  void grad(int p, const Vec3& v) { g[ng++] = {p, v}; }
  void pair(int p, int q, double h, const M3* H = nullptr) { pairs[npairs++] = {p, q, h, H}; }
};
// a row's derivative blocks per body
struct Blocks {
  R6 G, Dgv;         // G, d gamma/dv
  R7 Cq, Dv, Da, Dg;  // dC/dq, d(G v)/dq, d(G a)/dq, d gamma/dq
  void zero() {
    G.setZero();
    Dgv.setZero();
    Cq.setZero();
    Dv.setZero();
    Da.setZero();
    Dg.setZero();
  }
};
// per attached vector, the multiplier-weighted gradients and Hessian columns sum_q w H_pq X_q
struct Weights {
  Vec3 gl, gm;
  M37 Yl[2], Ym[2];
};

// A joint's rows as the row builder of joints/rows.hpp: writes their derivatives into acc.
template <class Acc>
class JointJacobian {
 public:
  // attached vectors per joint (the fixed joint, the most: 7); a row of the builder has at most
  // 4 terms (2 x 2, the angle's 4 attached vectors), so RowTerms' 4 gradients and 16 pairs hold any
  static constexpr int kMaxPrims = 8;

  JointJacobian(const Model& m, const Data& d, const DaeLayout& L, const JointDef& def, const double* y,
                const double* yp, double cj, const Needs& n, Acc& acc)
      : L_(L), def_(def), cj_(cj), n_(n), acc_(acc), lam_(y + L.il + def.row),
        mu_(L.im >= 0 ? y + L.im + def.row : nullptr), work_(L.iw >= 0 && joint_info(def.type).motion) {
    if (work_ && n_.second) n_.rate = true;  // the work row's d(lambda G v)/dq
    for (int k = 0; k < 2; ++k) {
      S_[k] = make_slot(m, d, L, def.body[k], y, yp);
      if (S_[k].rigid) Lt_[k] = sp::Lmat<double>(S_[k].e).transpose();
      h_mu_[k].setZero();
      D_[k].zero();
    }
  }

  Lin point(int k, const Vec3& s) { return add_prim(k, true, s); }
  Lin vector(int k, const Vec3& u) { return add_prim(k, false, u); }
  Lin diff(const Lin& x1, const Lin& x0) const {
    Lin d;
    d.n = 2;
    d.p[0] = x1.p[0], d.c[0] = 1.0;
    d.p[1] = x0.p[0], d.c[1] = -1.0;
    d.x = x1.x - x0.x;
    d.xd = x1.xd - x0.xd;
    return d;
  }

  void component(int row, const Lin& d, int i) {
    Lin e;
    e.x = Vec3::Unit(i);
    dot(row, e, d);
  }

  // C = x . y: g = y for x's terms, x for y's; H = I between x's and y's terms
  void dot(int row, const Lin& x, const Lin& y) {
    RowTerms r;
    for (int a = 0; a < x.n; ++a) r.grad(x.p[a], x.c[a] * y.x);
    for (int b = 0; b < y.n; ++b) r.grad(y.p[b], y.c[b] * x.x);
    for (int a = 0; a < x.n; ++a)
      for (int b = 0; b < y.n; ++b) {
        r.pair(x.p[a], y.p[b], x.c[a] * y.c[b]);
        r.pair(y.p[b], x.p[a], x.c[a] * y.c[b]);
      }
    emit(row, r);
  }

  // C = |d| - length: g = u, H = (I - u u^T) / L for every pair of d's terms; gamma's
  // (|d'|^2 - (u . d')^2) / L part also depends on d itself
  void distance(int row, const Lin& d, double /*length*/) {
    RowTerms r;
    const double Ln = d.x.norm();
    const Vec3 u = Ln > 0.0 ? Vec3(d.x / Ln) : Vec3(Vec3::UnitX());
    const M3 P = Ln > 0.0 ? M3((M3::Identity() - u * u.transpose()) / Ln) : M3(M3::Zero());
    for (int a = 0; a < d.n; ++a) r.grad(d.p[a], d.c[a] * u);
    for (int a = 0; a < d.n; ++a)
      for (int b = 0; b < d.n; ++b) r.pair(d.p[a], d.p[b], d.c[a] * d.c[b], &P);
    Vec3 phi_d = Vec3::Zero();  // d/dd of (|d'|^2 - (u . d')^2) / L at fixed d'
    if (Ln > 0.0) {
      const double ud = u.dot(d.xd);
      const double phi = (d.xd.squaredNorm() - ud * ud) / Ln;
      phi_d = -phi / Ln * u - 2.0 * ud / Ln * (P * d.xd);
    }
    if (n_.accel)
      for (int a = 0; a < d.n; ++a) {
        const Prim& q = prim_[d.p[a]];
        if (q.moving) D_[q.k].Dg -= d.c[a] * phi_d.transpose() * q.X;
      }
    emit(row, r);
  }

  // C = phi(y, x) = atan2(y, x), y = y0 . y1, x = x0 . x1 (attached vectors, slots s = 0..3):
  // g_s = phi_y dy_s + phi_x dx_s (dy_s = dy/dx_s: y1, y0, 0, 0; dx_s: 0, 0, x1, x0), and
  //   H_st = phi_yy dy_s dy_t^T + phi_xy (dy_s dx_t^T + dx_s dy_t^T) + phi_xx dx_s dx_t^T
  //          + phi_y I [st = 01, 10] + phi_x I [st = 23, 32];
  // gamma's sum xd^T H xd = phi_yy y'^2 + 2 phi_xy y'x' + phi_xx x'^2 + phi_y sy + phi_x sx
  // (sy = 2 y0' . y1', sx = 2 x0' . x1') depends on x through the phi's: its d/dx_s at fixed xd
  // takes phi's third derivatives
  void angle(int row, const Lin& y0, const Lin& y1, const Lin& x0, const Lin& x1) {
    const Lin* v[4] = {&y0, &y1, &x0, &x1};
    for (const Lin* l : v)
      if (l->n != 1) throw std::logic_error("angle row of joint type " + std::to_string(def_.type) +
                                            ": its four terms are attached vectors (b.point, b.vector)");
    const double y = y0.x.dot(y1.x), x = x0.x.dot(x1.x), r2 = x * x + y * y, r4 = r2 * r2, r6 = r4 * r2;
    const double py = x / r2, px = -y / r2;                                      // phi_y, phi_x
    const double pyy = -2.0 * x * y / r4, pxy = (y * y - x * x) / r4, pxx = -pyy;  // second
    const double tyyy = 2.0 * x * (3.0 * y * y - x * x) / r6, tyyx = 2.0 * y * (3.0 * x * x - y * y) / r6;
    const double tyxx = -tyyy, txxx = -tyyx;  // third (phi is harmonic)
    const Vec3 z = Vec3::Zero();
    const Vec3 dy[4] = {y1.x, y0.x, z, z}, dx[4] = {z, z, x1.x, x0.x};
    RowTerms r;
    M3 H[16];
    for (int s = 0; s < 4; ++s) r.grad(v[s]->p[0], py * dy[s] + px * dx[s]);
    for (int s = 0; s < 4; ++s)
      for (int t = 0; t < 4; ++t) {
        M3& h = H[4 * s + t];
        h = pyy * dy[s] * dy[t].transpose() + pxy * (dy[s] * dx[t].transpose() + dx[s] * dy[t].transpose()) +
            pxx * dx[s] * dx[t].transpose();
        if (s + t == 1) h.diagonal().array() += py;
        if (s + t == 5) h.diagonal().array() += px;
        r.pair(v[s]->p[0], v[t]->p[0], 1.0, &h);
      }
    if (n_.accel) {
      const double yd = y1.x.dot(y0.xd) + y0.x.dot(y1.xd), xd = x1.x.dot(x0.xd) + x0.x.dot(x1.xd);
      const double sy = 2.0 * y0.xd.dot(y1.xd), sx = 2.0 * x0.xd.dot(x1.xd);
      const double ay = tyyy * yd * yd + 2.0 * tyyx * yd * xd + tyxx * xd * xd + pyy * sy + pxy * sx;
      const double ax = tyyx * yd * yd + 2.0 * tyxx * yd * xd + txxx * xd * xd + pxy * sy + pxx * sx;
      const double by = 2.0 * (pyy * yd + pxy * xd), bx = 2.0 * (pxy * yd + pxx * xd);
      const Vec3 dyd[4] = {y1.xd, y0.xd, z, z}, dxd[4] = {z, z, x1.xd, x0.xd};  // d(y', x')/dx_s at fixed xd
      for (int s = 0; s < 4; ++s) {
        const Prim& q = prim_[v[s]->p[0]];
        const Vec3 phi = ay * dy[s] + ax * dx[s] + by * dyd[s] + bx * dxd[s];
        if (q.moving) D_[q.k].Dg -= phi.transpose() * q.X;
      }
    }
    emit(row, r);
  }

  // the multiplier terms d(G^T lambda)/dq (dynamics) and d(B^T mu)/dq (GGL kinematics)
  void finish() {
    if (!n_.second) return;
    M67 Hl[2][2], Hm[2][2];
    for (int k = 0; k < 2; ++k)
      for (int l = 0; l < 2; ++l) {
        Hl[k][l].setZero();
        Hm[k][l].setZero();
      }
    for (int i = 0; i < np_; ++i) {
      const Prim& p = prim_[i];
      if (!p.moving) continue;
      const int k = p.k;
      const Eigen::Matrix<double, 6, 3> Jt = p.J.transpose();
      for (int l = 0; l < 2; ++l) {
        if (!S_[l].moving()) continue;
        Hl[k][l].noalias() += Jt * W_[i].Yl[l];
        if (n_.mu) Hm[k][l].noalias() += Jt * W_[i].Ym[l];
      }
      if (!p.rigid) continue;  // J_p^T g = [delta g; s x R^T g]
      const M3 S = sp::skew<double>(p.s);
      Hl[k][k].block<3, 4>(3, 3) += S * sp::dR(S_[k].e, W_[i].gl, true);
      if (n_.mu) Hm[k][k].block<3, 4>(3, 3) += S * sp::dR(S_[k].e, W_[i].gm, true);
    }
    for (int k = 0; k < 2; ++k) {
      const Slot& a = S_[k];
      if (!a.moving()) continue;
      for (int l = 0; l < 2; ++l) {
        const Slot& b = S_[l];
        if (!b.moving()) continue;
        for (int r = 0; r < a.nv; ++r)
          for (int c = 0; c < b.nq; ++c) acc_.add(a.iv + r, b.iq + c, Hl[k][l](r, c));
        if (!n_.mu) continue;
        // B^T mu = [G_r^T mu; 2 L(e)^T G_w^T mu]
        for (int r = 0; r < 3; ++r)
          for (int c = 0; c < b.nq; ++c) acc_.add(a.iq + r, b.iq + c, Hm[k][l](r, c));
        if (!a.rigid) continue;
        Eigen::Matrix<double, 4, 7> Bq = 2.0 * Lt_[k] * Hm[k][l].bottomRows<3>();
        if (l == k) Bq.rightCols<4>() += 2.0 * sp::dLT(h_mu_[k].tail<3>());
        for (int r = 0; r < 4; ++r)
          for (int c = 0; c < b.nq; ++c) acc_.add(a.iq + 3 + r, b.iq + c, Bq(r, c));
      }
    }
  }

 private:

  Lin add_prim(int k, bool point, const Vec3& s) {
    if (np_ == kMaxPrims)
      throw std::logic_error("joint type " + std::to_string(def_.type) + " uses more than " +
                             std::to_string(kMaxPrims) + " attached vectors: raise kMaxPrims in dae_spatial.cpp");
    const int i = np_++;
    prim_[i] = make_prim(S_[k], k, point, s, n_);
    Weights& w = W_[i];
    w.gl.setZero();
    w.gm.setZero();
    for (int l = 0; l < 2; ++l) {
      w.Yl[l].setZero();
      w.Ym[l].setZero();
    }
    Lin x;
    x.n = 1;
    x.p[0] = i;
    x.c[0] = 1.0;
    x.x = prim_[i].x;
    x.xd = prim_[i].xd;
    return x;
  }

  void emit(int row, const RowTerms& r) {
    const double lam = lam_[row], mu = mu_ ? mu_[row] : 0.0;
    gv_ = 0.0;
    for (int a = 0; a < r.ng; ++a) {
      const Prim& p = prim_[r.g[a].p];
      if (!p.moving) continue;
      const Eigen::RowVector3d g = r.g[a].g.transpose();
      Blocks& B = D_[p.k];
      gv_ += r.g[a].g.dot(p.xd);
      B.G.noalias() += g * p.J;
      B.Cq.noalias() += g * p.X;
      if (p.rigid && n_.rate) B.Dv.tail<4>().noalias() += g * p.Xde;
      if (p.rigid && n_.accel) {
        B.Da.tail<4>().noalias() += g * p.Xae;
        B.Dg.tail<4>().noalias() -= g * p.Jdve;
        B.Dgv.tail<3>().noalias() -= g * p.Jdvw;
      }
      W_[r.g[a].p].gl += lam * r.g[a].g;
      if (n_.mu) W_[r.g[a].p].gm += mu * r.g[a].g;
    }
    for (int a = 0; a < (n_.second ? r.npairs : 0); ++a) {  // (the pairs' terms: all second-order)
      const Prim& p = prim_[r.pairs[a].p];
      const Prim& q = prim_[r.pairs[a].q];
      if (!p.moving || !q.moving) continue;
      const double h = r.pairs[a].h;
      const M3* H = r.pairs[a].H;
      const M37 HX = H ? M37(h * (*H) * q.X) : M37(h * q.X);
      Blocks& B = D_[q.k];
      if (n_.rate) B.Dv.noalias() += p.xd.transpose() * HX;
      if (n_.accel) {
        const Vec3 Hxd = H ? Vec3(h * (H->transpose() * p.xd)) : Vec3(h * p.xd);  // (xd_p^T H_pq)^T
        B.Da.noalias() += p.xa.transpose() * HX;
        B.Dg.noalias() -= p.jdv.transpose() * HX;
        if (q.rigid) B.Dg.tail<4>().noalias() -= 2.0 * Hxd.transpose() * q.Xde;
        B.Dgv.noalias() -= 2.0 * Hxd.transpose() * q.J;
      }
      W_[r.pairs[a].p].Yl[q.k] += lam * HX;
      if (n_.mu) W_[r.pairs[a].p].Ym[q.k] += mu * HX;
    }
    write_row(row);
  }

  void write_row(int row) {
    const double a2 = 2.0 * L_.alpha, b2 = L_.beta * L_.beta;
    const int rg = def_.row + row;
    const bool removed = L_.is_removed(rg);
    if (work_) acc_.add(L_.iw, L_.il + rg, gv_);  // the work row's lambda (G v) (dae.cpp)
    for (int k = 0; k < 2; ++k) {
      const Slot& S = S_[k];
      Blocks& B = D_[k];
      if (!S.moving()) continue;
      for (int c = 0; c < S.nv; ++c) acc_.add(S.iv + c, L_.il + rg, B.G(c));  // G^T lambda
      if (work_) {
        for (int c = 0; c < S.nv; ++c) acc_.add(L_.iw, S.iv + c, lam_[row] * B.G(c));
        for (int i = 0; i < S.nq; ++i) acc_.add(L_.iw, S.iq + i, lam_[row] * B.Dv(i));
      }
      if (n_.mu) {                                                          // B^T mu
        for (int c = 0; c < 3; ++c) acc_.add(S.iq + c, L_.im + rg, B.G(c));
        if (S.rigid) {
          const Eigen::Vector4d Be = 2.0 * Lt_[k] * B.G.tail<3>().transpose();
          for (int i = 0; i < 4; ++i) acc_.add(S.iq + 3 + i, L_.im + rg, Be[i]);
        }
        h_mu_[k] += mu_[row] * B.G.transpose();
      }
      if (!removed) {
        switch (L_.form) {
          case Formulation::GGL:  // C, G v
            for (int i = 0; i < S.nq; ++i) acc_.add(L_.il + rg, S.iq + i, B.Cq(i));
            if (n_.second)  // (first-order: d(G v)/dq left out, not in the pattern)
              for (int i = 0; i < S.nq; ++i) acc_.add(L_.im + rg, S.iq + i, B.Dv(i));
            for (int c = 0; c < S.nv; ++c) acc_.add(L_.im + rg, S.iv + c, B.G(c));
            break;
          case Formulation::Index3:
            for (int i = 0; i < S.nq; ++i) acc_.add(L_.il + rg, S.iq + i, B.Cq(i));
            break;
          case Formulation::Index1:  // G v' - gamma + 2 alpha G v + beta^2 C
            for (int c = 0; c < S.nv; ++c) acc_.add(L_.il + rg, S.iv + c, (cj_ + a2) * B.G(c) - B.Dgv(c));
            if (n_.second || b2 != 0.0)  // (first-order without beta: the row has no q entry)
              for (int i = 0; i < S.nq; ++i)
                acc_.add(L_.il + rg, S.iq + i, B.Da(i) - B.Dg(i) + a2 * B.Dv(i) + b2 * B.Cq(i));
            break;
        }
      }
      B.zero();
    }
  }

  const DaeLayout& L_;
  const JointDef& def_;
  double cj_;
  Needs n_;
  Acc& acc_;
  const double* lam_;
  const double* mu_;
  bool work_;        // a motion row with a work row: lambda (G v) there
  double gv_ = 0.0;  // the current row's G v
  Slot S_[2];
  Eigen::Matrix<double, 4, 3> Lt_[2];
  V6 h_mu_[2];  // G_k^T mu
  Prim prim_[kMaxPrims];
  Weights W_[kMaxPrims];
  int np_ = 0;
  Blocks D_[2];  // the current row's (zeroed after each row)
};

template <class J, class Acc>
void joint_rows(const JointDef& def, JointJacobian<Acc>& b) {
  if constexpr (J::kDim == 3) J::rows(def, b);
}

template <class Acc>
void joint_jacobian(const Model& m, const Data& d, const DaeLayout& L, const JointDef& def, const double* y,
                    const double* yp, double cj, const Needs& n, Acc& acc) {
  JointJacobian<Acc> b(m, d, L, def, y, yp, cj, n, acc);
  switch (def.type) {
#define TB_JOINT_JAC(id, T, kw, dim)      \
  case id:                                 \
    joint_rows<joints::T, Acc>(def, b);    \
    break;
    TWINBODY_JOINT_TYPES(TB_JOINT_JAC)
#undef TB_JOINT_JAC
    default:
      break;
  }
  b.finish();
}

// A joint's entries in the first-order index-1 Newton matrix without Baumgarte terms (what
// JointJacobian writes there: DaeLayout::first_order drops d(G a)/dq, d(G^T lambda)/dq and
// d gamma/d(q, v)): G^T in its multipliers' columns, cj G in its rows (a removed row: its column
// alone, add_removed_rows its row), G as the residual's rows have it (eval_joint_G, from the frames)
// instead of the builder's primitives and their position derivatives (~8 x the instructions).
template <class Acc>
void first_order_joint_rows(const Model& m, Data& d, const DaeLayout& L, int j, double cj, Acc& acc) {
  eval_joint_G(m, d, j);
  const JointDef& def = m.joints[j];
  const JointEval& e = d.joints[j];
  for (int k = 0; k < 2; ++k) {
    if (def.body[k] == kGround) continue;
    const int iv = L.iv + m.bodies[def.body[k]].iv;
    const JointBlock& G = e.G[k];
    const int nv = static_cast<int>(G.cols());
    for (int i = 0; i < def.rows; ++i) {
      const int rg = def.row + i;
      for (int c = 0; c < nv; ++c) acc.add(iv + c, L.il + rg, G(i, c));
      if (!L.is_removed(rg))
        for (int c = 0; c < nv; ++c) acc.add(L.il + rg, iv + c, cj * G(i, c));
    }
  }
}

// ---- force elements: Q (6 per body: world force, body-frame moment), power, dissipation ---------

// The residual has -Q, -power, -dissipation: every block below is added with a minus sign.
struct ForceRows {
  int iw, id;  // rows of the drive work and the dissipation (-1: none)
};

// -dQ_k/dq_l of a world force F at attached point p of slot k, F depending on q_l by dF (3 x 7);
// with the moment part's own dependence on e_k when l = k (Q_k = J_p^T F = [F; s x R^T F])
template <class Acc>
void add_point_force(const Slot& Sk, const Prim& p, const Vec3& F, const Slot& Sl, int l, const M37* dF, Acc& acc) {
  M67 dQ = M67::Zero();
  if (dF) dQ.noalias() = p.J.transpose() * (*dF);
  if (p.rigid && l == p.k) dQ.block<3, 4>(3, 3) += sp::skew<double>(p.s) * sp::dR(Sk.e, F, true);
  for (int r = 0; r < Sk.nv; ++r)
    for (int c = 0; c < Sl.nq; ++c) acc.add(Sk.iv + r, Sl.iq + c, -dQ(r, c));
}

template <class Acc>
void spring_jacobian(const Model& m, const Data& d, const DaeLayout& L, const Spring& s, double L0, double t,
                     const double* y, const double* yp, const ForceRows& fr, Acc& acc) {
  const Needs n{true, false, false};
  const Slot S[2] = {make_slot(m, d, L, s.body[0], y, yp), make_slot(m, d, L, s.body[1], y, yp)};
  const Prim p[2] = {make_prim(S[0], 0, true, s.s[0], n), make_prim(S[1], 1, true, s.s[1], n)};
  const Vec3 dx = p[1].x - p[0].x, dd = p[1].xd - p[0].xd;
  const double Ln = dx.norm();
  const Vec3 u = Ln > 0.0 ? Vec3(dx / Ln) : Vec3(Vec3::UnitX());
  const M3 P = Ln > 0.0 ? M3((M3::Identity() - u * u.transpose()) / Ln) : M3(M3::Zero());
  const double Ld = u.dot(dd);
  const SpringTangent tg = spring_tangent(m, s, d.probe.data(), Ln, Ld, L0, t);  // f, df/dL, df/dLd
  const double f = tg.f;
  const Vec3 F = f * u;  // on body 0 (body 1: -F)
  for (int l = 0; l < 2; ++l) {
    if (!S[l].moving()) continue;
    const double sl = l == 1 ? 1.0 : -1.0;
    const M37 Dq = sl * p[l].X;  // d(d)/dq_l
    M37 Ddq = M37::Zero();       // d(d')/dq_l
    if (p[l].rigid) Ddq.rightCols<4>() = sl * p[l].Xde;
    const M36 Ddv = sl * p[l].J;  // d(d')/dv_l
    const R7 dLq = dd.transpose() * P * Dq + u.transpose() * Ddq;
    const R6 dLv = u.transpose() * Ddv;
    const R7 dfq = tg.kt * u.transpose() * Dq + tg.ct * dLq;
    const M37 dFq = u * dfq + f * P * Dq;
    const M36 dFv = tg.ct * u * dLv;
    for (int k = 0; k < 2; ++k) {
      if (!S[k].moving()) continue;
      const double sk = k == 0 ? 1.0 : -1.0;
      const M37 dFk = sk * dFq;
      add_point_force(S[k], p[k], Vec3(sk * F), S[l], l, &dFk, acc);
      const Eigen::Matrix<double, 6, 6> dQv = sk * p[k].J.transpose() * dFv;
      for (int r = 0; r < S[k].nv; ++r)
        for (int c = 0; c < S[l].nv; ++c) acc.add(S[k].iv + r, S[l].iv + c, -dQv(r, c));
    }
    if (fr.id >= 0 && s.law < 0 && s.c != 0.0) {  // D = c Ld^2
      for (int c = 0; c < S[l].nq; ++c) acc.add(fr.id, S[l].iq + c, -2.0 * s.c * Ld * dLq(c));
      for (int c = 0; c < S[l].nv; ++c) acc.add(fr.id, S[l].iv + c, -2.0 * s.c * Ld * dLv(c));
    }
    if (fr.iw >= 0 && s.law >= 0) {  // a law's power P = -f Ld
      const R7 dPq = -dfq * Ld - f * dLq;
      const R6 dPv = -(tg.ct * Ld + f) * dLv;
      for (int c = 0; c < S[l].nq; ++c) acc.add(fr.iw, S[l].iq + c, -dPq(c));
      for (int c = 0; c < S[l].nv; ++c) acc.add(fr.iw, S[l].iv + c, -dPv(c));
    }
  }
}

// a world force F (constant in q, v) at a body point: Q = [F; s x R^T F], power F . p'
template <class Acc>
void point_force_jacobian(const Slot& S, const Vec3& s, const Vec3& F, const ForceRows& fr, Acc& acc) {
  if (!S.moving()) return;
  const Prim p = make_prim(S, 0, true, s, Needs{true, false, false});
  add_point_force(S, p, F, S, 0, nullptr, acc);
  if (fr.iw < 0) return;
  if (p.rigid) {
    const Eigen::RowVector4d dPe = F.transpose() * p.Xde;
    for (int c = 0; c < 4; ++c) acc.add(fr.iw, S.iq + 3 + c, -dPe(c));
  }
  const R6 dPv = F.transpose() * p.J;
  for (int c = 0; c < S.nv; ++c) acc.add(fr.iw, S.iv + c, -dPv(c));
}

// a world torque tau on slot S with sign sg (Q_w += sg R^T tau, power sg tau . R w); dtau: its
// dependence on e of slot Se (3 x 4, or null)
template <class Acc>
void torque_on(const Slot& S, double sg, const Vec3& tau, const Slot& Se, const M34* dtau, const ForceRows& fr,
               Acc& acc) {
  if (!S.rigid) return;
  const sp::Frame<double>& f = *S.f;
  const M34 dQ = sg * sp::dR(S.e, tau, true);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) acc.add(S.iv + 3 + r, S.iq + 3 + c, -dQ(r, c));
  if (dtau && Se.rigid) {
    const M34 dQt = sg * f.R.transpose() * (*dtau);
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c) acc.add(S.iv + 3 + r, Se.iq + 3 + c, -dQt(r, c));
  }
  if (fr.iw < 0) return;
  const Eigen::RowVector4d dPe = sg * tau.transpose() * sp::dR(S.e, f.w);
  for (int c = 0; c < 4; ++c) acc.add(fr.iw, S.iq + 3 + c, -dPe(c));
  const Eigen::RowVector3d dPw = sg * tau.transpose() * f.R;
  for (int c = 0; c < 3; ++c) acc.add(fr.iw, S.iv + 3 + c, -dPw(c));
  if (dtau && Se.rigid) {
    const Eigen::RowVector4d dPt = sg * (f.R * f.w).transpose() * (*dtau);
    for (int c = 0; c < 4; ++c) acc.add(fr.iw, Se.iq + 3 + c, -dPt(c));
  }
}

// force (kind 0) along / torque (kind 1) about u = R0 u0, on body 1 and reacting on body 0
template <class Acc>
void actuator_jacobian(const Model& m, const Data& d, const DaeLayout& L, const Actuator& a, double value,
                       const double* y, const double* yp, const ForceRows& fr, Acc& acc) {
  const JointDef& j = m.joints[a.joint];
  const Slot S[2] = {make_slot(m, d, L, j.body[0], y, yp), make_slot(m, d, L, j.body[1], y, yp)};
  const Vec3 u = S[0].f->R * j.u[0];
  const M34 du = S[0].rigid ? M34(value * sp::dR(S[0].e, j.u[0])) : M34(M34::Zero());  // d(value u)/de0
  if (a.kind == 1) {
    const Vec3 tau = value * u;
    torque_on(S[1], 1.0, tau, S[0], &du, fr, acc);
    torque_on(S[0], -1.0, tau, S[0], &du, fr, acc);
    return;
  }
  const Needs n{true, false, false};
  const Prim p[2] = {make_prim(S[0], 0, true, j.s[0], n), make_prim(S[1], 1, true, j.s[1], n)};
  const Vec3 F = value * u, dd = p[1].xd - p[0].xd;
  for (int l = 0; l < 2; ++l) {
    if (!S[l].moving()) continue;
    M37 dF = M37::Zero();  // dF/dq_l: only through u = R0 u0
    if (l == 0) dF.rightCols<4>() = du;
    for (int k = 0; k < 2; ++k) {
      if (!S[k].moving()) continue;
      const double sk = k == 1 ? 1.0 : -1.0;
      const M37 dFk = sk * dF;
      add_point_force(S[k], p[k], Vec3(sk * F), S[l], l, &dFk, acc);
    }
    if (fr.iw < 0) continue;  // power F . (p1' - p0')
    const double sl = l == 1 ? 1.0 : -1.0;
    R7 dPq = dd.transpose() * dF;
    if (p[l].rigid) dPq.tail<4>() += sl * F.transpose() * p[l].Xde;
    const R6 dPv = sl * F.transpose() * p[l].J;
    for (int c = 0; c < S[l].nq; ++c) acc.add(fr.iw, S[l].iq + c, -dPq(c));
    for (int c = 0; c < S[l].nv; ++c) acc.add(fr.iw, S[l].iv + c, -dPv(c));
  }
}

}  // namespace

template <class Acc>
void dae_jacobian_spatial(const Model& m, Data& d, const DaeLayout& L, double t, const double* y, const double* yp,
                          double cj, Acc& acc) {
  update_frames(m, d, y + L.iq, y + L.iv);
  // bodies: kinematics, inertia, gyroscopic terms, normalization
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
    // ke = e' - 1/2 L(e)^T w + 2 mu_n e
    const Eigen::Matrix4d De = -0.5 * sp::dLT(w);
    for (int i = 0; i < 4; ++i) {
      for (int r = 0; r < 4; ++r) acc.add(rq + 3 + r, rq + 3 + i, De(r, i) + (r == i ? cj + 2.0 * mu_n : 0.0));
      acc.add(rq + 3 + i, L.in + b.inorm, 2.0 * e[i]);
      acc.add(L.in + b.inorm, rq + 3 + i, 2.0 * e[i]);
      for (int c = 0; c < 3; ++c) acc.add(rq + 3 + i, rv + 3 + c, -0.5 * Le(c, i));
    }
    // J w' + w x J w: d/dw = [w]x J - [J w]x
    const Eigen::Matrix3d Dg = sp::skew<double>(w) * b.inertia3 - sp::skew<double>(Vec3(b.inertia3 * w));
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) acc.add(rv + 3 + r, rv + 3 + c, cj * b.inertia3(r, c) + Dg(r, c));
  }

  const Needs n = L.first_order ? Needs{false, false, L.form == Formulation::GGL, false}
                                : Needs{L.form != Formulation::Index3, L.form == Formulation::Index1,
                                        L.form == Formulation::GGL};
  // first-order index-1 without Baumgarte terms: a joint's entries are G^T and cj G alone (a
  // motion's with a work row have more: the builder's)
  const bool g_only = L.first_order && L.form == Formulation::Index1 && L.alpha == 0.0 && L.beta == 0.0;
  by_value(acc, true);
  for (size_t j = 0; j < m.joints.size(); ++j) {
    const bool motion_work = L.iw >= 0 && static_cast<int>(j) >= m.scene_joints();
    if (g_only && !motion_work)
      first_order_joint_rows(m, d, L, static_cast<int>(j), cj, acc);
    else
      joint_jacobian(m, d, L, m.joints[j], y, yp, cj, n, acc);
  }
  by_value(acc, false);

  const ForceRows fr{L.iw, L.id};
  for (const Spring& s : m.springs)
    spring_jacobian(m, d, L, s, free_length(m, s, t), t, y, yp, fr, acc);
  for (const Torque& tq : m.torques) {
    const Vec3 tau = law_value(m, d, tq.law, t) * tq.axis;
    const Slot sb = make_slot(m, d, L, tq.body, y, yp), sr = make_slot(m, d, L, tq.reaction, y, yp);
    torque_on(sb, 1.0, tau, sb, nullptr, fr, acc);
    torque_on(sr, -1.0, tau, sr, nullptr, fr, acc);
  }
  for (const PointForce& pf : m.forces)
    point_force_jacobian(make_slot(m, d, L, pf.body, y, yp), pf.s,
                         Vec3(law_value(m, d, pf.law[0], t), law_value(m, d, pf.law[1], t),
                              law_value(m, d, pf.law[2], t)),
                         fr, acc);
  for (const Actuator& a : m.actuators) {
    by_value(acc, constant_law(m, a.law));
    actuator_jacobian(m, d, L, a, law_value(m, d, a.law, t), y, yp, fr, acc);
  }
  by_value(acc, false);
  if (!m.probes.empty()) add_state_law_jacobian(m, d, L, t, y, acc);  // the laws' dependence on the state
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
