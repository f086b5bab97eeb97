// RealSense recordings (.bag, the librealsense recorder's ROS1 topic layout): streams, frames,
// intrinsics, extrinsics, depth units and device info. Images stay encoded in the bag's messages
// until decode_frame().
#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "record/ros_bag.h"

namespace omla::record {

// Pinhole intrinsics of a stream (librealsense rs2_intrinsics from sensor_msgs/CameraInfo).
struct RsIntrinsics {
  int width = 0, height = 0;
  double fx = 0, fy = 0, ppx = 0, ppy = 0;  // K[0], K[4], K[2], K[5]
  std::string model;                        // "Brown Conrady", "Inverse Brown Conrady", ...
  std::vector<double> coeffs;               // (5,) distortion k1 k2 p1 p2 k3
  nlohmann::json to_json() const;
};

// A rigid transform: p_to = rotation * p_from + translation (rotation row-major).
struct RsExtrinsics {
  std::array<double, 9> rotation{1, 0, 0, 0, 1, 0, 0, 0, 1};  // (3, 3) row-major
  std::array<double, 3> translation{0, 0, 0};                 // metres
  RsExtrinsics inverse() const;
  RsExtrinsics then(const RsExtrinsics& next) const;  // apply this, then next
  static RsExtrinsics from_quaternion(const double t[3], double qx, double qy, double qz, double qw);
  nlohmann::json to_json() const;
};

// One frame of a stream: where its message is, its time stamps and frame number.
struct RsFrame {
  size_t message = 0;        // index into BagContents::messages
  double timestamp = 0;      // Image header stamp, seconds (the device's frame timestamp)
  double bag_time = 0;       // bag receive time, seconds
  double system_time = -1;   // metadata "system_time" (host clock, ms in the bag), seconds; -1 if absent
  int64_t frame_number = 0;  // metadata "Frame Counter", else the header seq
};

// One video stream: /device_<d>/sensor_<s>/<Name>_<i>/...
struct RsStream {
  std::string prefix;  // "/device_0/sensor_0/Depth_0"
  int device = 0, sensor = 0, index = 0;
  std::string name;      // "Depth", "Color", "Infrared"
  uint32_t fps = 0;      // from StreamInfo
  std::string encoding;  // from StreamInfo ("mono16", "rgb8")
  bool has_intrinsics = false;
  RsIntrinsics intrinsics;
  bool has_extrinsics = false;
  int extrinsics_reference = 0;  // the tf/<ref> index
  RsExtrinsics to_reference;     // stream -> reference, as recorded in tf/<ref>
  float depth_units = 0;         // metres per unit (the sensor's "Depth Units" option; 0 if none)
  std::vector<RsFrame> frames;   // in timestamp order
  std::string key() const { return prefix; }
};

// A parsed recording (owns the bag's bytes).
struct RsRecording {
  std::string path;
  BagContents bag;
  uint32_t file_version = 0;
  std::map<int, std::map<std::string, std::string>> device_info;  // device -> Name, Serial Number...
  std::map<std::string, std::map<std::string, float>> options;    // "/device_0/sensor_0" -> option -> value
  std::map<std::string, std::string> sensor_names;                // "/device_0/sensor_0" -> "Stereo Module"
  std::vector<RsStream> streams;

  // The stream named like "Depth" / "Color" (optionally on device d); null if none.
  const RsStream* find(const std::string& name, int device = -1) const;
  nlohmann::json device_json() const;  // device info, sensors, options, streams (no frames)
};

RsRecording read_realsense_bag(const std::string& path);

// A decoded image: (height, width, channels) of uint8 (rgb8 colour) or uint16 (depth).
struct RsImage {
  int width = 0, height = 0, channels = 0;
  std::string encoding;         // as recorded
  std::vector<uint8_t> rgb;     // (H, W, 3) for colour
  std::vector<uint16_t> depth;  // (H, W) for depth
  double timestamp = 0;
};

// Decodes frame i of a stream: colour encodings rgb8, bgr8, rgba8, bgra8, mono8/y8 become rgb;
// depth mono16/16UC1/z16 stays uint16. Throws naming the bag and topic for other encodings or bad sizes.
RsImage decode_frame(const RsRecording& rec, const RsStream& stream, size_t i);

}  // namespace omla::record
