// The one list of joint types. Adding a joint type: write joints/<name>.hpp (a struct with kRows,
// kDim, kPointRows (how many leading rows are a point coincidence p1 - p0, else 0), its rows and
// kMeta (joints/meta.hpp: scene keys, joint coordinates, actuator kinds; the equations in the
// header comment) and add one line here. Planar: an eval() templated on the scalar (over
// PlanarFrame<T> into PlanarRows<T>) so that the IDA Jacobian differentiates it automatically, or a
// double eval() with hand-coded second-order terms second() (Revolute2D does). Spatial: derive from
// SpatialJoint<Type> and write rows() over the row builder of joints/rows.hpp (points, directions,
// their differences; component, dot, distance and angle rows): the residual, the FE path (its
// fast kernels from the row kinds, explicit_setup.cpp) and the IDA Jacobian's hand-coded
// derivatives follow from it.
// Optional: kRotRows, how many trailing rows are dimensionless (rotational) rather than lengths
// (the FE path's penalty stiffness per row group); types that do not say have none. A spatial type
// whose coordinates are not the default ones (translation (R0 u0) . d in slot 0, rotation from R0 n0
// to R1 n1 about R0 u0 in slot 1: spatial_forces.hpp joint_coordinates) writes
//   template <class T> static void coordinates(const JointDef&, const Frame<T>&, const Frame<T>&, T* c).
// The core exports every type's JointInfo (bindings: _core.joint_info); the scene format's keyword
// tables, the compilation, the Result's coordinate columns and the generic tests read it.
// Motion types (kMotion, joints/motion.hpp) are the rows of [[motion]] drives, not scene keywords:
// model.py appends one per motion after the scene's joints.
//
//   X(id, C++ type, scene keyword, dimension)
#pragma once
#include "joints/distance.hpp"
#include "joints/motion.hpp"
#include "joints/prismatic2d.hpp"
#include "joints/revolute2d.hpp"
#include "joints/spatial_joints.hpp"
#include "joints/universal.hpp"
#include "joints/slot2d.hpp"
#include "spatial_forces.hpp"

#include <type_traits>
#include <utility>

namespace twinbody::joints {
template <class J, class T, class = void>
struct OwnCoordinates : std::false_type {};
template <class J, class T>
struct OwnCoordinates<J, T,
                      std::void_t<decltype(J::coordinates(std::declval<const JointDef&>(),
                                                          std::declval<const spatial::Frame<T>&>(),
                                                          std::declval<const spatial::Frame<T>&>(), std::declval<T*>()))>>
    : std::true_type {};
}  // namespace twinbody::joints

#define TWINBODY_JOINT_TYPES(X)             \
  X(0, Revolute2D, "revolute", 2)           \
  X(1, Spherical, "spherical", 3)           \
  X(2, Revolute3D, "revolute", 3)           \
  X(3, Cylindrical, "cylindrical", 3)       \
  X(4, Prismatic, "prismatic", 3)           \
  X(5, Fixed, "fixed", 3)                   \
  X(6, Distance2D, "distance", 2)           \
  X(7, Distance3D, "distance", 3)           \
  X(8, Prismatic2D, "prismatic", 2)         \
  X(9, MotionRotation2D, "motion-rotation", 2)       \
  X(10, MotionTranslation2D, "motion-translation", 2) \
  X(11, MotionRotation3D, "motion-rotation", 3)       \
  X(12, MotionTranslation3D, "motion-translation", 3) \
  X(13, Universal, "universal", 3)                   \
  X(14, MotionRotation2_3D, "motion-rotation2", 3) \
  X(15, Slot2D, "slot", 2)

namespace twinbody::joints {

template <class J, class T>
void coordinates_of(const JointDef& def, const spatial::Frame<T>& f0, const spatial::Frame<T>& f1, T* c) {
  if constexpr (OwnCoordinates<J, T>::value)
    J::coordinates(def, f0, f1, c);
  else
    spatial::joint_coordinates(def, f0, f1, c);
}

// the joint coordinates of a spatial joint (slot 0, 1 and their rates: c[4]; outputs, state laws)
template <class T>
void spatial_coordinates(const JointDef& def, const spatial::Frame<T>& f0, const spatial::Frame<T>& f1, T* c) {
  switch (def.type) {
#define TB_JOINT_COORDS(id, J, kw, dim) \
  case id:                               \
    return coordinates_of<J, T>(def, f0, f1, c);
    TWINBODY_JOINT_TYPES(TB_JOINT_COORDS)
#undef TB_JOINT_COORDS
    default:
      return spatial::joint_coordinates(def, f0, f1, c);
  }
}

}  // namespace twinbody::joints
