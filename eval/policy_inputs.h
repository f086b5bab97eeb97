// The policy's inputs for one simulator observation, built as `omla ingest` builds the store's rows
// (images resized with area interpolation, proprio = the gripper's free joint then its finger positions):
// closed-loop evaluation and the consistency test use this one definition.
#pragma once

#include <torch/torch.h>

#include <vector>

#include "model/config.h"
#include "sim/env.h"

namespace omla::eval {

struct StepInputs {
  std::vector<torch::Tensor> cameras;  // per camera (agent view, eye in hand) uint8 (1, S, S, 3)
  torch::Tensor proprio;               // (1, proprio_dim) float32
};

// One observation's inputs at the policy's image size and proprio width.
StepInputs step_inputs(const sim::Observation& obs, const model::PolicyConfig& config);

}  // namespace omla::eval
