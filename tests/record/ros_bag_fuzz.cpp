// Fuzz target for ROS1 .bag files: the bag reader (records, chunks, index, lz4/bz2) and the RealSense
// layer over it (stream topics, camera_info, tf, frames decoded). Any crash, sanitizer report or exception
// other than omla::Error is a bug; omla::Error is the expected answer to bad bytes.
#include <unistd.h>

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "core/check.h"
#include "core/file_io.h"
#include "record/realsense_bag.h"
#include "record/realsense_bag_writer.h"
#include "record/ros_bag.h"
#include "tests/fuzz_target.h"

using namespace omla;
using namespace omla::record;

namespace {

const std::string& scratch() { return test::fuzz_scratch_dir("bag_fuzz"); }

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string file = scratch() + "/in.bag";
  write_file_atomic(file, data, size, false);
  try {
    (void)read_bag(file);
  } catch (const Error&) {
  }
  try {
    RsRecording rec = read_realsense_bag(file);
    for (const auto& s : rec.streams)
      for (size_t i = 0; i < std::min<size_t>(2, s.frames.size()); ++i) (void)decode_frame(rec, s, i);
  } catch (const Error&) {
  }
  return 0;
}

// seeds: a small colour + depth recording, uncompressed and lz4-compressed
std::vector<std::vector<uint8_t>> fuzz_seed_corpus() {
  std::vector<std::vector<uint8_t>> corpus;
  for (auto compression : {BagWriter::Compression::none, BagWriter::Compression::lz4}) {
    const std::string path = scratch() + "/seed.bag";
    RealSenseBagWriter::Options options;
    options.compression = compression;
    RealSenseBagWriter w(path, options);
    const int W = 8, H = 6;
    RsStreamConfig c;
    c.name = "Color";
    c.sensor = 1;
    c.fps = 30;
    c.encoding = "rgb8";
    c.intrinsics = {W, H, 7.0, 7.0, 4.0, 3.0, "Inverse Brown Conrady", {0, 0, 0, 0, 0}};
    RsStreamConfig d = c;
    d.name = "Depth";
    d.sensor = 0;
    d.encoding = "mono16";
    d.depth_units = 0.001f;
    int ci = w.add_stream(c), di = w.add_stream(d);
    std::vector<uint8_t> rgb(size_t(W * H * 3), 100);
    std::vector<uint16_t> depth(size_t(W * H), 900);
    for (int f = 0; f < 3; ++f) {
      w.write_color(ci, 1.0 + f / 30.0, f, rgb.data());
      w.write_depth(di, 1.0 + f / 30.0, f, depth.data());
    }
    w.close();
    corpus.push_back(read_file(path));
  }
  return corpus;
}
