#include "eval/policy_inputs.h"

#include "core/check.h"
#include "formats/image_preprocess.h"

namespace omla::eval {

torch::Tensor camera_input(const uint8_t* rgb, int height, int width, int size) {
  auto out = torch::empty({1, size, size, 3}, torch::kUInt8);
  formats::preprocess_frame(rgb, height, width, 3, out.data_ptr<uint8_t>(), size, size);
  return out;
}

std::vector<float> sim_proprio(const sim::Observation& obs) {
  std::vector<float> p;
  for (int k = 0; k < 7; ++k) p.push_back(float(obs.joint_states[size_t(k)]));
  for (int k = 0; k < 2; ++k) p.push_back(float(obs.gripper_qpos[size_t(k)]));
  return p;
}

StepInputs step_inputs(const sim::Observation& obs, const model::PolicyConfig& cfg) {
  StepInputs in;
  in.cameras = {camera_input(obs.agentview_rgb.data(), obs.height, obs.width, cfg.image_size),
                camera_input(obs.eye_in_hand_rgb.data(), obs.height, obs.width, cfg.image_size)};
  std::vector<float> p = sim_proprio(obs);
  OMLA_CHECK(cfg.proprio_dim <= int(p.size()), "policy",
             "proprio_dim " << cfg.proprio_dim << " exceeds the simulator's " << p.size());
  in.proprio =
      torch::from_blob(p.data(), {1, int64_t(p.size())}, torch::kFloat32).narrow(1, 0, cfg.proprio_dim).clone();
  return in;
}

}  // namespace omla::eval
