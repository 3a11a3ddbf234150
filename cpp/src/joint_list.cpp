// The joint types' descriptions (joint_list.hpp), one entry per line of the list.
#include "twinbody/joint_list.hpp"

#include <stdexcept>
#include <string>

namespace twinbody {

const std::vector<JointInfo>& joint_infos() {
  static const std::vector<JointInfo> infos = [] {
    std::vector<JointInfo> v;
#define TB_JOINT_INFO(id, T, kw, dim)                                                                  \
  v.push_back(JointInfo{id, dim, kw, joints::T::kRows, joints::T::kPointRows, joints::RotRowsOf<joints::T>::value, \
                        joints::MotionOf<joints::T>::value, joints::MetaOf<joints::T>::value});
    TWINBODY_JOINT_TYPES(TB_JOINT_INFO)
#undef TB_JOINT_INFO
    for (size_t i = 0; i < v.size(); ++i)
      if (v[i].id != static_cast<int>(i)) throw std::logic_error("joint_list.hpp: ids must be 0, 1, 2, ... in order");
    return v;
  }();
  return infos;
}

const JointInfo& joint_info(int type) {
  const auto& v = joint_infos();
  if (type < 0 || type >= static_cast<int>(v.size()))
    throw std::invalid_argument("unknown joint type id " + std::to_string(type));
  return v[type];
}

std::vector<std::string> meta_words(const char* list) {
  std::vector<std::string> out;
  std::string w;
  for (const char* c = list;; ++c) {
    if (*c == ' ' || *c == '\0') {
      if (!w.empty()) out.push_back(w);
      w.clear();
      if (*c == '\0') break;
    } else {
      w += *c;
    }
  }
  return out;
}

}  // namespace twinbody
