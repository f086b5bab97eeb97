#include "core/columns.h"

namespace omla {

const std::vector<std::string>& default_camera_keys() {
  static const std::vector<std::string> keys = {"observation.images.agentview", "observation.images.eye_in_hand"};
  return keys;
}

const std::vector<std::string>& default_proprio_keys() {
  static const std::vector<std::string> keys = {"observation.state.joint", "observation.state.gripper"};
  return keys;
}

}  // namespace omla
