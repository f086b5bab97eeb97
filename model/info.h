// torch-free entry points for the command line: parameter counts and random base checkpoints.
#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "model/config.h"

namespace omla::model {

struct ParameterCounts {
  std::vector<std::pair<std::string, int64_t>> parts;  // per part of the policy, in order
  int64_t total = 0;
  int64_t adapter = 0;                                         // one adapter with the given options
  std::vector<std::pair<std::string, int64_t>> adapter_slots;  // per adapted linear
};

// Builds the policy on the CPU (random weights) and counts its parameters.
ParameterCounts count_policy_parameters(const PolicyConfig& config, const LoraOptions& lora);
// A markdown report of count_policy_parameters, with the paper's 16.5M / 0.23M for comparison.
std::string parameter_report(const PolicyConfig& config, const LoraOptions& lora);
// Writes a randomly initialised base checkpoint; returns its checksum.
std::string write_random_checkpoint(const PolicyConfig& config, uint64_t seed, const std::string& path);
// Reads a checkpoint's config and checksum (verifying it); returns a short description.
std::string describe_checkpoint(const std::string& path);

}  // namespace omla::model
