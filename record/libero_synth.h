// Synthetic LIBERO-layout demo files (HDF5) with render-like images, for tests and the benchmark.
#pragma once

#include <cstdint>
#include <string>

namespace omla::record {

struct SynthLiberoOptions {
  int demos = 3;
  int steps = 20;       // per demo (LIBERO demos are ~100-300)
  int image_size = 32;  // agentview_rgb / eye_in_hand_rgb are (T, S, S, 3) uint8, stored upside down
  std::string instruction = "put the bowl on the plate";  // problem_info.language_instruction ("" = no problem_info)
  uint64_t seed = 1;
  bool depth = false;            // add agentview_depth (T, S, S, 1) float32
  bool robomimic_masks = false;  // add mask/train and mask/valid (demo names)
  int short_actions_demo = -1;   // this demo's actions get one row fewer (a bad-input test)
  int no_actions_demo = -1;      // this demo has no actions dataset (a bad-input test)
  int bad_action_demo = -1;      // this demo's action at step 2, element 3 is `bad_action` (a bad-input test)
  double bad_action = 0;
  bool compress = false;  // gzip-compress the image datasets (as LIBERO does)
};

// Writes `path` in the layout of reference.md section 3: data attrs (problem_info, env_args, bddl_file_name,
// bddl_file_content, macros_image_convention = "opengl"), data/demo_<i>/{obs/..., actions, rewards, dones,
// robot_states, states}. The top image row is the scene's bottom (OpenGL); a bright marker sits in the
// scene's top-left corner so tests can check the flip.
void write_synthetic_libero_file(const std::string& path, const SynthLiberoOptions& options);

}  // namespace omla::record
