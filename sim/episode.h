// One recorded episode (a demo) in memory: what the LIBERO writer stores and what an external sink
// (the RealSense .bag writer in ingest/) receives.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "sim/render.h"

namespace omla::sim {

// T steps; step t pairs the observation before action t with action t (LIBERO's convention).
struct Episode {
  int task = 0;
  uint64_t seed = 0;
  bool success = false;
  bool slipped = false;       // the target slipped out of the fingers once (ExpertOptions::slip_rate); not in the files
  int height = 0, width = 0;  // image size of both cameras
  int state_dim = 0;          // nq + nv
  double control_hz = 20;
  std::vector<uint8_t> agentview_rgb;    // (T, H, W, 3) top row first
  std::vector<uint8_t> eye_in_hand_rgb;  // (T, H, W, 3) top row first
  std::vector<float> agentview_depth;    // (T, H, W) metres along the optical axis; empty without depth
  std::vector<float> eye_in_hand_depth;  // (T, H, W) metres; empty without depth
  Intrinsics agentview_intrinsics;       // pinhole intrinsics of the agent-view camera (pixels)
  Intrinsics eye_in_hand_intrinsics;
  std::vector<double> timestamps;          // (T,) seconds since reset: t / control_hz
  std::vector<double> gripper_states;      // (T, 2) finger slide positions (m)
  std::vector<double> gripper_velocities;  // (T, 2) finger velocities (m/s)
  std::vector<double> joint_states;        // (T, 7) gripper free joint: x, y, z, qw, qx, qy, qz
  std::vector<double> ee_pos;              // (T, 3) grasp point
  std::vector<double> ee_ori;              // (T, 3) axis-angle
  std::vector<double> ee_quat;             // (T, 4) w, x, y, z
  std::vector<double> object_states;       // (T, n_objects, 4) each suite object's centre and 1 on the table, else 0
  std::vector<double> actions;             // (T, 7) in [-1, 1] (as clipped by the env)
  std::vector<double> states;              // (T, state_dim) qpos then qvel
  std::vector<uint8_t> rewards;            // (T,) 1 where the step ended in success
  std::vector<uint8_t> dones;              // (T,) 1 at the last step

  int steps() const { return int(timestamps.size()); }
};

// Depth in metres to uint16 millimetres (RealSense Z16 with depth unit 0.001 m): rounds, and maps
// non-finite, non-positive or out-of-range (> 65.535 m) values to 0 (no data). (n,) -> (n,)
void depth_to_millimetres(const float* metres, size_t n, uint16_t* out);

// One camera's RGB-D frame of an episode, as a RealSense recording holds it.
struct RgbdFrame {
  double timestamp = 0;  // seconds since reset
  int height = 0, width = 0;
  const uint8_t* rgb = nullptr;  // (H, W, 3) rgb8, top row first; points into the Episode
  std::vector<uint16_t> depth;   // (H, W) Z16 millimetres (depth unit 0.001 m), top row first
};
// Frame t of `camera` ("agentview" or "eye_in_hand"); the episode must hold depth (record with depth).
RgbdFrame rgbd_frame(const Episode& e, const std::string& camera, int t);

}  // namespace omla::sim
