// Derived outputs at stored states: joint reactions, joint coordinates, constraint violation,
// spring and drive values, energies. Used by both paths (the FE path passes its penalty forces as
// multipliers). Planar scenes: forces have 2 components and torques 1; spatial: 3 and 3.
#pragma once
#include "kernels.hpp"

namespace twinbody {

struct OutputRow {  // pointers into the caller's arrays for one output time
  double* reaction_force;      // nj x dim: force body[0] exerts on body[1] at the joint point, world
  double* reaction_torque;     // nj x (1 | 3): moment of that reaction about the joint point, world
  double* actuator_force;      // nj x dim: actuators acting across the joint, body[0] on body[1]
  double* actuator_torque;     // nj x (1 | 3)
  double* coordinates;         // nj x 4: translation along, rotation about the axis, and their rates
  double* violation;           // nj: max |C| over the joint's rows
  double* velocity_violation;  // nj: max |G v|
  double* spring;              // ns x 4: length, rate, tension, free length
  double* drive;               // nt + na + nm: torque values, actuator values, then the motions' force or
                               // torque (-lambda of the motion row: on body 1 along/about the axis)
  double* drive_power;         // nt + na + nm: each drive's power (value times its coordinate's rate)
  double* energy;              // 4: kinetic, potential, drive power (motions included), dissipation power
};

// (t, q, v, lambda) => one output row (the joint arrays: the scene's joints, Model::scene_joints())
void eval_outputs(const Model& m, Data& d, double t, const double* q, const double* v, const double* lambda,
                  OutputRow& out);

}  // namespace twinbody
