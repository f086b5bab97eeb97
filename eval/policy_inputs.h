// The policy's inputs for one step, built as `omla ingest` builds the store's rows (images resized by
// formats::preprocess_frame, proprio = the policy's proprio columns as the simulator's recorder writes them):
// closed-loop evaluation, `omla serve` and the consistency test use this one definition.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <string>
#include <vector>

#include "model/config.h"
#include "sim/env.h"

namespace omla::eval {

struct StepInputs {
  std::vector<torch::Tensor> cameras;  // per camera (agent view, eye in hand) uint8 (1, S, S, 3)
  torch::Tensor proprio;               // (1, proprio_dim) float32
};

// One camera frame, (height, width, 3) uint8 RGB, as the policy's input (1, size, size, 3) uint8.
torch::Tensor camera_input(const uint8_t* rgb, int height, int width, int size);

// The proprio values of a simulator observation for the store columns `keys`, concatenated in their order: the
// simulator records observation.state.joint (7), observation.state.gripper (2) and observation.state.ee_pos
// (3). Another key is an error naming it and these.
std::vector<float> sim_proprio(const sim::Observation& obs, const std::vector<std::string>& keys);

// One observation's inputs at the policy's image size and proprio width.
StepInputs step_inputs(const sim::Observation& obs, const model::PolicyConfig& config);

}  // namespace omla::eval
