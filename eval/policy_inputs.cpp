#include "eval/policy_inputs.h"

#include <opencv2/imgproc.hpp>

namespace omla::eval {

namespace {
// (S, S, 3) uint8 from a rendered (h, w, 3) frame, resized with area interpolation like ingest
torch::Tensor camera_input(const std::vector<uint8_t>& rgb, int h, int w, int size) {
  cv::Mat src(h, w, CV_8UC3, const_cast<uint8_t*>(rgb.data()));
  auto out = torch::empty({1, size, size, 3}, torch::kUInt8);
  cv::Mat dst(size, size, CV_8UC3, out.data_ptr<uint8_t>());
  if (h == size && w == size)
    src.copyTo(dst);
  else
    cv::resize(src, dst, cv::Size(size, size), 0, 0, cv::INTER_AREA);
  return out;
}
}  // namespace

StepInputs step_inputs(const sim::Observation& obs, const model::PolicyConfig& cfg) {
  StepInputs in;
  in.cameras = {camera_input(obs.agentview_rgb, obs.height, obs.width, cfg.image_size),
                camera_input(obs.eye_in_hand_rgb, obs.height, obs.width, cfg.image_size)};
  auto proprio = torch::empty({1, 9}, torch::kFloat32);
  for (int k = 0; k < 7; ++k) proprio[0][k] = float(obs.joint_states[size_t(k)]);
  for (int k = 0; k < 2; ++k) proprio[0][7 + k] = float(obs.gripper_qpos[size_t(k)]);
  in.proprio = proprio.narrow(1, 0, cfg.proprio_dim);
  return in;
}

}  // namespace omla::eval
