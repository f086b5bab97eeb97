// The store's default column names that several stages share (the store, the feature cache, training and the
// policy's recorded inputs): written once here, the lowest stage that needs them.
#pragma once

#include <string>
#include <vector>

namespace omla {

// The camera and proprio columns of a LIBERO-style store (what ingest, `store synth` and the simulator write),
// the default inputs of the feature cache and of training; proprio columns are concatenated in this order.
const std::vector<std::string>& default_camera_keys();   // agent view, then wrist
const std::vector<std::string>& default_proprio_keys();  // joint, then gripper

}  // namespace omla
