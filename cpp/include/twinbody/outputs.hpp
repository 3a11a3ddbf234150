// Derived outputs at stored states: joint reactions, constraint violation, spring and drive values,
// energies. Used by both paths (the FE path passes its penalty forces as multipliers).
#pragma once
#include "kernels.hpp"

namespace twinbody {

struct OutputRow {  // pointers into the caller's arrays for one output time
  double* reaction_force;   // nj x 2: force body[0] exerts on body[1] at the joint point, world
  double* reaction_torque;  // nj: torque of that reaction about the joint point
  double* violation;        // nj: max |C| over the joint's rows
  double* velocity_violation;  // nj: max |G v|
  double* spring;           // ns x 4: length, rate, tension, free length
  double* drive;            // nt: torque values
  double* energy;           // 4: kinetic, potential, drive power, dissipation power
};

// (t, q, v, lambda) => one output row
void eval_outputs(const Model& m, Data& d, double t, const double* q, const double* v, const double* lambda,
                  OutputRow& out);

}  // namespace twinbody
