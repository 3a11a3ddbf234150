// Row dependence of a sparse matrix by a Q-less Givens QR of its transpose (row_rank.hpp).
#include "twinbody/row_rank.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

namespace twinbody {

namespace {

struct Entry {
  int col;
  double val;
};
using SparseRow = std::vector<Entry>;  // sorted by col, no explicit zeros

// a <- c a + s b, b <- -s a + c b over the union of their patterns; b's first entry is cancelled
void rotate(SparseRow& a, SparseRow& b, double c, double s) {
  SparseRow na, nb;
  na.reserve(a.size() + b.size());
  nb.reserve(a.size() + b.size());
  size_t i = 0, k = 0;
  const int lead = b.front().col;
  while (i < a.size() || k < b.size()) {
    int col;
    double x = 0.0, y = 0.0;
    if (k == b.size() || (i < a.size() && a[i].col < b[k].col)) {
      col = a[i].col;
      x = a[i++].val;
    } else if (i == a.size() || b[k].col < a[i].col) {
      col = b[k].col;
      y = b[k++].val;
    } else {
      col = a[i].col;
      x = a[i++].val;
      y = b[k++].val;
    }
    const double u = c * x + s * y, w = -s * x + c * y;
    if (u != 0.0) na.push_back({col, u});
    if (w != 0.0 && col != lead) nb.push_back({col, w});
  }
  a.swap(na);
  b.swap(nb);
}

}  // namespace

void independent_rows(int rows, int cols, const int* ip, const int* ix, const double* dx, double threshold,
                      bool* dependent, double* pivots) {
  std::fill(dependent, dependent + rows, false);
  std::fill(pivots, pivots + rows, 0.0);
  std::vector<SparseRow> R(rows);
  std::vector<int> order;  // columns of G by their first nonzero row
  std::vector<int> first(cols, rows);
  for (int c = 0; c < cols; ++c) {
    for (int k = ip[c]; k < ip[c + 1]; ++k)
      if (dx[k] != 0.0) first[c] = std::min(first[c], ix[k]);
    if (first[c] < rows) order.push_back(c);
  }
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return first[a] < first[b]; });
  auto absorb = [&](SparseRow w) {  // rotate w into R
    while (!w.empty()) {
      const int lead = w.front().col;
      SparseRow& r = R[lead];
      if (r.empty()) {
        r.swap(w);
        return;
      }
      const double a = r.front().val, b = w.front().val, h = std::hypot(a, b);
      rotate(r, w, a / h, b / h);
    }
  };
  int finished = 0;  // rows of R below this are complete and judged
  auto finish_upto = [&](int upto) {
    for (; finished < upto; ++finished) {
      SparseRow& r = R[finished];
      const double d = r.empty() ? 0.0 : std::abs(r.front().val);
      if (d > threshold) {
        pivots[finished] = d;
        continue;
      }
      dependent[finished] = true;
      if (r.empty()) continue;
      SparseRow rest(r.begin() + 1, r.end());
      r.clear();
      absorb(std::move(rest));
    }
  };
  for (int c : order) {
    finish_upto(first[c]);
    SparseRow w;
    for (int k = ip[c]; k < ip[c + 1]; ++k)
      if (dx[k] != 0.0) w.push_back({ix[k], dx[k]});
    std::sort(w.begin(), w.end(), [](const Entry& a, const Entry& b) { return a.col < b.col; });
    absorb(std::move(w));
  }
  finish_upto(rows);
}

}  // namespace twinbody
