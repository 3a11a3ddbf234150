// pybind11 entry point: thin wrappers only, no physics here.
#include <pybind11/pybind11.h>

namespace py = pybind11;

void bind_timefn(py::module_& m);
void bind_system(py::module_& m);
void bind_explicit(py::module_& m);
void bind_linalg(py::module_& m);
void bind_ida(py::module_& m);

PYBIND11_MODULE(_core, m) {
  m.doc() = "twinbody C++ core (Eigen): kinematics, constraints, forces, IDA residual/Jacobian, explicit stepper";
  m.attr("__version__") = TWINBODY_VERSION;
  // How this core was compiled (CMakeLists.txt options): the provenance of a results file records it,
  // and tests that compare two code paths bit for bit hold only without FMA contraction.
  py::dict build;
  build["native"] = bool(TWINBODY_BUILD_NATIVE);
  build["fp_contract"] = bool(TWINBODY_BUILD_FP_CONTRACT);
#if defined(__AVX2__)
  build["isa"] = "avx2";
#elif defined(__AVX__)
  build["isa"] = "avx";
#elif defined(__SSE4_2__)
  build["isa"] = "sse4.2";
#else
  build["isa"] = "baseline";
#endif
#if defined(__FMA__)
  build["fma"] = true;
#else
  build["fma"] = false;
#endif
  m.attr("build_info") = build;
  bind_timefn(m);
  bind_system(m);
  bind_explicit(m);
  bind_linalg(m);
  bind_ida(m);
}
