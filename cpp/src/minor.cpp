// The singular-passage monitor's minor sign (minor.hpp).
#include "twinbody/minor.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "twinbody/kernels.hpp"

namespace twinbody {

MinorSign::MinorSign(const Model& m, const std::vector<int>& rows, const std::vector<int>& cols, bool bounded,
                     bool deferring)
    : m_(m),
      d_(m),
      rmap_(m.nc, -1),
      cmap_(m.nv, -1),
      n_(static_cast<int>(rows.size())),
      bounded_(bounded),
      deferring_(bounded && deferring) {
  if (rows.size() != cols.size()) throw std::invalid_argument("MinorSign: as many columns as rows");
  for (int i = 0; i < n_; ++i) {
    if (rows[i] < 0 || rows[i] >= m.nc || cols[i] < 0 || cols[i] >= m.nv)
      throw std::invalid_argument("MinorSign: row or column out of range");
    rmap_[rows[i]] = i;
    cmap_[cols[i]] = i;
  }
  // where each entry of the joints' G blocks goes in the minor (once: values() only gathers)
  for (size_t j = 0; j < m.joints.size(); ++j) {
    const JointDef& def = m.joints[j];
    const size_t before = scatter_.size();
    for (int k = 0; k < 2; ++k) {
      if (def.body[k] == kGround) continue;
      const int iv = m.bodies[def.body[k]].iv;
      const int cols = static_cast<int>(d_.joints[j].G[k].cols());
      for (int r = 0; r < def.rows; ++r) {
        const int i = rmap_[def.row + r];
        if (i < 0) continue;
        for (int c = 0; c < cols; ++c) {
          const int l = cmap_[iv + c];
          if (l >= 0) scatter_.push_back({static_cast<int>(j), k, r, c, i, l});
        }
      }
    }
    if (scatter_.size() > before) {
      joints_.push_back(static_cast<int>(j));
      for (int k = 0; k < 2; ++k)
        if (def.body[k] != kGround) bodies_.push_back(def.body[k]);
    }
  }
  std::sort(bodies_.begin(), bodies_.end());
  bodies_.erase(std::unique(bodies_.begin(), bodies_.end()), bodies_.end());
  // column-major order: the bound's sums run over the entries as a pass over a dense matrix in
  // memory order would (the entries outside the pattern add exact zeros)
  std::sort(scatter_.begin(), scatter_.end(),
            [](const Scatter& a, const Scatter& b) { return a.l != b.l ? a.l < b.l : a.i < b.i; });
  for (size_t k = 0; k < scatter_.size(); ++k)  // the pattern's columns (certifies)
    if (k == 0 || scatter_[k].l != scatter_[k - 1].l) col_start_.push_back(static_cast<int>(k));
  col_start_.push_back(static_cast<int>(scatter_.size()));
  size_t gram = 0;
  for (size_t j = 0; j + 1 < col_start_.size(); ++j) {
    const size_t m = static_cast<size_t>(col_start_[j + 1] - col_start_[j]);
    gram += m * m;
  }
  ref_gram_.resize(gram);
  for (const Scatter& e : scatter_) {  // JointBlock storage is inline and d_.joints never reallocates
    const JointBlock& B = d_.joints[e.joint].G[e.body];
    src_.push_back(B.data() + e.r * B.cols() + e.c);  // row-major
  }
  g_.resize(scatter_.size());
  h_.resize(scatter_.size());
  e_.resize(scatter_.size());
  if (n_ <= kDenseMax) {
    lu_d_.assign(static_cast<size_t>(n_) * n_, 0.0);
    inv_d_.assign(static_cast<size_t>(n_) * n_, 0.0);
    piv_.assign(n_, 0);
    nzc_.assign(n_, 0);
  } else {
    A_.resize(n_, n_);
    trip_.reserve(scatter_.size());
  }
}

void MinorSign::evaluate(const double* q) {
  // the frames of the minor's joints' bodies, then those joints' G blocks
  for (int b : bodies_) update_frame(m_, d_, b, q, nullptr);
  for (int j : joints_) eval_joint_G(m_, d_, j);
}

void MinorSign::gather(std::vector<double>& g) const {
  for (size_t s = 0, ns = src_.size(); s < ns; ++s) g[s] = *src_[s];
}

// The dense minor (n <= kDenseMax): an unblocked LU with partial pivoting in place, row-major,
// whole rows swapped (LAPACK's getrf order: P A = L U, piv_[k] the row swapped with k). For these
// sizes (the squeezer's 20, the panda's 45) Eigen's blocked PartialPivLU and its GEMM and
// triangular-solve kernels cost ~1.8x more with the inverse (the squeezer's monitor: 1,120 -> 630
// instructions an output); the minors are sparse (2-6 entries a row): zero multipliers and the
// pivot row's zeros are skipped (their updates are exact).
std::pair<int, double> MinorSign::factor_dense() {
  const int n = n_;
  double* A = lu_d_.data();
  std::fill(lu_d_.begin(), lu_d_.end(), 0.0);
  for (size_t s = 0; s < scatter_.size(); ++s) A[scatter_[s].i * n + scatter_[s].l] += g_[s];
  int sg = 1;
  double ld = 0.0;
  for (int k = 0; k < n; ++k) {
    int p = k;
    double best = std::abs(A[k * n + k]);
    for (int i = k + 1; i < n; ++i) {
      const double a = std::abs(A[i * n + k]);
      if (a > best) best = a, p = i;
    }
    piv_[k] = p;
    if (p != k) {
      std::swap_ranges(A + k * n, A + (k + 1) * n, A + p * n);
      sg = -sg;
    }
    const double u = A[k * n + k];
    if (u == 0.0 || !std::isfinite(u)) return {0, -HUGE_VAL};
    if (u < 0.0) sg = -sg;
    ld += std::log(std::abs(u));
    const double* Uk = A + k * n;
    int nz = 0;  // row k's nonzeros right of the pivot (a zero's update is exact: skipped)
    for (int j = k + 1; j < n; ++j)
      if (Uk[j] != 0.0) nzc_[nz++] = j;
    for (int i = k + 1; i < n; ++i) {
      double* Ai = A + i * n;
      if (Ai[k] == 0.0) continue;
      const double l = Ai[k] / u;
      Ai[k] = l;
      for (int c = 0; c < nz; ++c) Ai[nzc_[c]] -= l * Uk[nzc_[c]];
    }
  }
  return {sg, ld};
}

// R^-1 from factor_dense()'s factors (inv_d_ row-major): |R^-1|_F. All columns at once, row by
// row (X = P I, then L Y = X, then U X = Y): each row of X is updated by whole rows of X, the
// factors' zeros skipped (the minors are sparse, so are their factors), the rows contiguous. Every
// element gets the same updates in the same order as column-by-column substitutions (forward: j
// increasing; backward: j decreasing, then the division), so the same bits.
double MinorSign::inverse_dense() {
  const int n = n_;
  const double* A = lu_d_.data();
  double* X = inv_d_.data();
  std::fill(inv_d_.begin(), inv_d_.end(), 0.0);
  for (int i = 0; i < n; ++i) X[i * n + i] = 1.0;
  for (int k = 0; k < n; ++k)
    if (piv_[k] != k) std::swap_ranges(X + k * n, X + (k + 1) * n, X + piv_[k] * n);
  for (int i = 1; i < n; ++i) {  // L (unit lower)
    double* Xi = X + i * n;
    for (int j = 0; j < i; ++j) {
      const double l = A[i * n + j];
      if (l == 0.0) continue;
      const double* Xj = X + j * n;
      for (int c = 0; c < n; ++c) Xi[c] -= l * Xj[c];
    }
  }
  for (int i = n - 1; i >= 0; --i) {  // U
    double* Xi = X + i * n;
    for (int j = n - 1; j > i; --j) {
      const double u = A[i * n + j];
      if (u == 0.0) continue;
      const double* Xj = X + j * n;
      for (int c = 0; c < n; ++c) Xi[c] -= u * Xj[c];
    }
    const double d = A[i * n + i];
    for (int c = 0; c < n; ++c) Xi[c] /= d;
  }
  double sq = 0.0;  // (column by column, as the substitutions summed it)
  for (int c = 0; c < n; ++c)
    for (int i = 0; i < n; ++i) sq += X[i * n + c] * X[i * n + c];
  return std::sqrt(sq);
}

std::pair<int, double> MinorSign::factor() {
  if (n_ <= kDenseMax) return factor_dense();
  trip_.clear();
  for (size_t s = 0; s < scatter_.size(); ++s)  // explicit zeros kept: a fixed pattern
    trip_.emplace_back(scatter_[s].i, scatter_[s].l, g_[s]);
  A_.setFromTriplets(trip_.begin(), trip_.end());
  if (!analysed_) {
    lu_.analyzePattern(A_);
    analysed_ = true;
  }
  lu_.factorize(A_);
  if (lu_.info() != Eigen::Success) return {0, -HUGE_VAL};
  return {static_cast<int>(lu_.signDeterminant()), lu_.logAbsDeterminant()};
}

std::pair<int, double> MinorSign::eval(const double* q) {
  if (n_ == 0) return {1, 0.0};
  evaluate(q);
  gather(g_);
  return factor();
}

void MinorSign::restart(double t, const double* q) {
  nhist_ = 0;
  head_ = 0;
  have_ref_ = have_skipped_ = certified_last_ = false;
  deferred_.clear();
  wait_ = 0;
  backoff_ = 1;
  push(t, q, HUGE_VAL);
  // a sparse minor's inverse (the bound's |R^-1|_F and R^-T) costs about fifteen exact evaluations
  // (the four-bar chain's 242 rows: 10 M instructions against 0.65 M): after a (re)start the next
  // output is evaluated exactly before one is bought, so that a run of two outputs never pays it
  if (n_ > kDenseMax) wait_ = 1;
}

int MinorSign::keep(double t, const double* q, std::pair<int, double> sl, double depth) {
  ++exact_;
  Entry& e = hist_[(head_ + nhist_) % 3];  // the next free slot, or the oldest when full
  if (nhist_ == 3) head_ = (head_ + 1) % 3;
  else ++nhist_;
  e.t = t;
  e.q.assign(q, q + m_.nq);  // capacity kept after the first outputs: no allocation
  e.sign = sl.first;
  e.logdet = sl.second;
  if (nhist_ < 2) return 0;
  const Entry& last = hist_[(head_ + nhist_ - 1) % 3];
  const Entry& prev = hist_[(head_ + nhist_ - 2) % 3];
  if (last.sign != prev.sign) return 1;
  if (nhist_ < 3) return 0;
  const Entry& first = hist_[head_];
  const double a = first.logdet, b = prev.logdet, c = last.logdet;
  return b < a && b <= c && std::max(a, c) - b > depth ? 2 : 0;
}

bool MinorSign::certifies(double depth) const {
  const double* const* g = src_.data();
  const double *r = ref_.data(), *w = ref_inv_t_.data();
  double* ev = e_.data();
  double e2 = 0.0, tr = 0.0;  // |E|_F^2, <R^-T, E> = tr(R^-1 E), E = G - R (zero off the pattern)
  for (size_t k = 0, nn = src_.size(); k < nn; ++k) {
    const double e = *g[k] - r[k];
    ev[k] = e;
    e2 += e * e;
    tr += w[k] * e;
  }
  const double lim = std::min(0.25, depth / 4 - std::abs(tr));  // rho^2 within both conditions
  if (!(lim >= 0.0)) return false;
  if (ref_inv_norm_ * ref_inv_norm_ * e2 <= lim) return true;  // rho = |R^-1|_F |E|_F
  // Else rho = |X|_F itself (X = R^-1 E; |X|_F <= |R^-1|_F |E|_F, often by far: the squeezer's
  // references renewed ~3x less often): |X|_F^2 = sum over the pattern's columns l of e_l^T W_l e_l,
  // e_l the column's entries of E and W_l the Gram matrix of the columns of R^-1 at their rows
  // (ref_gram_, once a reference), nonnegative each
  double x2 = 0.0;
  const double* W = ref_gram_.data();
  for (size_t j = 0, nl = col_start_.size() - 1; j < nl; ++j) {
    const int k0 = col_start_[j], m = col_start_[j + 1] - k0;
    const double* e = ev + k0;
    bool zero = true;  // (constant entries, as a revolute joint's x and y columns: E is zero there)
    for (int p = 0; p < m && zero; ++p) zero = e[p] == 0.0;
    if (zero) {
      W += m * m;
      continue;
    }
    for (int p = 0; p < m; ++p, W += m) {  // (W_l symmetric: its upper triangle twice)
      double t = 0.5 * W[p] * e[p];
      for (int q = p + 1; q < m; ++q) t += W[q] * e[q];
      x2 += 2.0 * e[p] * t;
    }
    if (x2 > lim) return false;
  }
  return true;
}

void MinorSign::skip(double t, const double* q) {
  ++certified_;
  skipped_t_ = t;
  skipped_q_.assign(q, q + m_.nq);
  have_skipped_ = true;
}

int MinorSign::push(double t, const double* q, double depth, bool defer) {
  if (defer && deferring_ && certified_last_) {  // tested with the next output that may not be deferred
    deferred_.push_back({t, q});  // capacity kept: no allocation after the first steps
    return 0;
  }
  while (!deferred_.empty()) {
    // The deferred outputs lie between the last certified output and this one, inside one IDA
    // step, and the state is the one that certified the last (no other test ran since): this one
    // certified against the same reference, they are skipped.
    evaluate(q);
    if (certifies(depth)) {
      deferred_out_ += static_cast<long>(deferred_.size());
      deferred_.clear();
      skip(t, q);
      return 0;
    }
    // Else the last of them that the bound certifies (bisection: lo certified or -1, the last
    // certified output; hi fails or is this one) is the last certified output, the ones before it
    // skipped; the next one is pushed as without deferral, then the rest of the step again.
    replay_.swap(deferred_);
    const int m = static_cast<int>(replay_.size());
    int lo = -1, hi = m;
    while (hi - lo > 1) {
      const int mid = lo + (hi - lo) / 2;
      evaluate(replay_[mid].q);
      (certifies(depth) ? lo : hi) = mid;
    }
    if (lo >= 0) {
      deferred_out_ += lo;
      skip(replay_[lo].t, replay_[lo].q);
    }
    int code = 0;
    for (int i = hi; i < m && !code; ++i)  // deferred again after a certified one (deferred_ is empty)
      code = i == hi ? push_one(replay_[i].t, replay_[i].q, depth) : push(replay_[i].t, replay_[i].q, depth, true);
    replay_.clear();
    if (code) {  // a candidate at that output: the caller confirms it there
      deferred_.clear();
      certified_last_ = false;
      return code;
    }
  }
  return push_one(t, q, depth);
}

int MinorSign::flush(double depth) {
  if (deferred_.empty()) return 0;
  const Deferred last = deferred_.back();
  deferred_.pop_back();
  return push(last.t, last.q, depth, false);
}

int MinorSign::push_one(double t, const double* q, double depth) {
  certified_last_ = false;
  if (n_ == 0 || !bounded_) return keep(t, q, eval(q), depth);
  evaluate(q);
  // the last two kept outputs far apart (a dip may be forming): evaluate exactly, as without the bound
  const bool steep = nhist_ >= 2 && std::abs(hist_[(head_ + nhist_ - 1) % 3].logdet -
                                             hist_[(head_ + nhist_ - 2) % 3].logdet) > depth / 2;
  if (have_ref_ && !steep && wait_ == 0 && std::isfinite(depth)) {
    if (!have_inv_) {
      // R^-1 from the factors of R (lu_d_ / lu_ still hold them): its norm, and R^-T at the pattern
      ref_inv_t_.resize(scatter_.size());
      const size_t n = static_cast<size_t>(n_);
      const double* Rc;  // R^-1 column-major: R^-1(c, i) = Rc[i * n + c]
      if (n_ <= kDenseMax) {
        ref_inv_norm_ = inverse_dense();
        for (size_t i = 0; i < n; ++i)  // (inverse_dense's row-major R^-1, transposed in place)
          for (size_t c = i + 1; c < n; ++c) std::swap(inv_d_[i * n + c], inv_d_[c * n + i]);
        Rc = inv_d_.data();
      } else {
        inv_ = lu_.solve(Eigen::MatrixXd::Identity(n_, n_));
        ref_inv_norm_ = inv_.norm();
        Rc = inv_.data();
      }
      for (size_t s = 0; s < scatter_.size(); ++s)  // R^-T(i, l) = R^-1(l, i)
        ref_inv_t_[s] = Rc[static_cast<size_t>(scatter_[s].i) * n + scatter_[s].l];
      double* W = ref_gram_.data();  // each pattern column's Gram matrix of R^-1's columns at its rows
      for (size_t j = 0; j + 1 < col_start_.size(); ++j) {
        const int k0 = col_start_[j], m = col_start_[j + 1] - k0;
        for (int p = 0; p < m; ++p)
          for (int q = p; q < m; ++q) {
            const double *a = Rc + scatter_[k0 + p].i * n, *b = Rc + scatter_[k0 + q].i * n;
            double dot = 0.0;
            for (size_t c = 0; c < n; ++c) dot += a[c] * b[c];
            W[p * m + q] = W[q * m + p] = dot;
          }
        W += m * m;
      }
      have_inv_ = std::isfinite(ref_inv_norm_);
    }
    if (have_inv_) {
      if (certifies(depth)) {
        skip(t, q);
        backoff_ = 1;
        certified_last_ = true;
        return 0;
      }
      backoff_ = std::min(2 * backoff_, 16);  // motion too fast for the bound: try again later
      wait_ = backoff_;
    }
  } else if (wait_ > 0) {
    --wait_;
  }
  gather(g_);
  if (have_skipped_) {  // the last certified output first, then this one
    have_skipped_ = false;
    h_.swap(g_);
    evaluate(skipped_q_.data());
    gather(g_);
    const int code = keep(skipped_t_, skipped_q_.data(), factor(), depth);
    h_.swap(g_);
    if (code) {
      have_ref_ = false;  // the caller re-chooses or restarts
      return code;
    }
  }
  const std::pair<int, double> sl = factor();
  const int code = keep(t, q, sl, depth);
  ref_ = g_;  // lu_d_ / lu_ hold its factors
  have_ref_ = sl.first != 0;  // no inverse from a failed factorization: the next output is evaluated exactly
  have_inv_ = false;
  return code;
}

std::vector<const MinorSign::Entry*> MinorSign::history() const {
  std::vector<const Entry*> out;
  for (int i = 0; i < nhist_; ++i) out.push_back(&hist_[(head_ + i) % 3]);
  return out;
}

}  // namespace twinbody
