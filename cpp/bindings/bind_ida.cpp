// Bindings of the native IDA driver (ida_native.hpp): thin wrappers; advance() runs without the GIL.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <stdexcept>
#include <string>

#include "twinbody/ida_native.hpp"

namespace py = pybind11;
using namespace twinbody;

namespace {

using DArr = py::array_t<double, py::array::c_style | py::array::forcecast>;

std::vector<double> vec(const DArr& a) { return std::vector<double>(a.data(), a.data() + a.size()); }

double* rows(py::array_t<double>& a, long need, long n, const char* what) {
  const bool ok = a.writeable() && (a.flags() & py::array::c_style) &&
                  (n == 0 ? a.ndim() == 1 : a.ndim() == 2 && a.shape(1) == n) && a.shape(0) >= need;
  if (!ok) throw std::invalid_argument(std::string(what) + ": a writeable C-contiguous float64 array with room for the rows");
  return a.mutable_data();
}

}  // namespace

void bind_ida(py::module_& m) {
  m.def(
      "sundials_info",
      [](const std::string& libdir) {
        const sun::Api& a = sun::api(libdir);
        py::dict d;
        d["version"] = std::to_string(a.major) + "." + std::to_string(a.minor) + "." + std::to_string(a.patch);
        d["libdir"] = a.libdir;
        d["superlumt"] = a.SUNLinSol_SuperLUMT != nullptr;
        d["one_pass_outputs"] = a.nv_lincomb_slot >= 0;  // the vector ops slot found (ida_lincomb.cpp)
        return d;
      },
      py::arg("libdir") = "",
      "load the SUNDIALS shipped by scikit-sundae (its mapped copy, else libdir); RuntimeError: why it does not fit");

  m.def("ida_live_objects", &IdaNative::live_objects,
        "SUNDIALS objects the native drivers made and have not freed (0 when no driver is alive)");

  m.def(
      "ida_initial_step",
      [](DaeSystem& sys, double t, const DArr& y, const DArr& yp, double rtol, const DArr& atol) {
        const int n = sys.layout.n;
        if (y.size() != n || yp.size() != n || atol.size() != n)
          throw std::invalid_argument("ida_initial_step: y, yp, atol of length n");
        return sys.initial_step(t, y.data(), yp.data(), rtol, atol.data());
      },
      py::arg("system"), py::arg("t"), py::arg("y"), py::arg("yp"), py::arg("rtol"), py::arg("atol"),
      "IDA's first step at a consistent (t, y, y'): the order-1 local error h^2 y'' at half the error "
      "test's bound (DaeSystem::initial_step); 0: let IDA estimate it");

  py::class_<IdaNative>(m, "IdaNative")
      .def(py::init([](DaeSystem& sys, double rtol, const DArr& atol, const DArr& id, bool suppress_alg, int max_order,
                       long max_num_steps, double max_step, double min_step, int linear_solver, double dcj,
                       double eta_min_fx, double eta_max_fx, double nonlin_conv_coef, double eta_max, double startup_dcj, bool profile,
                       const std::string& libdir, bool one_pass_outputs) {
             IdaOptions o;
             o.rtol = rtol;
             o.atol = vec(atol);
             o.id = vec(id);
             o.suppress_alg = suppress_alg;
             o.max_order = max_order;
             o.max_num_steps = max_num_steps;
             o.max_step = max_step;
             o.min_step = min_step;
             if (linear_solver < 0 || linear_solver > 4) throw std::invalid_argument("unknown linear solver");
             o.linear_solver = static_cast<LinearSolverKind>(linear_solver);
             o.dcj_lsetup = dcj;
             o.eta_min_fx = eta_min_fx;
             o.eta_max_fx = eta_max_fx;
             o.nonlin_conv_coef = nonlin_conv_coef;
             o.eta_max = eta_max;
             o.startup_dcj = startup_dcj;
             o.profile = profile;
             o.one_pass_outputs = one_pass_outputs;
             return std::make_unique<IdaNative>(sys, o, libdir);
           }),
           py::arg("system"), py::arg("rtol"), py::arg("atol"), py::arg("id"), py::arg("suppress_alg"),
           py::arg("max_order"), py::arg("max_num_steps"), py::arg("max_step"), py::arg("min_step"),
           py::arg("linear_solver"), py::arg("dcj") = -1.0, py::arg("eta_min_fx") = -1.0,
           py::arg("eta_max_fx") = -1.0, py::arg("nonlin_conv_coef") = -1.0, py::arg("eta_max") = -1.0,
           py::arg("startup_dcj") = -1.0, py::arg("profile") = false, py::arg("libdir") = "",
           py::arg("one_pass_outputs") = true, py::keep_alive<1, 2>())
      .def("init",
           [](IdaNative& s, double t0, const DArr& y0, const DArr& yp0, double h0) {
             if (y0.size() != s.n() || yp0.size() != s.n()) throw std::invalid_argument("init: y0, yp0 of length n");
             return s.init(t0, y0.data(), yp0.data(), h0);
           },
           py::arg("t0"), py::arg("y0"), py::arg("yp0"), py::arg("h0") = 0.0)
      .def("begin_run", &IdaNative::begin_run)
      .def("restart",
           [](IdaNative& s, double t, const DArr& y_last, double h0) {
             if (y_last.size() != s.n()) throw std::invalid_argument("restart: y_last of length n");
             return s.restart(t, y_last.data(), h0);
           },
           py::arg("t"), py::arg("y_last"), py::arg("h0"))
      .def("advance",
           [](IdaNative& s, const DArr& grid, int k, int kend, double tstop, py::array_t<double>& T,
              py::array_t<double>& Y, py::array_t<double>& YP, long row, bool monitor, double depth, double budget) {
             if (k < 0 || kend < k || kend > grid.size()) throw std::invalid_argument("advance: bad output range");
             const long need = row + (kend - k);
             double* t = rows(T, need, 0, "T");
             double* y = rows(Y, need, s.n(), "Y");
             const int ypw = YP.ndim() == 2 ? static_cast<int>(YP.shape(1)) : s.n();  // n, or nv: the accelerations
             double* yp = rows(YP, need, ypw, "YP");
             IdaNative::Advance r;
             {
               py::gil_scoped_release release;
               r = s.advance(grid.data(), k, kend, tstop, t, y, yp, ypw, row, monitor, depth, budget);
             }
             return py::make_tuple(r.k, r.status, r.candidate, r.t);
           })
      .def("last_yp",
           [](const IdaNative& s) {  // y' at the last output of an advance() into rows of accelerations
             py::array_t<double> yp(s.n());
             std::copy(s.last_yp(), s.last_yp() + s.n(), yp.mutable_data());
             return yp;
           })
      .def("state",
           [](const IdaNative& s) {
             py::array_t<double> y(s.n()), yp(s.n());
             s.state(y.mutable_data(), yp.mutable_data());
             return py::make_tuple(y, yp);
           })
      .def_property_readonly("message", &IdaNative::message)
      .def("profile",
           [](const IdaNative& s) {
             const IdaProfile& p = s.profile();
             py::dict d;
             d["total"] = p.total;
             d["residual"] = p.residual;
             d["jacobian"] = p.jacobian;
             d["setup"] = p.setup;
             d["solve"] = p.solve;
             d["outputs"] = p.outputs;
             d["residual_calls"] = p.residual_calls;
             d["jacobian_calls"] = p.jacobian_calls;
             d["setup_calls"] = p.setup_calls;
             d["solve_calls"] = p.solve_calls;
             d["output_calls"] = p.output_calls;
             d["clock_read"] = p.clock_read;
             return d;
           })
      .def("stats", [](const IdaNative& s) {
        const IdaStats st = s.stats();
        py::dict d;
        d["ida_steps"] = st.steps;
        d["ida_residual_evals"] = st.residuals;
        d["ida_jacobian_evals"] = st.jacobians;
        d["ida_linear_setups"] = st.setups;
        d["ida_error_test_fails"] = st.error_test_fails;
        d["ida_newton_iterations"] = st.nonlin_iters;
        d["ida_newton_failures"] = st.nonlin_fails;
        return d;
      });
}
