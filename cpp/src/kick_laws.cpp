// The FE path's drive laws as the kicks apply them (explicit.hpp, KickLaws): affine segments found
// once, a cursor per law, means over the kick's or an output's half interval where a law jumps.
#include <algorithm>
#include <cmath>

#include "twinbody/explicit.hpp"

namespace twinbody {

void KickLaws::init(const std::vector<TimeLaw>& laws) {
  laws_ = &laws;
  cur_.assign(laws.size(), Cursor{});
  segs_.clear();
  for (size_t i = 0; i < laws.size(); ++i) {
    const TimeLaw& L = laws[i];
    const int nseg = static_cast<int>(L.seg_t0.size());
    cur_[i].seg0 = static_cast<int>(segs_.size());
    for (int k = 0; k < nseg; ++k) {  // the program on affine forms a + b t
      double A[kLawMaxStack], Bc[kLawMaxStack];
      int n = 0;
      bool ok = true;
      for (int q = L.seg_begin[k]; q < L.seg_begin[k + 1] && ok; ++q) {
        switch (static_cast<Op>(L.op[q])) {
          case Op::PUSH: A[n] = L.arg[q], Bc[n++] = 0.0; break;
          case Op::T: A[n] = 0.0, Bc[n++] = 1.0; break;
          case Op::NEG: A[n - 1] = -A[n - 1], Bc[n - 1] = -Bc[n - 1]; break;
          case Op::ADD: --n, A[n - 1] += A[n], Bc[n - 1] += Bc[n]; break;
          case Op::SUB: --n, A[n - 1] -= A[n], Bc[n - 1] -= Bc[n]; break;
          case Op::MUL:
            --n;
            if (Bc[n - 1] == 0.0) {
              Bc[n - 1] = A[n - 1] * Bc[n];
              A[n - 1] *= A[n];
            } else if (Bc[n] == 0.0) {
              Bc[n - 1] *= A[n];
              A[n - 1] *= A[n];
            } else {
              ok = false;
            }
            break;
          case Op::DIV:
            --n;
            if (Bc[n] == 0.0) {
              A[n - 1] /= A[n];
              Bc[n - 1] /= A[n];
            } else {
              ok = false;
            }
            break;
          default: ok = false; break;
        }
      }
      segs_.push_back(Seg{ok && n == 1, ok ? A[0] : 0.0, ok ? Bc[0] : 0.0});
    }
  }
  rewind();
}

void KickLaws::rewind() {
  for (size_t i = 0; i < cur_.size(); ++i) {
    const std::vector<double>& T0 = (*laws_)[i].seg_t0;
    cur_[i] = Cursor{1, cur_[i].seg0, -HUGE_VAL, T0.size() > 1 ? T0[1] : HUGE_VAL};
  }
}

// cursor i to the first boundary after lo
void KickLaws::seek(int i, double lo) {
  const std::vector<double>& T0 = (*laws_)[i].seg_t0;
  const int nseg = static_cast<int>(T0.size());
  Cursor& c = cur_[i];
  if (c.k > 1 && T0[c.k - 1] > lo) c.k = 1;   // time went back (a new run)
  while (c.k < nseg && T0[c.k] <= lo) ++c.k;  // boundaries at or before the interval start are behind
  c.t_prev = c.k > 1 ? T0[c.k - 1] : -HUGE_VAL;
  c.t_next = c.k < nseg ? T0[c.k] : HUGE_VAL;
}

// law i's mean over [t, t + h] where boundaries fall in [t, t + h), else its value at t (outputs)
double KickLaws::right_mean(int i, double t, double h) const {
  const TimeLaw& L = (*laws_)[i];
  const std::vector<double>& T0 = L.seg_t0;
  const int nseg = static_cast<int>(T0.size());
  int k = static_cast<int>(std::lower_bound(T0.begin() + 1, T0.end(), t) - T0.begin());  // first >= t
  if (!(k < nseg && T0[k] < t + h)) return L.eval(t);
  double a = t, sum = 0.0;
  for (; k < nseg && T0[k] < t + h; ++k) {
    sum += (T0[k] - a) * L.eval(0.5 * (a + T0[k]));
    a = T0[k];
  }
  sum += (t + h - a) * L.eval(0.5 * (a + t + h));
  return sum / h;
}

// the mean of law i over [lo, hi] with boundaries inside: midpoint rule on each piece
double KickLaws::mean(int i, double lo, double hi) const {
  const TimeLaw& L = (*laws_)[i];
  const std::vector<double>& T0 = L.seg_t0;
  const int nseg = static_cast<int>(T0.size());
  auto inside = [&](int kk) { return kk < nseg && (left_ ? T0[kk] <= hi : T0[kk] < hi); };
  double a = lo, sum = 0.0;
  for (int kk = cur_[i].k; inside(kk); ++kk) {
    sum += (T0[kk] - a) * L.eval(0.5 * (a + T0[kk]));
    a = T0[kk];
  }
  if (hi > a) sum += (hi - a) * L.eval(0.5 * (a + hi));
  return sum / (hi - lo);
}

}  // namespace twinbody
