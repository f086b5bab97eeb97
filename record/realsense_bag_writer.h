// Writes RGB-D recordings in the librealsense recorder's .bag layout (ROS1 bag v2, none or LZ4
// chunks), readable by read_realsense_bag() and by rosbag tools. Used by the simulator's export and
// by the tests to make episode-length recordings.
//
//   RealSenseBagWriter w("ep0.bag");
//   int color = w.add_stream({"Color", 1, 0, 30, "rgb8", color_intrinsics});
//   int depth = w.add_stream({"Depth", 0, 0, 30, "mono16", depth_intrinsics, {}, 0.001f});
//   w.write_color(color, t, frame_number, rgb);      // (H, W, 3) uint8
//   w.write_depth(depth, t, frame_number, depth16);  // (H, W) uint16
//   w.close();
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "record/realsense_bag.h"
#include "record/ros_bag.h"

namespace omla::record {

// A stream of the recording: /device_0/sensor_<sensor>/<name>_<index>/...
struct RsStreamConfig {
  std::string name = "Color";  // "Color", "Depth", "Infrared"
  int sensor = 1;              // librealsense: 0 = Stereo Module (depth), 1 = RGB Camera
  int index = 0;
  uint32_t fps = 30;
  std::string encoding = "rgb8";  // "rgb8" colour, "mono16" depth
  RsIntrinsics intrinsics;        // width/height must match the frames
  RsExtrinsics to_reference;      // stream -> reference stream (tf/0); identity for the reference
  float depth_units = 0;          // metres per depth unit ("Depth Units" option); depth streams only
};

class RealSenseBagWriter {
 public:
  struct Options {
    BagWriter::Compression compression = BagWriter::Compression::lz4;
    std::map<std::string, std::string> device_info = {{"Name", "OMLA simulated RealSense"}, {"Serial Number", "0"}};
  };
  explicit RealSenseBagWriter(const std::string& path);
  RealSenseBagWriter(const std::string& path, const Options& options);
  ~RealSenseBagWriter();

  // Declares a stream (before the first frame); writes its info, camera_info, tf and options. Returns its id.
  int add_stream(const RsStreamConfig& stream);
  // Writes one frame at `timestamp` seconds (header stamp and bag time); frames of a stream in time order.
  void write_color(int stream, double timestamp, int64_t frame_number, const uint8_t* rgb);     // (H, W, 3)
  void write_depth(int stream, double timestamp, int64_t frame_number, const uint16_t* depth);  // (H, W)
  // Finishes the file (index records) and renames it into place.
  void close();

 private:
  void write_image(int stream, double timestamp, int64_t frame_number, const void* data, size_t bytes, uint32_t step);
  std::string path_;
  Options options_;
  std::unique_ptr<BagWriter> bag_;
  std::vector<RsStreamConfig> streams_;
  std::vector<uint32_t> image_conn_, meta_conn_;
  std::map<int, bool> sensor_info_written_;
  bool frames_started_ = false;
};

}  // namespace omla::record
