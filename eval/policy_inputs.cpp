#include "eval/policy_inputs.h"

#include "core/check.h"
#include "formats/image_preprocess.h"

namespace omla::eval {

torch::Tensor camera_input(const uint8_t* rgb, int height, int width, int size) {
  auto out = torch::empty({1, size, size, 3}, torch::kUInt8);
  formats::preprocess_frame(rgb, height, width, 3, out.data_ptr<uint8_t>(), size, size);
  return out;
}

std::vector<float> sim_proprio(const sim::Observation& obs, const std::vector<std::string>& keys) {
  std::vector<float> p;
  auto append = [&](const auto& values) {
    for (double v : values) p.push_back(float(v));
  };
  for (auto& key : keys) {
    if (key == "observation.state.joint") append(obs.joint_states);
    else if (key == "observation.state.gripper") append(obs.gripper_qpos);
    else if (key == "observation.state.ee_pos") append(obs.ee_pos);
    else
      OMLA_FAIL(key,
                "the simulator has no such proprio column (it records observation.state.joint, "
                "observation.state.gripper and observation.state.ee_pos)");
  }
  return p;
}

StepInputs step_inputs(const sim::Observation& obs, const model::PolicyConfig& cfg) {
  StepInputs in;
  in.cameras = {camera_input(obs.agentview_rgb.data(), obs.height, obs.width, cfg.image_size),
                camera_input(obs.eye_in_hand_rgb.data(), obs.height, obs.width, cfg.image_size)};
  std::vector<float> p = sim_proprio(obs, cfg.proprio_keys);
  OMLA_CHECK(
      cfg.proprio_dim == int(p.size()), "proprio_keys",
      "the policy's proprio columns give " << p.size() << " values in the simulator, but it reads " << cfg.proprio_dim);
  in.proprio = torch::from_blob(p.data(), {1, int64_t(p.size())}, torch::kFloat32).clone();
  return in;
}

}  // namespace omla::eval
