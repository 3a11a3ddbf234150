// Sparse linear algebra for the set-up analyses (twinbody.solvers.dof): a thin numerical helper, no physics.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <stdexcept>
#include <vector>

namespace py = pybind11;

namespace {

using IArr = py::array_t<int, py::array::c_style | py::array::forcecast>;
using DArr = py::array_t<double, py::array::c_style | py::array::forcecast>;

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

// (indptr, indices, data) of G in CSC form (rows x cols), threshold => (dependent, pivots)
// Row i of G is dependent when its distance from the span of the independent rows before it is at
// most ``threshold`` (Gram-Schmidt in row order, with dropping). Computed as a Q-less QR of G^T by
// Givens rotations, row by row (George & Heath): G^T's rows (G's columns) are taken in staircase
// order, by their first nonzero, so that R[:i+1, :i+1] is complete once every column of G whose
// first nonzero is at row <= i has been rotated in. Then |R_ii| is row i's distance from the span
// of the rows before it: at most ``threshold``, the row is dependent, and what R's row i holds
// beyond column i is rotated into the rows after it (row i leaves the basis). The fill is that of
// the Cholesky factor of G G^T in row order: linear in the size for chains. ``pivots`` holds
// |R_ii| (0 for dependent rows).
py::tuple independent_rows(const IArr& indptr, const IArr& indices, const DArr& data, int rows, int cols,
                           double threshold) {
  if (rows < 0 || cols < 0 || indptr.ndim() != 1 || indptr.shape(0) != cols + 1)
    throw std::invalid_argument("independent_rows: indptr must have cols + 1 entries");
  const int nnz = indptr.at(cols);
  if (indices.shape(0) < nnz || data.shape(0) < nnz)
    throw std::invalid_argument("independent_rows: indices and data must hold indptr[-1] entries");
  if (!(threshold >= 0.0) || !std::isfinite(threshold))
    throw std::invalid_argument("independent_rows: threshold must be a finite number >= 0");
  const int* ip = indptr.data();
  const int* ix = indices.data();
  const double* dx = data.data();
  std::vector<char> dependent(rows, 0);
  std::vector<double> pivots(rows, 0.0);
  {
    py::gil_scoped_release release;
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
        dependent[finished] = 1;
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
  py::array_t<bool> dep(rows);
  for (int i = 0; i < rows; ++i) dep.mutable_at(i) = dependent[i] != 0;
  return py::make_tuple(dep, py::array_t<double>(pivots.size(), pivots.data()));
}

}  // namespace

void bind_linalg(py::module_& m) {
  m.def("independent_rows", &independent_rows, py::arg("indptr"), py::arg("indices"), py::arg("data"),
        py::arg("rows"), py::arg("cols"), py::arg("threshold"),
        "Rows of a CSC matrix G that depend on the rows before them (distance from their span at most "
        "threshold), by a Q-less Givens QR of G^T: (dependent mask, |R_ii|).");
}
