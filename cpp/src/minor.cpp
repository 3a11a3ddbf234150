// The singular-passage monitor's minor sign (minor.hpp).
#include "twinbody/minor.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "twinbody/kernels.hpp"

namespace twinbody {

MinorSign::MinorSign(const Model& m, const std::vector<int>& rows, const std::vector<int>& cols)
    : m_(m), d_(m), rmap_(m.nc, -1), cmap_(m.nv, -1), n_(static_cast<int>(rows.size())) {
  if (rows.size() != cols.size()) throw std::invalid_argument("MinorSign: as many columns as rows");
  for (int i = 0; i < n_; ++i) {
    if (rows[i] < 0 || rows[i] >= m.nc || cols[i] < 0 || cols[i] >= m.nv)
      throw std::invalid_argument("MinorSign: row or column out of range");
    rmap_[rows[i]] = i;
    cmap_[cols[i]] = i;
  }
  if (n_ <= kDenseMax) {
    D_.setZero(n_, n_);
    dlu_ = Eigen::PartialPivLU<Eigen::MatrixXd>(n_);
  } else {
    A_.resize(n_, n_);
  }
}

std::pair<int, double> MinorSign::eval(const double* q) {
  if (n_ == 0) return {1, 0.0};
  update_frames(m_, d_, q, nullptr);
  eval_joints(m_, d_);
  const bool dense = n_ <= kDenseMax;
  if (dense) D_.setZero();
  trip_.clear();
  for (size_t j = 0; j < m_.joints.size(); ++j) {
    const JointDef& def = m_.joints[j];
    for (int k = 0; k < 2; ++k) {
      if (def.body[k] == kGround) continue;
      const int iv = m_.bodies[def.body[k]].iv;
      const JointBlock& B = d_.joints[j].G[k];
      for (int r = 0; r < def.rows; ++r) {
        const int i = rmap_[def.row + r];
        if (i < 0) continue;
        for (int c = 0; c < B.cols(); ++c) {
          const int l = cmap_[iv + c];
          if (l < 0) continue;
          if (dense)
            D_(i, l) += B(r, c);
          else
            trip_.emplace_back(i, l, B(r, c));  // explicit zeros kept: a fixed pattern
        }
      }
    }
  }
  if (dense) {
    dlu_.compute(D_);
    const auto& U = dlu_.matrixLU();
    int sg = static_cast<int>(dlu_.permutationP().determinant());
    double ld = 0.0;
    for (int i = 0; i < n_; ++i) {
      const double u = U(i, i);
      if (u == 0.0 || !std::isfinite(u)) return {0, -HUGE_VAL};
      if (u < 0.0) sg = -sg;
      ld += std::log(std::abs(u));
    }
    return {sg, ld};
  }
  A_.setFromTriplets(trip_.begin(), trip_.end());
  if (!analysed_) {
    lu_.analyzePattern(A_);
    analysed_ = true;
  }
  lu_.factorize(A_);
  if (lu_.info() != Eigen::Success) return {0, -HUGE_VAL};
  return {static_cast<int>(lu_.signDeterminant()), lu_.logAbsDeterminant()};
}

void MinorSign::restart(double t, const double* q) {
  nhist_ = 0;
  head_ = 0;
  push(t, q, HUGE_VAL);
}

int MinorSign::push(double t, const double* q, double depth) {
  const auto [sg, ld] = eval(q);
  Entry& e = hist_[(head_ + nhist_) % 3];  // the next free slot, or the oldest when full
  if (nhist_ == 3) head_ = (head_ + 1) % 3;
  else ++nhist_;
  e.t = t;
  e.q.assign(q, q + m_.nq);  // capacity kept after the first outputs: no allocation
  e.sign = sg;
  e.logdet = ld;
  if (nhist_ < 2) return 0;
  const Entry& last = hist_[(head_ + nhist_ - 1) % 3];
  const Entry& prev = hist_[(head_ + nhist_ - 2) % 3];
  if (last.sign != prev.sign) return 1;
  if (nhist_ < 3) return 0;
  const Entry& first = hist_[head_];
  const double a = first.logdet, b = prev.logdet, c = last.logdet;
  return b < a && b <= c && std::max(a, c) - b > depth ? 2 : 0;
}

std::vector<const MinorSign::Entry*> MinorSign::history() const {
  std::vector<const Entry*> out;
  for (int i = 0; i < nhist_; ++i) out.push_back(&hist_[(head_ + i) % 3]);
  return out;
}

}  // namespace twinbody
