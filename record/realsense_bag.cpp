#include "record/realsense_bag.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <regex>

#include "core/check.h"

namespace omla::record {

nlohmann::json RsIntrinsics::to_json() const {
  return {{"width", width}, {"height", height}, {"fx", fx},       {"fy", fy},
          {"ppx", ppx},     {"ppy", ppy},       {"model", model}, {"coeffs", coeffs}};
}

RsExtrinsics RsExtrinsics::inverse() const {
  RsExtrinsics r;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) r.rotation[size_t(i * 3 + j)] = rotation[size_t(j * 3 + i)];
  for (int i = 0; i < 3; ++i) {
    double s = 0;
    for (int j = 0; j < 3; ++j) s += r.rotation[size_t(i * 3 + j)] * translation[size_t(j)];
    r.translation[size_t(i)] = -s;
  }
  return r;
}

RsExtrinsics RsExtrinsics::then(const RsExtrinsics& n) const {
  RsExtrinsics r;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      double s = 0;
      for (int k = 0; k < 3; ++k) s += n.rotation[size_t(i * 3 + k)] * rotation[size_t(k * 3 + j)];
      r.rotation[size_t(i * 3 + j)] = s;
    }
    double s = n.translation[size_t(i)];
    for (int k = 0; k < 3; ++k) s += n.rotation[size_t(i * 3 + k)] * translation[size_t(k)];
    r.translation[size_t(i)] = s;
  }
  return r;
}

RsExtrinsics RsExtrinsics::from_quaternion(const double t[3], double x, double y, double z, double w) {
  RsExtrinsics e;
  double n = std::sqrt(x * x + y * y + z * z + w * w);
  if (n > 0) {
    x /= n;
    y /= n;
    z /= n;
    w /= n;
  } else {
    w = 1;
  }
  e.rotation = {1 - 2 * (y * y + z * z), 2 * (x * y - z * w),     2 * (x * z + y * w),
                2 * (x * y + z * w),     1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
                2 * (x * z - y * w),     2 * (y * z + x * w),     1 - 2 * (x * x + y * y)};
  e.translation = {t[0], t[1], t[2]};
  return e;
}

nlohmann::json RsExtrinsics::to_json() const { return {{"rotation", rotation}, {"translation", translation}}; }

const RsStream* RsRecording::find(const std::string& name, int device) const {
  for (auto& s : streams)
    if (s.name == name && (device < 0 || s.device == device)) return &s;
  return nullptr;
}

nlohmann::json RsRecording::device_json() const {
  nlohmann::json j;
  j["file_version"] = file_version;
  nlohmann::json devs = nlohmann::json::object();
  for (auto& [d, info] : device_info) devs[std::to_string(d)] = info;
  j["devices"] = devs;
  j["sensors"] = sensor_names;
  j["options"] = options;
  nlohmann::json ss = nlohmann::json::array();
  for (auto& s : streams) {
    nlohmann::json o = {{"topic", s.prefix},      {"device", s.device},       {"sensor", s.sensor},
                        {"name", s.name},         {"index", s.index},         {"fps", s.fps},
                        {"encoding", s.encoding}, {"frames", s.frames.size()}};
    if (s.has_intrinsics) o["intrinsics"] = s.intrinsics.to_json();
    if (s.has_extrinsics) {
      o["to_reference"] = s.to_reference.to_json();
      o["extrinsics_reference"] = s.extrinsics_reference;
    }
    if (s.depth_units > 0) o["depth_units"] = s.depth_units;
    ss.push_back(o);
  }
  j["streams"] = ss;
  return j;
}

namespace {

struct ImageHeader {
  uint32_t seq = 0;
  RosTime stamp;
  uint32_t height = 0, width = 0, step = 0;
  std::string encoding;
  uint8_t big_endian = 0;
  const uint8_t* data = nullptr;
  uint32_t size = 0;
};

ImageHeader parse_image(const BagMessage& m, const std::string& subject) {
  RosReader r(m.data.data(), m.data.size(), subject);
  ImageHeader h;
  h.seq = r.u32();
  h.stamp = r.time();
  r.string();  // frame_id
  h.height = r.u32();
  h.width = r.u32();
  h.encoding = r.string();
  h.big_endian = r.u8();
  h.step = r.u32();
  h.data = r.bytes(&h.size);
  // newer recorders append a float32 depth_units; anything else is malformed
  OMLA_CHECK(r.remaining() == 0 || r.remaining() == 4, subject,
             "image message has " << r.remaining() << " unexpected trailing bytes");
  return h;
}

}  // namespace

RsRecording read_realsense_bag(const std::string& path) {
  RsRecording rec;
  rec.path = path;
  rec.bag = read_bag(path);
  const BagContents& bag = rec.bag;
  static const std::regex stream_re(R"(^/device_(\d+)/sensor_(\d+)/([A-Za-z]+)_(\d+)/(.+)$)");
  static const std::regex tf_re(R"(^tf/(\d+)$)");
  static const std::regex dev_info_re(R"(^/device_(\d+)/info$)");
  static const std::regex sensor_info_re(R"(^(/device_\d+/sensor_\d+)/info$)");
  static const std::regex option_re(R"(^(/device_\d+/sensor_\d+)/option/(.+)/value$)");
  std::map<std::string, size_t> by_prefix;
  auto stream_of = [&](const std::smatch& m) -> RsStream& {
    std::string prefix = "/device_" + m[1].str() + "/sensor_" + m[2].str() + "/" + m[3].str() + "_" + m[4].str();
    auto it = by_prefix.find(prefix);
    if (it != by_prefix.end()) return rec.streams[it->second];
    RsStream s;
    s.prefix = prefix;
    s.device = std::stoi(m[1].str());
    s.sensor = std::stoi(m[2].str());
    s.name = m[3].str();
    s.index = std::stoi(m[4].str());
    by_prefix[prefix] = rec.streams.size();
    rec.streams.push_back(s);
    return rec.streams.back();
  };
  // metadata messages by (stream, bag time) -> key/value, matched to frames afterwards
  std::map<std::pair<std::string, uint64_t>, std::map<std::string, std::string>> frame_meta;
  for (size_t mi = 0; mi < bag.messages.size(); ++mi) {
    const BagMessage& msg = bag.messages[mi];
    const BagConnection& c = bag.connections.at(msg.conn);
    const std::string subject = path + ": " + c.topic;
    RosReader r(msg.data.data(), msg.data.size(), subject);
    std::smatch m;
    if (c.topic == "/file_version") {
      rec.file_version = r.u32();
    } else if (std::regex_match(c.topic, m, dev_info_re)) {
      std::string k = r.string();
      rec.device_info[std::stoi(m[1].str())][k] = r.string();
    } else if (std::regex_match(c.topic, m, sensor_info_re)) {
      std::string k = r.string(), v = r.string();
      if (k == "Name") rec.sensor_names[m[1].str()] = v;
    } else if (std::regex_match(c.topic, m, option_re)) {
      rec.options[m[1].str()][m[2].str()] = r.f32();
    } else if (std::regex_match(c.topic, m, stream_re)) {
      std::string rest = m[5].str();
      std::smatch tm;
      if (rest == "info") {
        RsStream& s = stream_of(m);
        s.fps = r.u32();
        s.encoding = r.string();
      } else if (rest == "info/camera_info") {
        RsStream& s = stream_of(m);
        r.u32();
        r.time();
        r.string();
        s.intrinsics.height = int(r.u32());
        s.intrinsics.width = int(r.u32());
        s.intrinsics.model = r.string();
        uint32_t nd = r.u32();
        OMLA_CHECK(nd <= 16, subject, "camera_info has " << nd << " distortion coefficients");
        s.intrinsics.coeffs.resize(nd);
        for (auto& d : s.intrinsics.coeffs) d = r.f64();
        double K[9];
        for (double& k : K) k = r.f64();
        s.intrinsics.fx = K[0];
        s.intrinsics.ppx = K[2];
        s.intrinsics.fy = K[4];
        s.intrinsics.ppy = K[5];
        s.has_intrinsics = true;
      } else if (rest == "image/data") {
        RsStream& s = stream_of(m);
        ImageHeader h = parse_image(msg, subject);
        RsFrame f;
        f.message = mi;
        f.timestamp = h.stamp.seconds();
        f.bag_time = msg.time.seconds();
        f.frame_number = h.seq;
        s.frames.push_back(f);
      } else if (rest == "image/metadata") {
        std::string k = r.string();
        std::string v = r.string();
        frame_meta[{std::string(m[0].str()).substr(0, m[0].str().size() - rest.size() - 1),
                    uint64_t(msg.time.sec) * 1000000000ull + msg.time.nsec}][k] = v;
      } else if (std::regex_match(rest, tm, tf_re)) {
        RsStream& s = stream_of(m);
        double t[3], q[4];
        for (double& x : t) x = r.f64();
        for (double& x : q) x = r.f64();
        s.to_reference = RsExtrinsics::from_quaternion(t, q[0], q[1], q[2], q[3]);
        s.extrinsics_reference = std::stoi(tm[1].str());
        s.has_extrinsics = true;
      }
    }
  }
  for (auto& s : rec.streams) {
    std::string sensor = "/device_" + std::to_string(s.device) + "/sensor_" + std::to_string(s.sensor);
    auto o = rec.options.find(sensor);
    if (o != rec.options.end() && o->second.count("Depth Units")) s.depth_units = o->second["Depth Units"];
    for (auto& f : s.frames) {
      const RosTime& t = bag.messages[f.message].time;
      auto it = frame_meta.find({s.prefix, uint64_t(t.sec) * 1000000000ull + t.nsec});
      if (it == frame_meta.end()) continue;
      auto& kv = it->second;
      try {
        if (kv.count("Frame Counter")) f.frame_number = std::stoll(kv["Frame Counter"]);
        if (kv.count("system_time")) f.system_time = std::stod(kv["system_time"]) * 1e-3;
      } catch (const std::exception&) {
        OMLA_FAIL(path + ": " + s.prefix + "/image/metadata", "unparsable frame metadata value");
      }
    }
    std::stable_sort(s.frames.begin(), s.frames.end(),
                     [](const RsFrame& a, const RsFrame& b) { return a.timestamp < b.timestamp; });
  }
  return rec;
}

RsImage decode_frame(const RsRecording& rec, const RsStream& s, size_t i) {
  OMLA_CHECK(i < s.frames.size(), rec.path + ": " + s.prefix, "frame " << i << " does not exist");
  const std::string subject = rec.path + ": " + s.prefix + "/image/data";
  ImageHeader h = parse_image(rec.bag.messages[s.frames[i].message], subject);
  RsImage img;
  img.width = int(h.width);
  img.height = int(h.height);
  img.encoding = h.encoding;
  img.timestamp = s.frames[i].timestamp;
  const size_t W = h.width, H = h.height, px = W * H;
  OMLA_CHECK(W > 0 && H > 0 && W <= 16384 && H <= 16384, subject, "image has a bad size " << W << "x" << H);
  std::string e = h.encoding;
  auto need = [&](size_t bpp) {
    OMLA_CHECK(h.step >= W * bpp && size_t(h.step) * H <= h.size, subject,
               "frame " << i << ": " << h.size << " data bytes for a " << W << "x" << H << " " << e
                        << " image with step " << h.step);
  };
  if (e == "mono16" || e == "16UC1" || e == "z16" || e == "Z16") {
    need(2);
    img.channels = 1;
    img.depth.resize(px);
    for (size_t y = 0; y < H; ++y) {
      const uint8_t* row = h.data + y * h.step;
      for (size_t x = 0; x < W; ++x) {
        uint16_t v =
            h.big_endian ? uint16_t(row[2 * x] << 8 | row[2 * x + 1]) : uint16_t(row[2 * x] | row[2 * x + 1] << 8);
        img.depth[y * W + x] = v;
      }
    }
    return img;
  }
  int bpp = 0, r = 0, g = 1, b = 2;
  if (e == "rgb8") bpp = 3;
  else if (e == "bgr8") bpp = 3, r = 2, b = 0;
  else if (e == "rgba8") bpp = 4;
  else if (e == "bgra8") bpp = 4, r = 2, b = 0;
  else if (e == "mono8" || e == "y8" || e == "8UC1") bpp = 1, r = g = b = 0;
  OMLA_CHECK(bpp > 0, subject,
             "unsupported image encoding '" << e << "' (colour: rgb8, bgr8, rgba8, bgra8, mono8; depth: mono16)");
  need(size_t(bpp));
  img.channels = 3;
  img.rgb.resize(px * 3);
  for (size_t y = 0; y < H; ++y) {
    const uint8_t* row = h.data + y * h.step;
    uint8_t* out = img.rgb.data() + y * W * 3;
    for (size_t x = 0; x < W; ++x) {
      out[3 * x] = row[x * size_t(bpp) + size_t(r)];
      out[3 * x + 1] = row[x * size_t(bpp) + size_t(g)];
      out[3 * x + 2] = row[x * size_t(bpp) + size_t(b)];
    }
  }
  return img;
}

}  // namespace omla::record
