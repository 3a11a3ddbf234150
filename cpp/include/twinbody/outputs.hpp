// Derived outputs at stored states: joint reactions, joint coordinates, constraint violation,
// spring and drive values, energies. Used by both paths (the FE path passes its penalty forces as
// multipliers). Planar scenes: forces have 2 components and torques 1; spatial: 3 and 3.
#pragma once
#include "kernels.hpp"

namespace twinbody {

// What eval_outputs computes (a mask of these bits): a Result derives only the groups it reads.
// Frames are always updated; the joints' C, G and G v (eval_joints) only for reactions and
// violations; the applied forces (eval_forces) only for the power terms.
enum OutputGroup : unsigned {
  kOutReactions = 1u,    // reaction_force, reaction_torque
  kOutActuators = 2u,    // actuator_force, actuator_torque
  kOutCoordinates = 4u,  // coordinates
  kOutViolations = 8u,   // violation, velocity_violation
  kOutSprings = 16u,     // spring
  kOutDrives = 32u,      // drive
  kOutEnergy = 64u,      // energy[0], energy[1]: kinetic, potential
  kOutPower = 128u,      // energy[2], energy[3]: drive power, dissipation power
  kOutAll = 255u,
};

struct OutputRow {  // pointers into the caller's arrays for one output time (those of the groups asked for)
  double* reaction_force;      // nj x dim: force body[0] exerts on body[1] at the joint point, world
  double* reaction_torque;     // nj x (1 | 3): moment of that reaction about the joint point, world
  double* actuator_force;      // nj x dim: actuators acting across the joint, body[0] on body[1]
  double* actuator_torque;     // nj x (1 | 3)
  double* coordinates;         // nj x 4: translation along, rotation about the axis, and their rates
  double* violation;           // nj: max |C| over the joint's rows
  double* velocity_violation;  // nj: max |G v|
  double* spring;              // ns x 4: length, rate, tension, free length
  double* drive;               // nt + na: torque values, then actuator values
  double* energy;              // 4: kinetic, potential, drive power, dissipation power
};

// (t, q, v, lambda) => one output row, the groups of ``mask`` (the other pointers are not touched)
void eval_outputs(const Model& m, Data& d, double t, const double* q, const double* v, const double* lambda,
                  OutputRow& out, unsigned mask = kOutAll);

}  // namespace twinbody
