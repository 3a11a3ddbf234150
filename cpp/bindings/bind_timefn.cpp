// Bindings of the time laws (timefn.hpp): opcode table, a TimeLaw class, array evaluation.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "twinbody/timefn.hpp"

namespace py = pybind11;
using twinbody::TimeLaw;

namespace {

using DArr = py::array_t<double, py::array::c_style | py::array::forcecast>;

py::array_t<double> eval_array(const TimeLaw& law, const DArr& t) {
  py::array_t<double> out(std::vector<py::ssize_t>(t.shape(), t.shape() + t.ndim()));
  const double* tin = t.data();
  double* v = out.mutable_data();
  const py::ssize_t n = t.size();
  {
    py::gil_scoped_release release;
    law.eval(tin, static_cast<long>(n), v);
  }
  return out;
}

}  // namespace

void bind_timefn(py::module_& m) {
  m.def(
      "law_opcodes",
      [] {
        py::dict d;
#define TWINBODY_X(name, num, arity) d[#name] = num;
        TWINBODY_LAW_OPS(TWINBODY_X)
#undef TWINBODY_X
        return d;
      },
      "Time-law opcodes: dict name -> number (the table expression.py mirrors).");
  m.def("law_op_arity", &twinbody::law_op_arity, py::arg("op"),
        "Values an opcode pops (0 for PUSH and T), -1 for an unknown opcode.");
  m.attr("LAW_MAX_STACK") = twinbody::kLawMaxStack;

  py::class_<TimeLaw>(m, "TimeLaw", "A compiled time law (see timefn.hpp for the encoding).")
      .def(py::init([](std::vector<double> seg_t0, std::vector<int> seg_begin, std::vector<int> op,
                       std::vector<double> arg) {
             return twinbody::make_time_law(std::move(seg_t0), std::move(seg_begin), std::move(op), std::move(arg));
           }),
           py::arg("seg_t0"), py::arg("seg_begin"), py::arg("op"), py::arg("arg"),
           "A law of t alone (a state law's VAR slots exist in a scene's model only).")
      .def_property_readonly("nseg", [](const TimeLaw& l) { return l.seg_t0.size(); })
      .def_readonly("seg_t0", &TimeLaw::seg_t0)
      .def_readonly("seg_begin", &TimeLaw::seg_begin)
      .def_readonly("op", &TimeLaw::op)
      .def_readonly("arg", &TimeLaw::arg)
      .def("segment", &TimeLaw::segment, py::arg("t"))
      .def("__call__", &eval_array, py::arg("t"), "Values at an array of times (same shape).");

  m.def(
      "eval_law",
      [](std::vector<double> seg_t0, std::vector<int> seg_begin, std::vector<int> op,
         std::vector<double> arg, const DArr& t) {
        const TimeLaw law = twinbody::make_time_law(std::move(seg_t0), std::move(seg_begin),
                                                    std::move(op), std::move(arg));
        return eval_array(law, t);
      },
      py::arg("seg_t0"), py::arg("seg_begin"), py::arg("op"), py::arg("arg"), py::arg("t"),
      "Evaluate the law given by the compiler's arrays at an array of times (C++ evaluator).");
}
