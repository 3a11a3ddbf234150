// pybind11 entry point: thin wrappers only, no physics here.
#include <pybind11/pybind11.h>

namespace py = pybind11;

void bind_timefn(py::module_& m);
void bind_system(py::module_& m);
void bind_explicit(py::module_& m);
void bind_ida(py::module_& m);

PYBIND11_MODULE(_core, m) {
  m.doc() = "twinbody C++ core (Eigen): kinematics, constraints, forces, IDA residual/Jacobian, explicit stepper";
  m.attr("__version__") = TWINBODY_VERSION;
  bind_timefn(m);
  bind_system(m);
  bind_explicit(m);
  bind_ida(m);
}
