// Derived outputs at stored states: joint reactions, joint coordinates, constraint violation,
// spring and drive values, energies. Used by both paths (the FE path passes its penalty forces as
// multipliers). Planar scenes: forces have 2 components and torques 1; spatial: 3 and 3.
#pragma once
#include "kernels.hpp"

namespace twinbody {

// What eval_outputs computes (a mask of these bits): a Result derives only the groups it reads.
// Frames are always updated; the joints' C, G and G v (eval_joints) only for violations, their G
// alone (eval_joint_G) for reactions and the motions' drive values; the applied forces
// (eval_forces) only for the power terms.
enum OutputGroup : unsigned {
  kOutReactions = 1u,    // reaction_force, reaction_torque
  kOutActuators = 2u,    // actuator_force, actuator_torque
  kOutCoordinates = 4u,  // coordinates
  kOutViolations = 8u,   // violation, velocity_violation
  kOutSprings = 16u,     // spring
  kOutDrives = 32u,      // drive, drive_power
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
  double* drive;               // nt + na + nm: torque values, actuator values, then the motions' force or
                               // torque (-lambda of the motion row: on body 1 along/about the axis)
  double* drive_power;         // nt + na + nm: each drive's power (value times its coordinate's rate)
  double* energy;              // 4: kinetic, potential, drive power (motions included), dissipation power
};

// (t, q, v, lambda) => one output row, the groups of ``mask`` (the other pointers are not touched);
// the joint arrays hold the scene's joints (Model::scene_joints()), the motions are drives
void eval_outputs(const Model& m, Data& d, double t, const double* q, const double* v, const double* lambda,
                  OutputRow& out, unsigned mask = kOutAll);

// The arrays of n output rows (row-major, row i at i times the row's width; null: group not asked
// for): the joint arrays of nj = Model::scene_joints() joints, forces dim and torques (1 | 3) wide,
// coordinates 4; spring ns x 4; drive, drive_power nt + na + nm; energy (kinetic, potential) and
// power (drive power, dissipation power) 2 each (OutputRow.energy's four, split).
struct OutputArrays {
  double *reaction_force, *reaction_torque, *actuator_force, *actuator_torque, *coordinates, *violation,
      *velocity_violation, *spring, *drive, *drive_power, *energy, *power;
};

// Where row i of a stored column starts: p + i * stride (a row's entries contiguous; the stride
// may exceed the row's width: the MBD path's q, v, lambda are column ranges of its rows of y).
struct RowsIn {
  const double* p;
  long stride;
  const double* row(long i) const { return p + i * stride; }
};

// (t_i, q_i, v_i, lambda_i), i < n => row i of every array of out: eval_outputs at each, with the
// inputs held at row i from ``inputs`` (null p: the inputs as set now). Data.input comes back as
// it was however the loop ends.
void eval_output_rows(const Model& m, Data& d, long n, const double* t, RowsIn q, RowsIn v, RowsIn lambda,
                      RowsIn inputs, const OutputArrays& out, unsigned mask = kOutAll);

}  // namespace twinbody
