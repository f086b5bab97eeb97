// `omla ingest realsense`: RealSense .bag recordings + robot logs into episodes at the control rate.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "ingest/libero_ingest.h"
#include "record/realsense_bag.h"
#include "record/robot_log.h"

namespace omla::ingest {

struct RealSenseOptions {
  std::string task;                  // language instruction of every episode (required)
  std::vector<std::string> cameras;  // store camera names, one per (bag, device) in order; default agentview, cam1, ...
  int image_width = 128, image_height = 128;  // training resolution of colour and depth
  bool depth = true;                          // store depth aligned to the colour camera (uint16, depth units)
  bool point_cloud = false;  // store a voxel-downsampled point cloud per step (ragged (N, 3) float32, metres)
  float voxel = 0.01f;       // voxel-grid leaf size, metres
  std::array<float, 6> crop = {-1.f, -1.f, 0.1f,
                               1.f,  1.f,  2.f};  // workspace box in the colour camera frame: min xyz, max xyz
  double tolerance = 0.05;                        // max |step time - frame time| in seconds
  std::string clock = "stamp";     // frame time: "stamp" (Image header), "system" (metadata system_time), "bag"
  double time_offset = 0;          // seconds added to the robot log timestamps
  bool invert_extrinsics = false;  // read tf/<ref> as reference -> stream instead of stream -> reference
  double fps = 0;                  // store control rate; 0 = from the robot log's median step
  std::string image_codec = "zstd:3";
  std::string lowdim_codec = "zstd:3";
  record::RobotLogMapping mapping;
  int threads = 2;
};

// Per-step timing of a real-recording ingest, seconds summed over steps.
struct RealSenseTimings {
  double read = 0, decode = 0, align = 0, resize = 0, point_cloud = 0, write = 0;
  int64_t frames = 0;  // steps x cameras processed
};

struct RealSenseEpisodeReport {
  std::string bag, log;
  bool skipped = false;
  int64_t steps = 0;
  std::vector<int64_t> dropped;   // per camera: frames missing by frame counter inside the episode
  std::vector<int64_t> repeated;  // per camera: steps that reuse the previous step's frame
  std::vector<int64_t> unused;    // per camera: frames inside the episode no step took
  double max_gap = 0;             // largest |step - frame| time used, seconds
};

struct RealSenseReport {
  std::vector<RealSenseEpisodeReport> episodes;
  RealSenseTimings timings;
};

// Episodes: when there are as many logs as bags, bag i + log i is episode i; with one log, every bag is
// a camera of that one episode. Each episode is one transaction. Sources already in the store are skipped.
RealSenseReport ingest_realsense(const std::vector<std::string>& bags, const std::vector<std::string>& logs,
                                 const std::string& out, const RealSenseOptions& options);

// Depth (depth camera, depth units) aligned to the colour camera's pixels: (colour H, W) uint16, 0 = no depth.
std::vector<uint16_t> align_depth_to_color(const std::vector<uint16_t>& depth, const record::RsIntrinsics& di,
                                           const record::RsIntrinsics& ci, const record::RsExtrinsics& depth_to_color,
                                           float depth_units);

// Points (N, 3) in the colour camera frame from a depth image (depth camera), cropped and voxel-downsampled (PCL).
std::vector<float> depth_point_cloud(const std::vector<uint16_t>& depth, const record::RsIntrinsics& di,
                                     const record::RsExtrinsics& depth_to_color, float depth_units,
                                     const std::array<float, 6>& crop, float voxel);

}  // namespace omla::ingest
