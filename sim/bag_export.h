// Exports a recorded demo in the real-robot layout, so the RealSense path is exercised end to end:
// the agent-view camera as a librealsense-style .bag (rgb8 colour + mono16 depth, depth unit 0.001 m)
// and the robot log as CSV (timestamp, joint_0..6, gripper_0..1, action_0..6).
#pragma once

#include <string>

#include "sim/episode.h"

namespace omla::sim {

// Writes <stem>.bag and <stem>.csv for one episode recorded with depth (EnvOptions::depth).
// Throws omla::Error naming the episode when it has no depth images.
void export_realsense_episode(const Episode& episode, const std::string& stem, const std::string& camera = "agentview");

}  // namespace omla::sim
