// Binding of the set-up analyses' sparse linear algebra (row_rank.hpp, twinbody.solvers.dof): checks and arrays.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <cmath>
#include <stdexcept>

#include "twinbody/row_rank.hpp"

namespace py = pybind11;

namespace {

using IArr = py::array_t<int, py::array::c_style | py::array::forcecast>;
using DArr = py::array_t<double, py::array::c_style | py::array::forcecast>;

py::tuple independent_rows_py(const IArr& indptr, const IArr& indices, const DArr& data, int rows, int cols,
                              double threshold) {
  if (rows < 0 || cols < 0 || indptr.ndim() != 1 || indptr.shape(0) != cols + 1)
    throw std::invalid_argument("independent_rows: indptr must have cols + 1 entries");
  const int nnz = indptr.at(cols);
  if (indices.shape(0) < nnz || data.shape(0) < nnz)
    throw std::invalid_argument("independent_rows: indices and data must hold indptr[-1] entries");
  if (!(threshold >= 0.0) || !std::isfinite(threshold))
    throw std::invalid_argument("independent_rows: threshold must be a finite number >= 0");
  py::array_t<bool> dep(rows);
  py::array_t<double> pivots(rows);
  bool* dp = dep.mutable_data();
  double* pv = pivots.mutable_data();
  {
    py::gil_scoped_release release;
    twinbody::independent_rows(rows, cols, indptr.data(), indices.data(), data.data(), threshold, dp, pv);
  }
  return py::make_tuple(dep, pivots);
}

}  // namespace

void bind_linalg(py::module_& m) {
  m.def("independent_rows", &independent_rows_py, py::arg("indptr"), py::arg("indices"), py::arg("data"),
        py::arg("rows"), py::arg("cols"), py::arg("threshold"),
        "Rows of a CSC matrix G that depend on the rows before them (distance from their span at most "
        "threshold), by a Q-less Givens QR of G^T: (dependent mask, |R_ii|).");
}
