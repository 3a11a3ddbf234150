// The spring-damper law, its one home: the tension of a point-to-point spring from its length L,
// the rate Ld = dL/dt and the time. Every user of the law calls these: the MBD residual (forces.cpp,
// spatial_forces.hpp), its Jacobian (forces_jacobian.hpp, dae_spatial.cpp: the tangents), the FE
// stepper (explicit.cpp) and the FE plan (its linearization, on dual numbers).
//
//   linear (Spring::law < 0):  f = k (L - L0(t)) + c Ld,   damper part c Ld, potential k (L - L0)^2 / 2
//   a law (Spring::law >= 0):  f = law(t, d, v, state),   d = L - L0(t) the deflection, v = Ld
//
// A law reads its spring's own d and v through state slots whose probe index is negative
// (kSpringDeflection, kSpringRate: timefn.hpp's "own slots"), besides any probe of the scene
// (q('joint'), x('body'), ...). Its tangents df/dd, df/dv are exact (the law on dual numbers). A
// law has no potential the core knows and no damper part: its whole force is an applied force
// whose power -f Ld is drive work (Data::power, the FE drive accumulators), as for a drive law.
#pragma once
#include <type_traits>

#include "../model.hpp"

namespace twinbody {

constexpr int kSpringDeflection = -1;  // a spring law's slot probe: d = L - L0
constexpr int kSpringRate = -2;        // v = dL/dt

inline double free_length(const Model& m, const Spring& sp, double t) {
  return sp.length_law >= 0 ? m.laws[sp.length_law].eval(t) : sp.L0;
}

// The slots of a spring law: own quantities from (d, v), the scene's probes from probe[]
template <class T>
inline void spring_slots(const TimeLaw& law, const double* probe, const T& d, const T& v, T* x) {
  for (size_t k = 0; k < law.vars.size(); ++k) {
    const int p = law.vars[k];
    x[k] = p == kSpringDeflection ? d : p == kSpringRate ? v : T(probe[p]);
  }
}

// Tension at (L, Ld) with free length L0 at t; T double or a dual number (the derivatives then
// follow L and Ld; the scene's probes are held constant).
template <class T>
inline T spring_tension(const Model& m, const Spring& sp, const double* probe, const T& L, const T& Ld, double L0,
                        double t) {
  if (sp.law < 0) return T(sp.k) * (L - T(L0)) + T(sp.c) * Ld;
  const TimeLaw& law = m.laws[sp.law];
  T x[kLawMaxVars];
  spring_slots<T>(law, probe, L - T(L0), Ld, x);
  return law.eval_segment_t<T>(law.segment(t), t, x);
}

// The tension and its tangents df/dL, df/dLd at (L, Ld) (the MBD Jacobian)
struct SpringTangent {
  double f = 0.0, kt = 0.0, ct = 0.0;
};
SpringTangent spring_tangent(const Model& m, const Spring& sp, const double* probe, double L, double Ld, double L0,
                             double t);

}  // namespace twinbody
