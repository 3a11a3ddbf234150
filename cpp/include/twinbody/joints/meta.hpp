// What a joint type declares besides its rows (static constexpr Meta kMeta; joint_list.hpp exports
// it, Python's scene validation, compilation, Result and the generic tests read it):
//   required, optional  the scene keys it takes beyond point1 and point2 (space-separated; the
//                       keys' meanings: scenes/elements.py _KEY_MEANING, docs/scene-format.md)
//   coordinates, slot   its joint coordinates: names, each in slot 0 or 1 of the outputs'
//                       coordinate block (value c[slot], rate c[2 + slot]); a coordinate named
//                       like a motion row type (motion-<name>, motion.hpp) may be prescribed by a
//                       [[motion]], as it computes the same coordinate
//   actuators           the actuator kinds it takes (force along / torque about its axis u = R0 u0)
//   particles           its rows read points only, so that it may attach particles
// A type that declares nothing has no keys, coordinates or actuators (the motion row types).
#pragma once
#include <string>
#include <type_traits>
#include <vector>

// Name<J>::value: J::member where the joint type declares it, else fallback (the optional
// declarations of a joint type: kRotRows, kMotion, kMeta)
#define TWINBODY_JOINT_OPTIONAL(Name, member, Type, fallback)          \
  template <class J, class = void>                                     \
  struct Name {                                                        \
    static constexpr Type value = fallback;                            \
  };                                                                   \
  template <class J>                                                   \
  struct Name<J, std::void_t<decltype(J::member)>> {                   \
    static constexpr Type value = J::member;                           \
  };

namespace twinbody::joints {

struct Meta {
  const char* required = "";
  const char* optional = "";
  const char* coordinates[2] = {nullptr, nullptr};
  int slot[2] = {0, 0};
  const char* actuators = "";
  bool particles = false;
};

TWINBODY_JOINT_OPTIONAL(RotRowsOf, kRotRows, int, 0)
TWINBODY_JOINT_OPTIONAL(MotionOf, kMotion, int, 0)
TWINBODY_JOINT_OPTIONAL(MetaOf, kMeta, Meta, Meta{})

}  // namespace twinbody::joints

namespace twinbody {

// A joint type as the core describes it (joint_list.cpp: one entry per line of joint_list.hpp, by id)
struct JointInfo {
  int id = 0, dim = 0;
  const char* keyword = "";
  int rows = 0, point_rows = 0, rot_rows = 0, motion = 0;
  joints::Meta meta;
};
const std::vector<JointInfo>& joint_infos();
const JointInfo& joint_info(int type);  // throws std::invalid_argument for an unknown id
// a Meta list (required, optional, actuators: keywords separated by spaces) as its words, in order
std::vector<std::string> meta_words(const char* list);

}  // namespace twinbody
