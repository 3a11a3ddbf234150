// Eigen-based SUNLinearSolvers (linsol_eigen.hpp).
#include "twinbody/linsol_eigen.hpp"

#include <Eigen/Dense>
#include <Eigen/OrderingMethods>
#include <Eigen/SparseCore>
#include <algorithm>
#include <cmath>
#include <list>
#include <memory>
#include <mutex>
#include <stdexcept>

namespace twinbody {

namespace {

using sun::N_Vector;
using sun::SUNLinearSolver;
using sun::SUNMatrix;

// A left-looking sparse LU with threshold partial pivoting (Gilbert-Peierls, as CSparse's cs_lu)
// for a fixed pattern: the first factorization orders the columns (COLAMD), finds the pivots and
// the patterns of L and U; every later one refactorizes with the same pivots and patterns, a pure
// numeric pass (as KLU's refactor), and falls back to a full factorization when a pivot gets
// smaller than kRefactorTol x the largest candidate of its column. Solves cost 2 (|L| + |U|).
class RefactorLU {
 public:
  static constexpr double kRefactorTol = 1e-2;

  void analyse(int n, const int* Ap, const int* Ai) {
    n_ = n;
    Ap_.assign(Ap, Ap + n + 1);
    Ai_.assign(Ai, Ai + Ap[n]);
    Eigen::SparseMatrix<double> A(n, n);
    A.resizeNonZeros(Ap[n]);
    std::copy(Ap, Ap + n + 1, A.outerIndexPtr());
    std::copy(Ai, Ai + Ap[n], A.innerIndexPtr());
    std::fill(A.valuePtr(), A.valuePtr() + Ap[n], 1.0);
    // COLAMD, and no diagonal preference in the pivot choice: the least fill measured (squeezer
    // test set, 83 unknowns: |A| 872, |L + U| ~1710; AMD on A + A^T: ~5400; a diagonal preference
    // of 1e-3 keeps the fill but makes most refactorizations fail their pivot test)
    Eigen::COLAMDOrdering<int> ordering;
    Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, int> perm;
    ordering(A, perm);  // perm.indices()[column] = its position
    q_.assign(n, 0);
    for (int c = 0; c < n; ++c) q_[perm.indices()[c]] = c;
    x_.assign(n, 0.0);
    y_.assign(n, 0.0);
    pinv_.assign(n, -1);
    out_.assign(n, 0);
    stack_.assign(n, 0);
    pstack_.assign(n, 0);
    mark_.assign(n, 0);
    factored_ = false;
  }

  void forget() { factored_ = false; }

  // Newton matrix values in the pattern's order; false: numerically singular
  bool setup(const double* Ax) {
    if (factored_ && refactor(Ax)) return true;
    return factored_ = factor(Ax);
  }

  void solve(const double* b, double* x) {
    double* y = y_.data();
    for (int i = 0; i < n_; ++i) y[pinv_[i]] = b[i];
    for (int j = 0; j < n_; ++j) {
      const double yj = y[j];
      if (yj != 0.0)
        for (int p = Lp_[j] + 1; p < Lp_[j + 1]; ++p) y[Li_[p]] -= Lx_[p] * yj;
    }
    for (int j = n_ - 1; j >= 0; --j) {
      y[j] /= Ux_[Up_[j + 1] - 1];
      const double yj = y[j];
      if (yj != 0.0)
        for (int p = Up_[j]; p < Up_[j + 1] - 1; ++p) y[Ui_[p]] -= Ux_[p] * yj;
    }
    for (int k = 0; k < n_; ++k) x[q_[k]] = y[k];
  }

 private:
  // rows reachable from column col of A through the columns of L found so far, in topological
  // order: out_[top..n-1] (depth-first search, as cs_reach / cs_dfs)
  int reach(int col) {
    ++stamp_;
    int top = n_;
    for (int p = Ap_[col]; p < Ap_[col + 1]; ++p) {
      int j = Ai_[p];
      if (mark_[j] == stamp_) continue;
      int head = 0;
      stack_[0] = j;
      while (head >= 0) {
        j = stack_[head];
        const int J = pinv_[j];
        if (mark_[j] != stamp_) {
          mark_[j] = stamp_;
          pstack_[head] = J < 0 ? 0 : Lp_[J];
        }
        bool done = true;
        const int p2 = J < 0 ? 0 : Lp_[J + 1];
        for (int pp = pstack_[head]; pp < p2; ++pp) {
          const int i = Li_[pp];
          if (mark_[i] == stamp_) continue;
          pstack_[head] = pp;
          stack_[++head] = i;
          done = false;
          break;
        }
        if (done) {
          --head;
          out_[--top] = j;
        }
      }
    }
    return top;
  }

  bool factor(const double* Ax) {
    std::fill(pinv_.begin(), pinv_.end(), -1);
    Lp_.assign(n_ + 1, 0);
    Up_.assign(n_ + 1, 0);
    Li_.clear();
    Lx_.clear();
    Ui_.clear();
    Ux_.clear();
    double* x = x_.data();
    for (int k = 0; k < n_; ++k) {
      const int col = q_[k];
      const int top = reach(col);  // L's rows are still original row numbers here
      for (int p = Ap_[col]; p < Ap_[col + 1]; ++p) x[Ai_[p]] = Ax[p];
      for (int px = top; px < n_; ++px) {
        const int j = out_[px];
        const int J = pinv_[j];
        if (J < 0) continue;
        const double xj = x[j];
        for (int p = Lp_[J] + 1; p < Lp_[J + 1]; ++p) x[Li_[p]] -= Lx_[p] * xj;
      }
      int ipiv = -1;
      double amax = -1.0;
      for (int px = top; px < n_; ++px) {
        const int i = out_[px];
        if (pinv_[i] < 0) {
          if (std::abs(x[i]) > amax) {
            amax = std::abs(x[i]);
            ipiv = i;
          }
        } else {
          Ui_.push_back(pinv_[i]);
          Ux_.push_back(x[i]);
        }
      }
      if (ipiv < 0 || !(amax > 0.0) || !std::isfinite(amax)) {
        for (int px = top; px < n_; ++px) x[out_[px]] = 0.0;
        return false;
      }
      const double pivot = x[ipiv];
      Ui_.push_back(k);
      Ux_.push_back(pivot);
      Up_[k + 1] = static_cast<int>(Ui_.size());
      pinv_[ipiv] = k;
      Li_.push_back(ipiv);
      Lx_.push_back(1.0);
      for (int px = top; px < n_; ++px) {
        const int i = out_[px];
        if (pinv_[i] < 0) {
          Li_.push_back(i);
          Lx_.push_back(x[i] / pivot);
        }
        x[i] = 0.0;
      }
      Lp_[k + 1] = static_cast<int>(Li_.size());
    }
    for (int& i : Li_) i = pinv_[i];  // rows to pivot positions
    return true;
  }

  // the same pivots and patterns: one numeric pass in pivot-position space
  bool refactor(const double* Ax) {
    double* x = x_.data();
    for (int k = 0; k < n_; ++k) {
      const int col = q_[k];
      for (int p = Ap_[col]; p < Ap_[col + 1]; ++p) x[pinv_[Ai_[p]]] = Ax[p];
      const int u1 = Up_[k + 1] - 1;
      for (int p = Up_[k]; p < u1; ++p) {  // topological order
        const int J = Ui_[p];
        const double xj = x[J];
        Ux_[p] = xj;
        x[J] = 0.0;
        if (xj != 0.0)
          for (int pl = Lp_[J] + 1; pl < Lp_[J + 1]; ++pl) x[Li_[pl]] -= Lx_[pl] * xj;
      }
      const double pivot = x[k];
      x[k] = 0.0;
      double amax = 0.0;
      for (int pl = Lp_[k] + 1; pl < Lp_[k + 1]; ++pl) amax = std::max(amax, std::abs(x[Li_[pl]]));
      if (!(std::abs(pivot) > 0.0) || !std::isfinite(pivot) || !std::isfinite(amax) ||
          std::abs(pivot) < kRefactorTol * amax) {
        std::fill(x_.begin(), x_.end(), 0.0);
        return false;
      }
      Ux_[u1] = pivot;
      for (int pl = Lp_[k] + 1; pl < Lp_[k + 1]; ++pl) {
        Lx_[pl] = x[Li_[pl]] / pivot;
        x[Li_[pl]] = 0.0;
      }
    }
    return true;
  }

  int n_ = 0;
  std::vector<int> Ap_, Ai_, q_, pinv_;
  std::vector<int> Lp_, Li_, Up_, Ui_;
  std::vector<double> Lx_, Ux_, x_, y_;
  std::vector<int> out_, stack_, pstack_, mark_;
  int stamp_ = 0;
  bool factored_ = false;
};


// In-place LU with partial pivoting (row interchanges as LAPACK's dgetrf) of the column-major
// n x n matrix a, and its solve: plain loops, for the small matrices of BlockSchur (Eigen's
// PartialPivLU costs ~2x the instructions at these sizes: blocked code, its norm for rcond).
// false: a zero or non-finite pivot.
// y -= f x over len entries (x, y distinct: vectorized without run-time overlap checks)
inline void axpy_sub(int len, double f, const double* __restrict x, double* __restrict y) {
  for (int i = 0; i < len; ++i) y[i] -= x[i] * f;
}

// y0 -= f0 x and y1 -= f1 x in one pass (x loaded once; each entry's operation that of axpy_sub)
inline void axpy_sub_cols(int len, const double* __restrict x, double f0, double* __restrict y0, double f1,
                          double* __restrict y1) {
  for (int i = 0; i < len; ++i) {
    y0[i] -= x[i] * f0;
    y1[i] -= x[i] * f1;
  }
}

bool lu_factor(double* a, int n, int* piv) {
  for (int k = 0; k < n; ++k) {
    double* ck = a + static_cast<long>(k) * n;
    int p = k;
    double amax = std::abs(ck[k]);
    for (int i = k + 1; i < n; ++i)
      if (std::abs(ck[i]) > amax) amax = std::abs(ck[i]), p = i;
    piv[k] = p;
    if (!(amax > 0.0) || !std::isfinite(amax)) return false;
    if (p != k)
      for (int j = 0; j < n; ++j) std::swap(a[static_cast<long>(j) * n + k], a[static_cast<long>(j) * n + p]);
    const double inv = 1.0 / ck[k];
    for (int i = k + 1; i < n; ++i) ck[i] *= inv;
    const int len = n - k - 1;
    const double* x = ck + k + 1;
    int j = k + 1;
    for (; j + 1 < n; j += 2) {  // two columns a pass where both multipliers are nonzero (the same bits)
      double* y0 = a + static_cast<long>(j) * n;
      double* y1 = y0 + n;
      const double f0 = y0[k], f1 = y1[k];
      if (f0 != 0.0 && f1 != 0.0)
        axpy_sub_cols(len, x, f0, y0 + k + 1, f1, y1 + k + 1);
      else if (f0 != 0.0)
        axpy_sub(len, f0, x, y0 + k + 1);
      else if (f1 != 0.0)
        axpy_sub(len, f1, x, y1 + k + 1);
    }
    if (j < n) {
      double* cj = a + static_cast<long>(j) * n;
      const double f = cj[k];
      if (f != 0.0) axpy_sub(len, f, x, cj + k + 1);
    }
  }
  return true;
}

// y -= f0 x0, then y -= f1 x1, entry by entry in one pass (each entry's operations and their order
// those of two axpy_sub calls: the same bits, y loaded and stored once)
inline void axpy2_sub(int len, double f0, const double* __restrict x0, double f1, const double* __restrict x1,
                      double* __restrict y) {
  for (int i = 0; i < len; ++i) {
    double v = y[i] - x0[i] * f0;
    y[i] = v - x1[i] * f1;
  }
}

void lu_solve(const double* __restrict a, int n, const int* __restrict piv, double* __restrict b) {
  if (n == 1) {
    b[0] /= a[0];
    return;
  }
  for (int k = 0; k < n; ++k)
    if (piv[k] != k) std::swap(b[k], b[piv[k]]);
  // forward (unit lower), the columns k and k + 1 of L in one pass where both multipliers are nonzero
  int k = 0;
  for (; k + 1 < n; k += 2) {
    const double* c0 = a + static_cast<long>(k) * n;
    const double* c1 = c0 + n;
    const double b0 = b[k];
    if (b0 != 0.0) b[k + 1] -= c0[k + 1] * b0;
    const double b1 = b[k + 1];
    const int len = n - k - 2;
    if (b0 != 0.0 && b1 != 0.0)
      axpy2_sub(len, b0, c0 + k + 2, b1, c1 + k + 2, b + k + 2);
    else if (b0 != 0.0)
      axpy_sub(len, b0, c0 + k + 2, b + k + 2);
    else if (b1 != 0.0)
      axpy_sub(len, b1, c1 + k + 2, b + k + 2);
  }
  // (k = n - 1 here for odd n: its column of L is empty)
  // backward (upper), the columns k and k - 1 of U in one pass likewise
  k = n - 1;
  for (; k >= 1; k -= 2) {
    const double* c0 = a + static_cast<long>(k) * n;
    const double* c1 = c0 - n;
    b[k] /= c0[k];
    const double b0 = b[k];
    if (b0 != 0.0) b[k - 1] -= c0[k - 1] * b0;
    b[k - 1] /= c1[k - 1];
    const double b1 = b[k - 1];
    const int len = k - 1;
    if (b0 != 0.0 && b1 != 0.0)
      axpy2_sub(len, b0, c0, b1, c1, b);
    else if (b0 != 0.0)
      axpy_sub(len, b0, c0, b);
    else if (b1 != 0.0)
      axpy_sub(len, b1, c1, b);
  }
  if (k == 0) b[0] /= a[0];
}

// The dense Newton matrix of the index-1 and index-3 forms, reduced: their kinematic unknowns
// (the coordinates q with their kinematic rows q' - N(q) v = 0, each body's quaternion-norm
// multiplier with its row e.e - 1 = 0) couple only inside their own body, so J = [A B; C D] over
// (eliminated E, rest R) has a block-diagonal A (the blocks are the connected components of the
// pattern inside E: per spatial body three 1 x 1 for the position and a 5 x 5 for the quaternion
// and its norm multiplier; planar bodies 1 x 1). The solve is the exact block elimination
//   S = D - C A^-1 B (size |R|: the robot's index-1 system, 56 unknowns, becomes 32),
//   x_R = S^-1 (b_R - C A^-1 b_E),  x_E = A^-1 b_E - (A^-1 B) x_R,
// with a partial-pivoting LU of each block and of S. B's columns per block are those its pattern
// touches (a body's own velocities).
class BlockSchur {
 public:
  // S is factorized by the sparse RefactorLU when its pattern fills at most this fraction of
  // |R|^2 (the squeezer test set, index-1: 157 of 42^2 = 9 %, the slider-crank 15 %; the robot
  // 31 %), else by the dense LU (benchmarks/peers.md, "The reduced dense solve"; the fractions
  // since the joints' constant zeros left the pattern, accum.hpp)
  static constexpr double kSparseFill = 0.25;

  // E: the unknowns to eliminate (rows = columns); the pattern: CSC of every J
  void analyse(int n, const std::vector<int>& E, const int* Ap, const int* Ai) {
    n_ = n;
    const int ne = static_cast<int>(E.size());
    std::vector<int> pos(n, -1);  // position in E
    for (int k = 0; k < ne; ++k) pos[E[k]] = k;
    std::vector<int> parent(ne);
    for (int k = 0; k < ne; ++k) parent[k] = k;
    auto find = [&](int k) {
      while (parent[k] != k) k = parent[k] = parent[parent[k]];
      return k;
    };
    for (int c = 0; c < n; ++c)
      for (int p = Ap[c]; p < Ap[c + 1]; ++p)
        if (pos[c] >= 0 && pos[Ai[p]] >= 0) parent[find(pos[c])] = find(pos[Ai[p]]);
    std::vector<int> root_block(ne, -1);
    blocks_.clear();
    for (int k = 0; k < ne; ++k) {
      const int r = find(k);
      if (root_block[r] < 0) root_block[r] = static_cast<int>(blocks_.size()), blocks_.emplace_back();
      blocks_[root_block[r]].idx.push_back(E[k]);
    }
    std::vector<int> in_block(n, -1);
    for (int b = 0; b < static_cast<int>(blocks_.size()); ++b)
      for (int i : blocks_[b].idx) in_block[i] = b;
    R_.clear();
    std::vector<int> rpos(n, -1);
    for (int i = 0; i < n; ++i)
      if (in_block[i] < 0) rpos[i] = static_cast<int>(R_.size()), R_.push_back(i);
    const int r = static_cast<int>(R_.size());
    runs_ = runs_of(R_);  // (the velocities, the multipliers, ...)
    const size_t nb = blocks_.size();
    // B's columns (R columns a block's rows touch) and C's rows (R rows that touch a block's columns)
    std::vector<std::vector<unsigned char>> bcols(nb, std::vector<unsigned char>(r, 0)), crows = bcols;
    std::vector<unsigned char> inS(static_cast<size_t>(r) * r, 0);
    for (int c = 0; c < n; ++c)
      for (int p = Ap[c]; p < Ap[c + 1]; ++p) {
        const int i = Ai[p];
        if (rpos[c] >= 0 && in_block[i] >= 0) bcols[in_block[i]][rpos[c]] = 1;
        if (in_block[c] >= 0 && rpos[i] >= 0) crows[in_block[c]][rpos[i]] = 1;
        if (rpos[c] >= 0 && rpos[i] >= 0) inS[static_cast<size_t>(rpos[c]) * r + rpos[i]] = 1;
      }
    for (size_t b = 0; b < nb; ++b) {
      Block& B = blocks_[b];
      for (int j = 0; j < r; ++j) {
        if (bcols[b][j]) B.cols.push_back(j);
        if (crows[b][j]) B.crow.push_back(j);
      }
      for (int j : B.cols)
        for (int i : B.crow) inS[static_cast<size_t>(j) * r + i] = 1;
      B.cruns = runs_of(B.crow);  // the rows of C that can be nonzero (dense S: C's other rows are zeros)
    }
    long nnz = 0;
    for (unsigned char v : inS) nnz += v;
    sparse_ = nnz <= kSparseFill * r * r;
    for (Block& B : blocks_) {
      const int m = static_cast<int>(B.idx.size()), nc = static_cast<int>(B.cols.size());
      const int cr = sparse_ ? static_cast<int>(B.crow.size()) : r;  // dense: C holds every R row
      B.A.assign(static_cast<size_t>(m) * m, 0.0);
      B.piv.assign(m, 0);
      B.W.assign(static_cast<size_t>(m) * nc, 0.0);
      B.C.assign(static_cast<size_t>(cr) * m, 0.0);
      B.y.assign(m, 0.0);
    }
    xR_.assign(r, 0.0);
    if (!sparse_) {
      S_.assign(static_cast<size_t>(r) * r, 0.0);
      spiv_.assign(r, 0);
      return;
    }
    // S in CSC (rows sorted) and where each of its contributions goes
    std::vector<int> Sp(r + 1, 0), Si, spos(static_cast<size_t>(r) * r, -1);
    for (int j = 0; j < r; ++j) {
      for (int i = 0; i < r; ++i)
        if (inS[static_cast<size_t>(j) * r + i]) spos[static_cast<size_t>(j) * r + i] = static_cast<int>(Si.size()), Si.push_back(i);
      Sp[j + 1] = static_cast<int>(Si.size());
    }
    dpos_.clear();
    for (int c = 0; c < n; ++c)
      for (int p = Ap[c]; p < Ap[c + 1]; ++p)
        if (rpos[c] >= 0 && rpos[Ai[p]] >= 0)
          dpos_.push_back({static_cast<long>(c) * n + Ai[p], spos[static_cast<size_t>(rpos[c]) * r + rpos[Ai[p]]]});
    for (Block& B : blocks_) {
      B.kpos.clear();
      for (int j : B.cols)
        for (int i : B.crow) B.kpos.push_back(spos[static_cast<size_t>(j) * r + i]);
    }
    Sx_.assign(Si.size(), 0.0);
    xS_.assign(r, 0.0);
    slu_.analyse(r, Sp.data(), Si.data());
  }
  int reduced_size() const { return static_cast<int>(R_.size()); }
  void forget() { slu_.forget(); }
  bool sparse() const { return sparse_; }

  // J column-major n x n; false: a block or S is numerically singular
  bool setup(const double* J) {
    const long n = n_;
    const int r = static_cast<int>(R_.size());
    double* S = sparse_ ? Sx_.data() : S_.data();
    if (sparse_) {
      std::fill(Sx_.begin(), Sx_.end(), 0.0);
      for (const auto& d : dpos_) S[d.s] = J[d.j];
    } else {
      for (int j = 0; j < r; ++j) {
        gather_R(J + R_[j] * n, S + static_cast<long>(j) * r);
      }
    }
    for (Block& B : blocks_) {
      const int m = static_cast<int>(B.idx.size()), nc = static_cast<int>(B.cols.size());
      const int cr = sparse_ ? static_cast<int>(B.crow.size()) : r;
      for (int j = 0; j < m; ++j) {
        const double* Jc = J + B.idx[j] * n;
        for (int i = 0; i < m; ++i) B.A[j * m + i] = Jc[B.idx[i]];
        double* Cj = B.C.data() + static_cast<long>(j) * cr;
        if (sparse_)
          for (int i = 0; i < cr; ++i) Cj[i] = Jc[R_[B.crow[i]]];
        else
          gather_R(Jc, Cj);
      }
      if (!lu_factor(B.A.data(), m, B.piv.data())) return false;
      for (int j = 0; j < nc; ++j) {  // W = A^-1 B, then S -= C W column by column
        double* w = B.W.data() + static_cast<long>(j) * m;
        const double* Jc = J + R_[B.cols[j]] * n;
        for (int i = 0; i < m; ++i) w[i] = Jc[B.idx[i]];
        lu_solve(B.A.data(), m, B.piv.data(), w);
        if (sparse_) {
          const int* kp = B.kpos.data() + static_cast<long>(j) * cr;
          for (int i = 0; i < cr; ++i) {
            double acc = 0.0;
            for (int l = 0; l < m; ++l) acc += B.C[static_cast<long>(l) * cr + i] * w[l];
            S[kp[i]] -= acc;
          }
        } else {
          double* Sc = S + static_cast<long>(B.cols[j]) * r;
          for (int l = 0; l < m; ++l)
            if (w[l] != 0.0) C_sub(B, l, w[l], Sc);
        }
      }
    }
    return sparse_ ? slu_.setup(S) : lu_factor(S, r, spiv_.data());
  }

  void solve(const double* b, double* x) {
    const int r = static_cast<int>(R_.size());
    double* xR = xR_.data();
    gather_R(b, xR);
    for (Block& B : blocks_) {
      const int m = static_cast<int>(B.idx.size());
      for (int i = 0; i < m; ++i) B.y[i] = b[B.idx[i]];
      lu_solve(B.A.data(), m, B.piv.data(), B.y.data());
      if (sparse_) {
        const int cr = static_cast<int>(B.crow.size());
        for (int l = 0; l < m; ++l) {
          const double f = B.y[l];
          if (f == 0.0) continue;
          const double* Cl = B.C.data() + static_cast<long>(l) * cr;
          for (int i = 0; i < cr; ++i) xR[B.crow[i]] -= Cl[i] * f;
        }
      } else {
        for (int l = 0; l < m; ++l)
          if (B.y[l] != 0.0) C_sub(B, l, B.y[l], xR);
      }
    }
    if (sparse_) {
      slu_.solve(xR, xS_.data());
      xR = xS_.data();
    } else {
      lu_solve(S_.data(), r, spiv_.data(), xR);
    }
    for (const Run& u : runs_)
      for (int t = 0; t < u.len; ++t) x[u.src + t] = xR[u.dst + t];
    for (Block& B : blocks_) {
      const int m = static_cast<int>(B.idx.size()), nc = static_cast<int>(B.cols.size());
      for (int j = 0; j < nc; ++j)
        if (xR[B.cols[j]] != 0.0) axpy_sub(m, xR[B.cols[j]], B.W.data() + static_cast<long>(j) * m, B.y.data());
      for (int i = 0; i < m; ++i) x[B.idx[i]] = B.y[i];
    }
  }

 private:
  struct Run {  // idx[dst + t] = src + t, t < len (runs_of)
    int src, dst, len;
  };
  // the sorted indices idx as runs of consecutive values
  static std::vector<Run> runs_of(const std::vector<int>& idx) {
    std::vector<Run> out;
    for (int i = 0; i < static_cast<int>(idx.size()); ++i) {
      if (i > 0 && idx[i] == idx[i - 1] + 1)
        ++out.back().len;
      else
        out.push_back({idx[i], i, 1});
    }
    return out;
  }
  // out[i] = v[R_[i]], run by run (a copy: the same values)
  void gather_R(const double* __restrict v, double* __restrict out) const {
    for (const Run& u : runs_)
      for (int t = 0; t < u.len; ++t) out[u.dst + t] = v[u.src + t];
  }
  struct Block {
    std::vector<int> idx;   // its unknowns (= its rows)
    std::vector<int> cols;  // positions in R of the columns its rows touch
    std::vector<int> crow;  // positions in R of the rows that touch its columns
    std::vector<Run> cruns;  // crow as runs (src: positions in R)
    std::vector<int> piv, kpos;  // kpos (sparse S): where C W's entry (crow i, cols j) goes in Sx
    // column-major: A m x m (its LU), W = A^-1 B m x |cols|, C (|crow| sparse, |R| dense) x m
    std::vector<double> A, W, C, y;
  };
  // y -= f C(:, l) of a block's dense C over the rows that can be nonzero (the others are zeros, whose
  // products change no value)
  void C_sub(const Block& B, int l, double f, double* y) const {
    const double* Cl = B.C.data() + static_cast<long>(l) * static_cast<long>(R_.size());
    for (const Run& u : B.cruns) axpy_sub(u.len, f, Cl + u.src, y + u.src);
  }
  struct DPos {
    long j;  // index in J
    int s;   // index in Sx
  };
  int n_ = 0;
  bool sparse_ = false;
  std::vector<Block> blocks_;
  std::vector<int> R_, spiv_;
  std::vector<Run> runs_;
  std::vector<double> S_, xR_;  // dense: S |R| x |R| (its LU)
  std::vector<DPos> dpos_;      // sparse: D's entries
  std::vector<double> Sx_, xS_;
  RefactorLU slu_;
};

struct EigenLS {
  const sun::Api* api = nullptr;
  int n = 0;
  bool sparse = false, schur = false;
  long last_flag = 0;
  Eigen::PartialPivLU<Eigen::MatrixXd> dlu;  // dense
  RefactorLU slu;                            // sparse
  BlockSchur bs;                             // dense, reduced
};

EigenLS* self(SUNLinearSolver S) { return static_cast<EigenLS*>(sun::ls_content(S)); }

int ls_gettype(SUNLinearSolver) { return sun::SUNLINEARSOLVER_DIRECT; }

int ls_setup(SUNLinearSolver S, SUNMatrix J) {
  EigenLS* ls = self(S);
  try {
    if (ls->schur) {
      if (!ls->bs.setup(ls->api->SUNDenseMatrix_Data(J))) return static_cast<int>(ls->last_flag = sun::SUNLS_LUFACT_FAIL);
    } else if (!ls->sparse) {
      const Eigen::Map<const Eigen::MatrixXd> Jm(ls->api->SUNDenseMatrix_Data(J), ls->n, ls->n);
      ls->dlu.compute(Jm);
      const auto d = ls->dlu.matrixLU().diagonal();
      for (int i = 0; i < ls->n; ++i)
        if (!(d[i] != 0.0) || !std::isfinite(d[i])) return static_cast<int>(ls->last_flag = sun::SUNLS_LUFACT_FAIL);
    } else if (!ls->slu.setup(ls->api->SUNSparseMatrix_Data(J))) {
      return static_cast<int>(ls->last_flag = sun::SUNLS_LUFACT_FAIL);
    }
  } catch (...) {
    return static_cast<int>(ls->last_flag = -1);
  }
  return static_cast<int>(ls->last_flag = 0);
}

int ls_solve(SUNLinearSolver S, SUNMatrix, N_Vector x, N_Vector b, double) {
  EigenLS* ls = self(S);
  try {
    Eigen::Map<Eigen::VectorXd> xv(ls->api->N_VGetArrayPointer(x), ls->n);
    const Eigen::Map<const Eigen::VectorXd> bv(ls->api->N_VGetArrayPointer(b), ls->n);
    if (ls->schur)
      ls->bs.solve(bv.data(), xv.data());
    else if (!ls->sparse)
      xv = ls->dlu.solve(bv);
    else
      ls->slu.solve(bv.data(), xv.data());
  } catch (...) {
    return static_cast<int>(ls->last_flag = -1);
  }
  return static_cast<int>(ls->last_flag = 0);
}

int ls_lastflag(SUNLinearSolver S) { return static_cast<int>(self(S)->last_flag); }

int ls_free(SUNLinearSolver S) {
  if (!S) return 0;
  const sun::Api* api = self(S) ? self(S)->api : nullptr;
  delete self(S);
  sun::ls_content(S) = nullptr;
  if (api) api->SUNLinSolFreeEmpty(S);
  return 0;
}

}  // namespace

void forget_eigen_factorization(SUNLinearSolver S) {
  EigenLS* ls = self(S);
  ls->slu.forget();
  ls->bs.forget();
}

namespace {
SUNLinearSolver wrap(const sun::Api& a, sun::SUNContext ctx, std::unique_ptr<EigenLS> ls) {
  SUNLinearSolver S = a.SUNLinSolNewEmpty(ctx);
  if (!S) throw std::runtime_error("SUNLinSolNewEmpty failed");
  void** ops = sun::ls_ops(S, a.slots);
  ops[a.slots.gettype] = reinterpret_cast<void*>(&ls_gettype);
  ops[a.slots.setup] = reinterpret_cast<void*>(&ls_setup);
  ops[a.slots.solve] = reinterpret_cast<void*>(&ls_solve);
  ops[a.slots.lastflag] = reinterpret_cast<void*>(&ls_lastflag);
  ops[a.slots.free] = reinterpret_cast<void*>(&ls_free);
  sun::ls_content(S) = ls.release();
  return S;
}
// The symbolic analyses (COLAMD and the pattern's structures; BlockSchur's blocks and S pattern)
// depend on the pattern alone, and a solver is made for every run (every simulate() call and every
// restart at a new rtol): the last few analysed are kept and copied. A copy is analysed and not
// factored, as a fresh analysis is: the same pivots and the same bits (the robot's index-1 reduced
// solver: 136 -> ~25 us a run made).
template <class Analysed>
class AnalysisCache {
 public:
  template <class Analyse>
  void get(Analysed& out, int n, const std::vector<int>& E, const int* Ap, const int* Ai, Analyse analyse) {
    Key key{n, E, std::vector<int>(Ap, Ap + n + 1), std::vector<int>(Ai, Ai + Ap[n])};
    {
      std::lock_guard<std::mutex> lock(mu_);
      for (auto it = kept_.begin(); it != kept_.end(); ++it)
        if (it->first == key) {
          out = it->second;
          kept_.splice(kept_.begin(), kept_, it);  // most recent first
          return;
        }
    }
    analyse(out);
    std::lock_guard<std::mutex> lock(mu_);
    kept_.emplace_front(std::move(key), out);
    if (kept_.size() > kKept) kept_.pop_back();
  }

 private:
  static constexpr size_t kKept = 8;
  struct Key {
    int n;
    std::vector<int> E, Ap, Ai;
    bool operator==(const Key& o) const { return n == o.n && E == o.E && Ap == o.Ap && Ai == o.Ai; }
  };
  std::mutex mu_;
  std::list<std::pair<Key, Analysed>> kept_;
};

AnalysisCache<RefactorLU>& lu_cache() {
  static AnalysisCache<RefactorLU> c;
  return c;
}

AnalysisCache<BlockSchur>& schur_cache() {
  static AnalysisCache<BlockSchur> c;
  return c;
}

}  // namespace

SUNLinearSolver make_eigen_linsol(const sun::Api& a, sun::SUNContext ctx, int n, const std::vector<int>* colptr,
                                  const std::vector<int>* rowind) {
  auto ls = std::make_unique<EigenLS>();
  ls->api = &a;
  ls->n = n;
  ls->sparse = colptr != nullptr;
  if (ls->sparse)
    lu_cache().get(ls->slu, n, {}, colptr->data(), rowind->data(),
                   [&](RefactorLU& lu) { lu.analyse(n, colptr->data(), rowind->data()); });
  else
    ls->dlu = Eigen::PartialPivLU<Eigen::MatrixXd>(n);
  return wrap(a, ctx, std::move(ls));
}

int reduced_dense_solve(int n, const double* J, const std::vector<int>& eliminated, const std::vector<int>& colptr,
                        const std::vector<int>& rowind, const double* b, double* x, bool* sparse) {
  BlockSchur bs;
  bs.analyse(n, eliminated, colptr.data(), rowind.data());
  *sparse = bs.sparse();
  if (!bs.setup(J)) return -1;
  bs.solve(b, x);
  return bs.reduced_size();
}

SUNLinearSolver make_eigen_schur_linsol(const sun::Api& a, sun::SUNContext ctx, int n, const std::vector<int>& eliminated,
                                        const std::vector<int>& colptr, const std::vector<int>& rowind) {
  auto ls = std::make_unique<EigenLS>();
  ls->api = &a;
  ls->n = n;
  ls->schur = true;
  schur_cache().get(ls->bs, n, eliminated, colptr.data(), rowind.data(),
                    [&](BlockSchur& bs) { bs.analyse(n, eliminated, colptr.data(), rowind.data()); });
  return wrap(a, ctx, std::move(ls));
}

}  // namespace twinbody
