// The one list of joint types. Adding a joint type: write joints/<name>.hpp (a struct with kRows,
// kDim, kPointRows (how many leading rows are a point coincidence p1 - p0, else 0) and its rows;
// the equations in the header comment) and add one line here. Planar: an eval() templated on the
// scalar (over PlanarFrame<T> into PlanarRows<T>) so that the IDA Jacobian differentiates it
// automatically, or a double eval() with hand-coded second-order terms second() (Revolute2D does).
// Spatial: derive from SpatialJoint<Type> and write rows() over the row builder of joints/rows.hpp
// (points, directions, their differences; component, dot and distance rows): the residual, the FE
// path and the IDA Jacobian's hand-coded derivatives follow from it.
// Optional: kRotRows, how many trailing rows are dimensionless (rotational) rather than lengths
// (the FE path's penalty stiffness per row group); types that do not say have none.
// Bindings, the scene keyword table and the generic finite-difference tests pick it up.
//
//   X(id, C++ type, scene keyword, dimension)
#pragma once
#include "joints/distance.hpp"
#include "joints/revolute2d.hpp"
#include "joints/spatial_joints.hpp"

#include <type_traits>

namespace twinbody::joints {
template <class J, class = void>
struct RotRowsOf {
  static constexpr int value = 0;
};
template <class J>
struct RotRowsOf<J, std::void_t<decltype(J::kRotRows)>> {
  static constexpr int value = J::kRotRows;
};
}  // namespace twinbody::joints

#define TWINBODY_JOINT_TYPES(X)             \
  X(0, Revolute2D, "revolute", 2)           \
  X(1, Spherical, "spherical", 3)           \
  X(2, Revolute3D, "revolute", 3)           \
  X(3, Cylindrical, "cylindrical", 3)       \
  X(4, Prismatic, "prismatic", 3)           \
  X(5, Fixed, "fixed", 3)                   \
  X(6, Distance2D, "distance", 2)           \
  X(7, Distance3D, "distance", 3)
