// The one list of joint types. Adding a joint type: write joints/<name>.hpp (a struct with kRows,
// kPointRows (how many leading rows are a point coincidence p1 - p0, else 0), eval() and second(),
// its equations in the header comment) and add one line here. Bindings, the scene keyword table
// and the generic finite-difference tests pick it up from this list.
//
//   X(id, C++ type, scene keyword, dimension)
#pragma once
#include "joints/revolute2d.hpp"

#define TWINBODY_JOINT_TYPES(X) \
  X(0, Revolute2D, "revolute", 2)
