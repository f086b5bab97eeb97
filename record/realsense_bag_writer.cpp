#include "record/realsense_bag_writer.h"

#include <cmath>
#include <cstring>

#include "core/check.h"

namespace omla::record {

namespace {

// Message types of the layout: md5sums as ROS defines them, definitions in compact .msg form.
struct MsgType {
  const char* type;
  const char* md5;
  const char* definition;
};
const MsgType kUInt32{"std_msgs/UInt32", "304a39449588c7f8ce2df6e8001c5fce", "uint32 data\n"};
const MsgType kFloat32{"std_msgs/Float32", "73fcbf46b49191e672908e50842a83d4", "float32 data\n"};
const MsgType kString{"std_msgs/String", "992ce8a1687cec8c8bd883ec73ca41d1", "string data\n"};
const MsgType kKeyValue{"diagnostic_msgs/KeyValue", "cf57fdc6617a881a88c16e768132149c", "string key\nstring value\n"};
const MsgType kStreamInfo{"realsense_msgs/StreamInfo", "311d7e24eac31bb87271d041bf70ff7d",
                          "uint32 fps\nstring encoding\nbool is_recommended\n"};
const MsgType kTransform{"geometry_msgs/Transform", "ac9eff44abf714214112b05d54a3cf9b",
                         "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n"
                         "================================================================================\n"
                         "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n"
                         "================================================================================\n"
                         "MSG: geometry_msgs/Quaternion\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 w\n"};
const char* kHeaderDef =
    "================================================================================\n"
    "MSG: std_msgs/Header\nuint32 seq\ntime stamp\nstring frame_id\n";
const std::string kImageDef =
    std::string(
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\n"
        "uint32 step\nuint8[] data\n") +
    kHeaderDef;
const std::string kCameraInfoDef =
    std::string(
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\nfloat64[] D\nfloat64[9] K\n"
        "float64[9] R\nfloat64[12] P\nuint32 binning_x\nuint32 binning_y\nsensor_msgs/RegionOfInterest roi\n") +
    kHeaderDef +
    "================================================================================\n"
    "MSG: sensor_msgs/RegionOfInterest\nuint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool "
    "do_rectify\n";
const MsgType kImage{"sensor_msgs/Image", "060021388200f6f0f447d0fcd9c64743", nullptr};
const MsgType kCameraInfo{"sensor_msgs/CameraInfo", "c9a58c1b0b154e0e6da7578cb991d214", nullptr};

const RosTime kStaticTime{0, 1};  // librealsense writes static info at (0, 1)

// Quaternion (x, y, z, w) of a row-major rotation matrix.
void to_quaternion(const std::array<double, 9>& m, double q[4]) {
  double tr = m[0] + m[4] + m[8];
  if (tr > 0) {
    double s = std::sqrt(tr + 1.0) * 2;
    q[3] = 0.25 * s;
    q[0] = (m[7] - m[5]) / s;
    q[1] = (m[2] - m[6]) / s;
    q[2] = (m[3] - m[1]) / s;
  } else if (m[0] > m[4] && m[0] > m[8]) {
    double s = std::sqrt(1.0 + m[0] - m[4] - m[8]) * 2;
    q[3] = (m[7] - m[5]) / s;
    q[0] = 0.25 * s;
    q[1] = (m[1] + m[3]) / s;
    q[2] = (m[2] + m[6]) / s;
  } else if (m[4] > m[8]) {
    double s = std::sqrt(1.0 + m[4] - m[0] - m[8]) * 2;
    q[3] = (m[2] - m[6]) / s;
    q[0] = (m[1] + m[3]) / s;
    q[1] = 0.25 * s;
    q[2] = (m[5] + m[7]) / s;
  } else {
    double s = std::sqrt(1.0 + m[8] - m[0] - m[4]) * 2;
    q[3] = (m[3] - m[1]) / s;
    q[0] = (m[2] + m[6]) / s;
    q[1] = (m[5] + m[7]) / s;
    q[2] = 0.25 * s;
  }
}

}  // namespace

RealSenseBagWriter::RealSenseBagWriter(const std::string& path) : RealSenseBagWriter(path, Options()) {}

RealSenseBagWriter::RealSenseBagWriter(const std::string& path, const Options& options)
    : path_(path), options_(options) {
  bag_ = std::make_unique<BagWriter>(path, options.compression);
  RosWriter w;
  w.u32(3);
  bag_->write(bag_->connection("/file_version", kUInt32.type, kUInt32.md5, kUInt32.definition), kStaticTime, w.buf);
  uint32_t info = bag_->connection("/device_0/info", kKeyValue.type, kKeyValue.md5, kKeyValue.definition);
  for (auto& [k, v] : options.device_info) {
    RosWriter kv;
    kv.string(k);
    kv.string(v);
    bag_->write(info, kStaticTime, kv.buf);
  }
}

RealSenseBagWriter::~RealSenseBagWriter() = default;  // an unclosed writer leaves no file (BagWriter's temp name)

int RealSenseBagWriter::add_stream(const RsStreamConfig& s) {
  OMLA_CHECK(bag_ != nullptr, path_, "bag writer is closed");
  OMLA_CHECK(!frames_started_, path_, "declare every stream before the first frame");
  OMLA_CHECK(s.intrinsics.width > 0 && s.intrinsics.height > 0, path_,
             "stream " << s.name << " needs intrinsics width and height");
  OMLA_CHECK(s.encoding == "rgb8" || s.encoding == "mono16", path_,
             "the writer writes rgb8 colour and mono16 depth, not " << s.encoding);
  const std::string sensor = "/device_0/sensor_" + std::to_string(s.sensor);
  const std::string prefix = sensor + "/" + s.name + "_" + std::to_string(s.index);
  if (!sensor_info_written_[s.sensor]) {
    RosWriter kv;
    kv.string("Name");
    kv.string(s.encoding == "mono16" ? "Stereo Module" : "RGB Camera");
    bag_->write(bag_->connection(sensor + "/info", kKeyValue.type, kKeyValue.md5, kKeyValue.definition), kStaticTime,
                kv.buf);
    sensor_info_written_[s.sensor] = true;
  }
  {
    RosWriter w;
    w.u32(s.fps);
    w.string(s.encoding);
    w.u8(1);
    bag_->write(bag_->connection(prefix + "/info", kStreamInfo.type, kStreamInfo.md5, kStreamInfo.definition),
                kStaticTime, w.buf);
  }
  {
    const RsIntrinsics& k = s.intrinsics;
    RosWriter w;
    w.u32(0);
    w.time({0, 0});
    w.string("");
    w.u32(uint32_t(k.height));
    w.u32(uint32_t(k.width));
    w.string(k.model.empty() ? "Brown Conrady" : k.model);
    std::vector<double> d = k.coeffs;
    d.resize(5, 0.0);
    w.u32(uint32_t(d.size()));
    for (double x : d) w.f64(x);
    double K[9] = {k.fx, 0, k.ppx, 0, k.fy, k.ppy, 0, 0, 1};
    for (double x : K) w.f64(x);
    for (int i = 0; i < 9; ++i) w.f64(0);   // R
    for (int i = 0; i < 12; ++i) w.f64(0);  // P
    w.u32(0);
    w.u32(0);
    for (int i = 0; i < 4; ++i) w.u32(0);  // roi
    w.u8(0);
    bag_->write(bag_->connection(prefix + "/info/camera_info", kCameraInfo.type, kCameraInfo.md5, kCameraInfoDef),
                kStaticTime, w.buf);
  }
  if (s.depth_units > 0) {
    RosWriter w;
    w.f32(s.depth_units);
    bag_->write(
        bag_->connection(sensor + "/option/Depth Units/value", kFloat32.type, kFloat32.md5, kFloat32.definition),
        kStaticTime, w.buf);
    RosWriter d;
    d.string("Number of meters represented by a single depth unit");
    bag_->write(
        bag_->connection(sensor + "/option/Depth Units/description", kString.type, kString.md5, kString.definition),
        kStaticTime, d.buf);
  }
  {
    RosWriter w;
    for (double x : s.to_reference.translation) w.f64(x);
    double q[4];
    to_quaternion(s.to_reference.rotation, q);
    for (double x : q) w.f64(x);
    bag_->write(bag_->connection(prefix + "/tf/0", kTransform.type, kTransform.md5, kTransform.definition), kStaticTime,
                w.buf);
  }
  streams_.push_back(s);
  image_conn_.push_back(bag_->connection(prefix + "/image/data", kImage.type, kImage.md5, kImageDef));
  meta_conn_.push_back(
      bag_->connection(prefix + "/image/metadata", kKeyValue.type, kKeyValue.md5, kKeyValue.definition));
  return int(streams_.size()) - 1;
}

void RealSenseBagWriter::write_image(int stream, double timestamp, int64_t frame_number, const void* data, size_t bytes,
                                     uint32_t step) {
  OMLA_CHECK(bag_ != nullptr, path_, "bag writer is closed");
  OMLA_CHECK(stream >= 0 && size_t(stream) < streams_.size(), path_, "unknown stream " << stream);
  frames_started_ = true;
  const RsStreamConfig& s = streams_[size_t(stream)];
  RosTime t = RosTime::from_seconds(timestamp);
  RosWriter w;
  w.buf.reserve(bytes + 64);
  w.u32(uint32_t(frame_number));
  w.time(t);
  w.string("0");
  w.u32(uint32_t(s.intrinsics.height));
  w.u32(uint32_t(s.intrinsics.width));
  w.string(s.encoding);
  w.u8(0);
  w.u32(step);
  w.bytes(data, bytes);
  bag_->write(image_conn_[size_t(stream)], t, w.buf);
  auto meta = [&](const std::string& k, const std::string& v) {
    RosWriter kv;
    kv.string(k);
    kv.string(v);
    bag_->write(meta_conn_[size_t(stream)], t, kv.buf);
  };
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.6f", timestamp * 1e3);
  meta("system_time", buf);
  meta("timestamp_domain", "System Time");
  meta("Frame Counter", std::to_string(frame_number));
}

void RealSenseBagWriter::write_color(int stream, double timestamp, int64_t frame_number, const uint8_t* rgb) {
  OMLA_CHECK(stream >= 0 && size_t(stream) < streams_.size() && streams_[size_t(stream)].encoding == "rgb8", path_,
             "stream " << stream << " is not an rgb8 colour stream");
  const auto& k = streams_[size_t(stream)].intrinsics;
  write_image(stream, timestamp, frame_number, rgb, size_t(k.width) * size_t(k.height) * 3, uint32_t(k.width * 3));
}

void RealSenseBagWriter::write_depth(int stream, double timestamp, int64_t frame_number, const uint16_t* depth) {
  OMLA_CHECK(stream >= 0 && size_t(stream) < streams_.size() && streams_[size_t(stream)].encoding == "mono16", path_,
             "stream " << stream << " is not a mono16 depth stream");
  const auto& k = streams_[size_t(stream)].intrinsics;
  write_image(stream, timestamp, frame_number, depth, size_t(k.width) * size_t(k.height) * 2, uint32_t(k.width * 2));
}

void RealSenseBagWriter::close() {
  if (!bag_) return;
  bag_->close();
  bag_.reset();
}

}  // namespace omla::record
