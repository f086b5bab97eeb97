#include "ingest/realsense_ingest.h"

#include <pcl/filters/crop_box.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <mutex>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>

#include "core/check.h"
#include "core/file_io.h"
#include "core/progress.h"
#include "core/sha256.h"
#include "core/thread_pool.h"
#include "core/version.h"
#include "formats/episode_writer.h"
#include "formats/image_preprocess.h"
#include "ingest/new_store_guard.h"

namespace fs = std::filesystem;

namespace omla::ingest {

namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

void transform(const record::RsExtrinsics& e, const float p[3], float out[3]) {
  for (int i = 0; i < 3; ++i)
    out[i] = float(e.rotation[size_t(i * 3)] * p[0] + e.rotation[size_t(i * 3 + 1)] * p[1] +
                   e.rotation[size_t(i * 3 + 2)] * p[2] + e.translation[size_t(i)]);
}

// Pixel -> point at depth z (distortion: none and Brown-Conrady with zero coefficients are exact;
// other models are treated as pinhole, as librealsense does for depth of D400 cameras).
inline void deproject(const record::RsIntrinsics& k, float u, float v, float z, float p[3]) {
  p[0] = float((u - k.ppx) / k.fx) * z;
  p[1] = float((v - k.ppy) / k.fy) * z;
  p[2] = z;
}
inline void project(const record::RsIntrinsics& k, const float p[3], float& u, float& v) {
  u = float(p[0] / p[2] * k.fx + k.ppx);
  v = float(p[1] / p[2] * k.fy + k.ppy);
}

struct Camera {
  std::string name;
  size_t rec = 0;  // index into the episode's recordings
  const record::RsStream* color = nullptr;
  const record::RsStream* depth = nullptr;
  record::RsExtrinsics depth_to_color;
  std::vector<size_t> color_frame, depth_frame;  // (T,) chosen frame per step
};

double frame_time(const record::RsFrame& f, const std::string& clock) {
  if (clock == "bag") return f.bag_time;
  if (clock == "system") return f.system_time;
  return f.timestamp;
}

// Nearest frame of `s` for every step; refuses steps farther than the tolerance, naming where.
std::vector<size_t> match_frames(const record::RsRecording& rec, const record::RsStream& s,
                                 const std::vector<double>& steps, const RealSenseOptions& o,
                                 RealSenseEpisodeReport& rep, size_t cam, bool count_stats) {
  const std::string subject = rec.path + ": " + s.prefix + "/image/data";
  OMLA_CHECK(!s.frames.empty(), subject, "the stream has no frames");
  std::vector<double> ft(s.frames.size());
  for (size_t i = 0; i < ft.size(); ++i) {
    ft[i] = frame_time(s.frames[i], o.clock);
    OMLA_CHECK(ft[i] >= 0, subject,
               "frame " << i << " has no '" << o.clock << "' time (metadata system_time missing?)");
  }
  std::vector<size_t> out(steps.size());
  int64_t bad = 0, first_bad = -1;
  double worst = 0;
  for (size_t k = 0; k < steps.size(); ++k) {
    auto it = std::lower_bound(ft.begin(), ft.end(), steps[k]);
    size_t j = size_t(it - ft.begin());
    if (j == ft.size() || (j > 0 && std::abs(ft[j - 1] - steps[k]) <= std::abs(ft[j] - steps[k])))
      j = j - (j > 0 ? 1 : 0);
    if (j >= ft.size()) j = ft.size() - 1;
    double gap = std::abs(ft[j] - steps[k]);
    if (gap > o.tolerance) {
      if (first_bad < 0) first_bad = int64_t(k);
      bad++;
      worst = std::max(worst, gap);
    }
    rep.max_gap = std::max(rep.max_gap, gap);
    out[k] = j;
  }
  OMLA_CHECK(bad == 0, subject,
             "episode refused: " << bad << " of " << steps.size() << " steps have no frame within " << o.tolerance
                                 << " s; first at step " << first_bad << " (t=" << steps[size_t(first_bad)]
                                 << " s, nearest frame " << worst << " s away at worst; frames span " << ft.front()
                                 << ".." << ft.back() << " s, clock '" << o.clock
                                 << "'; check --time-offset/--clock or raise --tolerance)");
  if (count_stats) {
    int64_t rep_n = 0, drop = 0, used = 1;
    for (size_t k = 1; k < out.size(); ++k) {
      if (out[k] == out[k - 1]) rep_n++;
      else used++;
    }
    for (size_t j = out.front() + 1; j <= out.back(); ++j) {
      int64_t d = s.frames[j].frame_number - s.frames[j - 1].frame_number;
      if (d > 1) drop += d - 1;
    }
    rep.repeated[cam] = rep_n;
    rep.dropped[cam] = drop;
    rep.unused[cam] = int64_t(out.back() - out.front() + 1) - used;
  }
  return out;
}

}  // namespace

std::vector<uint16_t> align_depth_to_color(const std::vector<uint16_t>& depth, const record::RsIntrinsics& di,
                                           const record::RsIntrinsics& ci, const record::RsExtrinsics& d2c,
                                           float units) {
  const int DW = di.width, DH = di.height, CW = ci.width, CH = ci.height;
  std::vector<uint16_t> out(size_t(CW) * size_t(CH), 0);
  for (int v = 0; v < DH; ++v)
    for (int u = 0; u < DW; ++u) {
      uint16_t d = depth[size_t(v) * size_t(DW) + size_t(u)];
      if (d == 0) continue;
      float z = float(d) * units;
      // the depth pixel's footprint: its two opposite corners, projected into the colour image
      float p0[3], p1[3], q0[3], q1[3];
      deproject(di, float(u) - 0.5f, float(v) - 0.5f, z, p0);
      deproject(di, float(u) + 0.5f, float(v) + 0.5f, z, p1);
      transform(d2c, p0, q0);
      transform(d2c, p1, q1);
      if (q0[2] <= 0 || q1[2] <= 0) continue;
      float cu0, cv0, cu1, cv1;
      project(ci, q0, cu0, cv0);
      project(ci, q1, cu1, cv1);
      int x0 = std::max(0, int(std::lround(std::min(cu0, cu1) + 0.5f))),
          x1 = std::min(CW - 1, int(std::lround(std::max(cu0, cu1) - 0.5f)));
      int y0 = std::max(0, int(std::lround(std::min(cv0, cv1) + 0.5f))),
          y1 = std::min(CH - 1, int(std::lround(std::max(cv0, cv1) - 0.5f)));
      float zc = 0.5f * (q0[2] + q1[2]);
      uint16_t dc = uint16_t(std::min(65535.f, std::max(1.f, std::round(zc / units))));
      for (int y = y0; y <= y1; ++y)
        for (int x = x0; x <= x1; ++x) {
          uint16_t& o = out[size_t(y) * size_t(CW) + size_t(x)];
          if (o == 0 || dc < o) o = dc;  // nearest surface wins
        }
    }
  return out;
}

std::vector<float> depth_point_cloud(const std::vector<uint16_t>& depth, const record::RsIntrinsics& di,
                                     const record::RsExtrinsics& d2c, float units, const std::array<float, 6>& crop,
                                     float voxel) {
  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>);
  cloud->reserve(depth.size());
  for (int v = 0; v < di.height; ++v)
    for (int u = 0; u < di.width; ++u) {
      uint16_t d = depth[size_t(v) * size_t(di.width) + size_t(u)];
      if (d == 0) continue;
      float p[3], q[3];
      deproject(di, float(u), float(v), float(d) * units, p);
      transform(d2c, p, q);
      cloud->push_back(pcl::PointXYZ(q[0], q[1], q[2]));
    }
  pcl::PointCloud<pcl::PointXYZ>::Ptr cropped(new pcl::PointCloud<pcl::PointXYZ>);
  pcl::CropBox<pcl::PointXYZ> box;
  box.setMin(Eigen::Vector4f(crop[0], crop[1], crop[2], 1.f));
  box.setMax(Eigen::Vector4f(crop[3], crop[4], crop[5], 1.f));
  box.setInputCloud(cloud);
  box.filter(*cropped);
  pcl::PointCloud<pcl::PointXYZ> down;
  if (voxel > 0 && !cropped->empty()) {
    pcl::VoxelGrid<pcl::PointXYZ> grid;
    grid.setLeafSize(voxel, voxel, voxel);
    grid.setInputCloud(cropped);
    grid.filter(down);
  } else {
    down = *cropped;
  }
  std::vector<float> out;
  out.reserve(down.size() * 3);
  for (auto& p : down) {
    out.push_back(p.x);
    out.push_back(p.y);
    out.push_back(p.z);
  }
  return out;
}

RealSenseReport ingest_realsense(const std::vector<std::string>& bags, const std::vector<std::string>& logs,
                                 const std::string& out, const RealSenseOptions& o) {
  RealSenseReport report;
  OMLA_CHECK(!bags.empty(), "bags", "no .bag files given");
  OMLA_CHECK(!logs.empty(), "--robot-log", "a robot log per episode is required");
  OMLA_CHECK(
      logs.size() == bags.size() || logs.size() == 1, "--robot-log",
      logs.size() << " robot logs for " << bags.size()
                  << " bags: give one log per bag (one episode each) or one log (the bags are cameras of one episode)");
  OMLA_CHECK(!o.task.empty(), "--task", "give the episodes' language instruction");
  OMLA_CHECK(o.tolerance > 0, "--tolerance", "must be positive");
  OMLA_CHECK(o.clock == "stamp" || o.clock == "system" || o.clock == "bag", "--clock", "must be stamp, system or bag");
  OMLA_CHECK(o.image_width > 0, "--image-width", "must be positive, got " << o.image_width);
  OMLA_CHECK(o.image_height > 0, "--image-height", "must be positive, got " << o.image_height);
  auto img_codec = formats::Compressor::parse(o.image_codec, "--image-codec");
  auto low_codec = formats::Compressor::parse(o.lowdim_codec, "--lowdim-codec");
  std::vector<std::vector<std::string>> groups;
  if (logs.size() == bags.size())
    for (auto& b : bags) groups.push_back({b});
  else groups.push_back(bags);

  std::unique_ptr<formats::EpisodeWriter> writer;
  NewStoreGuard guard(out, writer);
  if (path_exists(out + "/.zgroup")) writer = formats::EpisodeWriter::open(out);
  Progress progress("realsense", int64_t(groups.size()), "episodes");
  for (size_t g = 0; g < groups.size(); ++g) {
    RealSenseEpisodeReport rep;
    rep.log = logs[g];
    for (auto& b : groups[g]) rep.bag += (rep.bag.empty() ? "" : ",") + b;
    // the source: all its files' hashes
    nlohmann::json files = nlohmann::json::array();
    std::string combined;
    for (auto& p : groups[g]) {
      std::string h = sha256_file(p);
      combined += h;
      files.push_back({{"path", fs::absolute(p).string()}, {"size", file_size(p)}, {"sha256", h}, {"kind", "bag"}});
    }
    std::string lh = sha256_file(logs[g]);
    combined += lh;
    files.push_back({{"path", fs::absolute(logs[g]).string()},
                     {"size", file_size(logs[g])},
                     {"sha256", lh},
                     {"kind", "robot_log"}});
    std::string sha = sha256_hex(combined);
    if (writer && writer->find_source(sha)) {
      rep.skipped = true;
      report.episodes.push_back(rep);
      progress.advance();
      continue;
    }
    auto t_read = Clock::now();
    std::vector<record::RsRecording> recs;
    for (auto& p : groups[g]) recs.push_back(record::read_realsense_bag(p));
    record::RobotLog log = record::read_robot_log(logs[g], o.mapping);
    report.timings.read += since(t_read);
    std::vector<double> steps(log.t.size());
    for (size_t k = 0; k < steps.size(); ++k) steps[k] = log.t[k] + o.time_offset;
    const int64_t T = log.steps();
    OMLA_CHECK(T >= 1, logs[g], "the robot log has no steps");
    // cameras: every device with a colour stream, in bag order
    std::vector<Camera> cams;
    for (size_t r = 0; r < recs.size(); ++r) {
      std::vector<int> devices;
      for (auto& s : recs[r].streams)
        if (std::find(devices.begin(), devices.end(), s.device) == devices.end()) devices.push_back(s.device);
      std::sort(devices.begin(), devices.end());
      bool any = false;
      for (int d : devices) {
        const record::RsStream* c = recs[r].find("Color", d);
        if (!c) continue;
        any = true;
        Camera cam;
        cam.rec = r;
        cam.color = c;
        size_t i = cams.size();
        cam.name = i < o.cameras.size() ? o.cameras[i] : (i == 0 ? "agentview" : "cam" + std::to_string(i));
        const std::string where = recs[r].path + ": " + c->prefix;
        OMLA_CHECK(c->has_intrinsics, where + "/info/camera_info", "colour stream has no camera_info");
        if (o.depth || o.point_cloud) {
          cam.depth = recs[r].find("Depth", d);
          OMLA_CHECK(cam.depth != nullptr, recs[r].path,
                     "device " << d << " has no depth stream (topic /device_" << d
                               << "/sensor_<s>/Depth_0/image/data); use --no-depth"
                               << (o.point_cloud ? " --no-point-cloud" : ""));
          const std::string dw = recs[r].path + ": " + cam.depth->prefix;
          OMLA_CHECK(cam.depth->has_intrinsics, dw + "/info/camera_info", "depth stream has no camera_info");
          OMLA_CHECK(cam.depth->depth_units > 0, recs[r].path,
                     "depth stream " << cam.depth->prefix << " has no 'Depth Units' option");
          // tf/<ref>: stream -> reference; depth -> colour = (colour -> ref)^-1 after (depth -> ref)
          record::RsExtrinsics d2r = cam.depth->to_reference, c2r = cam.color->to_reference;
          if (o.invert_extrinsics) {
            d2r = d2r.inverse();
            c2r = c2r.inverse();
          }
          cam.depth_to_color = d2r.then(c2r.inverse());
        }
        cams.push_back(cam);
      }
      OMLA_CHECK(any, recs[r].path, "the bag has no colour stream (topic /device_<d>/sensor_<s>/Color_0/image/data)");
    }
    OMLA_CHECK(o.cameras.size() <= cams.size(), "--cameras",
               o.cameras.size() << " camera names for " << cams.size()
                                << " camera(s) in the recording: name each camera once");
    rep.dropped.assign(cams.size(), 0);
    rep.repeated.assign(cams.size(), 0);
    rep.unused.assign(cams.size(), 0);
    for (size_t c = 0; c < cams.size(); ++c) {
      cams[c].color_frame = match_frames(recs[cams[c].rec], *cams[c].color, steps, o, rep, c, true);
      if (cams[c].depth) cams[c].depth_frame = match_frames(recs[cams[c].rec], *cams[c].depth, steps, o, rep, c, false);
    }
    // the spec
    const int W = o.image_width, H = o.image_height;
    double fps = o.fps;
    if (fps <= 0) {
      std::vector<double> dt;
      for (size_t k = 1; k < steps.size(); ++k) dt.push_back(steps[k] - steps[k - 1]);
      if (dt.empty()) fps = 10;
      else {
        std::nth_element(dt.begin(), dt.begin() + long(dt.size() / 2), dt.end());
        fps = std::round(1.0 / dt[dt.size() / 2] * 1000.0) / 1000.0;
      }
    }
    formats::StoreSpec spec;
    spec.fps = fps;
    for (auto& c : cams) {
      spec.features.push_back(
          {"observation.images." + c.name, formats::dtype_u8(), {H, W, 3}, {"height", "width", "channel"}, img_codec});
      if (o.depth)
        spec.features.push_back(
            {"observation.depth." + c.name, formats::dtype_u16(), {H, W}, {"height", "width"}, img_codec});
      if (o.point_cloud)
        spec.features.push_back(
            {"observation.pointcloud." + c.name, formats::dtype_f32(), {3}, {"x", "y", "z"}, low_codec, 0, true});
    }
    spec.features.push_back(
        {"observation.state.joint", formats::dtype_f32(), {log.joint_dim}, log.joint_columns, low_codec});
    spec.features.push_back(
        {"observation.state.gripper", formats::dtype_f32(), {log.gripper_dim}, log.gripper_columns, low_codec});
    if (log.ee_dim > 0)
      spec.features.push_back({"observation.state.ee", formats::dtype_f32(), {log.ee_dim}, log.ee_columns, low_codec});
    spec.features.push_back({"action", formats::dtype_f32(), {log.action_dim}, log.action_columns, low_codec});
    if (!writer) writer = formats::EpisodeWriter::open_or_create(out, spec);
    for (auto& f : spec.features) {
      const auto* have = writer->spec().find(f.key);
      OMLA_CHECK(
          have != nullptr, rep.bag,
          "the store has no feature '" << f.key << "' (field " << f.key << "): write this recording to another store");
      OMLA_CHECK(have->shape == f.shape && have->dtype == f.dtype, rep.bag,
                 "field " << f.key << " has another shape than the store's");
    }
    OMLA_CHECK(writer->spec().features.size() == spec.features.size(), rep.bag,
               "the store has features this recording does not provide (other cameras, depth or point cloud settings)");

    // per step: decode, align, resize, point cloud (steps in parallel)
    std::vector<std::vector<uint8_t>> color(cams.size(), std::vector<uint8_t>(size_t(T) * size_t(H) * size_t(W) * 3));
    std::vector<std::vector<uint16_t>> depth(cams.size());
    std::vector<std::vector<std::vector<float>>> clouds(cams.size(), std::vector<std::vector<float>>(size_t(T)));
    if (o.depth)
      for (auto& d : depth) d.assign(size_t(T) * size_t(H) * size_t(W), 0);
    std::mutex tm;
    parallel_for(0, T, std::max(1, o.threads), [&](int64_t k) {
      RealSenseTimings local;
      for (size_t c = 0; c < cams.size(); ++c) {
        const Camera& cam = cams[c];
        const record::RsRecording& rec = recs[cam.rec];
        auto t0 = Clock::now();
        record::RsImage ci = record::decode_frame(rec, *cam.color, cam.color_frame[size_t(k)]);
        OMLA_CHECK(ci.channels == 3, rec.path + ": " + cam.color->prefix, "not a colour stream");
        record::RsImage di;
        if (cam.depth) {
          di = record::decode_frame(rec, *cam.depth, cam.depth_frame[size_t(k)]);
          OMLA_CHECK(di.channels == 1, rec.path + ": " + cam.depth->prefix + "/image/data",
                     "unsupported depth encoding '" << di.encoding << "' (mono16 expected)");
          OMLA_CHECK(di.width == cam.depth->intrinsics.width && di.height == cam.depth->intrinsics.height,
                     rec.path + ": " + cam.depth->prefix, "depth frame size differs from its camera_info");
        }
        local.decode += since(t0);
        t0 = Clock::now();
        formats::preprocess_frame(ci.rgb.data(), ci.height, ci.width, 3,
                                  color[c].data() + size_t(k) * size_t(H) * size_t(W) * 3, H, W);
        local.resize += since(t0);
        if (o.depth) {
          t0 = Clock::now();
          record::RsIntrinsics cint = cam.color->intrinsics;
          cint.width = ci.width;
          cint.height = ci.height;
          auto aligned =
              align_depth_to_color(di.depth, cam.depth->intrinsics, cint, cam.depth_to_color, cam.depth->depth_units);
          local.align += since(t0);
          t0 = Clock::now();
          cv::Mat a(ci.height, ci.width, CV_16UC1, aligned.data());
          cv::Mat ad(H, W, CV_16UC1, depth[c].data() + size_t(k) * size_t(H) * size_t(W));
          cv::resize(a, ad, cv::Size(W, H), 0, 0, cv::INTER_NEAREST);
          local.resize += since(t0);
        }
        if (o.point_cloud) {
          t0 = Clock::now();
          clouds[c][size_t(k)] = depth_point_cloud(di.depth, cam.depth->intrinsics, cam.depth_to_color,
                                                   cam.depth->depth_units, o.crop, o.voxel);
          local.point_cloud += since(t0);
        }
        local.frames++;
      }
      std::lock_guard<std::mutex> l(tm);
      report.timings.decode += local.decode;
      report.timings.align += local.align;
      report.timings.resize += local.resize;
      report.timings.point_cloud += local.point_cloud;
      report.timings.frames += local.frames;
    });

    auto t_write = Clock::now();
    try {
      int64_t task = writer->add_task(o.task);
      nlohmann::json devices = nlohmann::json::array();
      for (auto& r : recs) devices.push_back(r.device_json());
      nlohmann::json prov = {{"path", files[0]["path"]},
                             {"files", files},
                             {"sha256", sha},
                             {"size", files[0]["size"]},
                             {"converter", "omla ingest realsense"},
                             {"converter_version", omla::version()},
                             {"task", task},
                             {"devices", devices},
                             {"clock", o.clock},
                             {"time_offset", o.time_offset}};
      int64_t source = writer->add_source(prov);
      formats::EpisodeData ep(T);
      ep.task = task;
      ep.source = source;
      std::vector<double> ts(static_cast<size_t>(T));
      for (int64_t k = 0; k < T; ++k) ts[size_t(k)] = steps[size_t(k)] - steps[0];
      ep.set("timestamp", ts);
      std::vector<std::vector<float>> cloud_values(cams.size());
      std::vector<std::vector<int64_t>> cloud_counts(cams.size());
      nlohmann::json cam_meta = writer->metadata("realsense");
      if (!cam_meta.is_object()) cam_meta = nlohmann::json::object();
      for (size_t c = 0; c < cams.size(); ++c) {
        const Camera& cam = cams[c];
        ep.set("observation.images." + cam.name, color[c]);
        if (o.depth) ep.set("observation.depth." + cam.name, depth[c]);
        if (o.point_cloud) {
          for (auto& p : clouds[c]) {
            cloud_values[c].insert(cloud_values[c].end(), p.begin(), p.end());
            cloud_counts[c].push_back(int64_t(p.size() / 3));
          }
          ep.set_ragged("observation.pointcloud." + cam.name, cloud_values[c].data(), cloud_values[c].size() * 4,
                        cloud_counts[c]);
        }
        // camera metadata: raw and training-resolution intrinsics, extrinsics, depth unit, device
        const record::RsIntrinsics& ci = cam.color->intrinsics;
        record::RsIntrinsics scaled = ci;
        scaled.width = W;
        scaled.height = H;
        scaled.fx = ci.fx * W / ci.width;
        scaled.fy = ci.fy * H / ci.height;
        scaled.ppx = (ci.ppx + 0.5) * W / ci.width - 0.5;
        scaled.ppy = (ci.ppy + 0.5) * H / ci.height - 0.5;
        nlohmann::json m = {{"bag", recs[cam.rec].path},
                            {"color_topic", cam.color->prefix},
                            {"color_intrinsics", ci.to_json()},
                            {"intrinsics", scaled.to_json()},
                            {"device", recs[cam.rec].device_info.count(cam.color->device)
                                           ? nlohmann::json(recs[cam.rec].device_info.at(cam.color->device))
                                           : nlohmann::json::object()},
                            {"color_to_reference", cam.color->to_reference.to_json()}};
        if (cam.depth) {
          m["depth_topic"] = cam.depth->prefix;
          m["depth_intrinsics"] = cam.depth->intrinsics.to_json();
          m["depth_to_color"] = cam.depth_to_color.to_json();
          m["depth_to_reference"] = cam.depth->to_reference.to_json();
          m["depth_unit_m"] = cam.depth->depth_units;
          m["depth_aligned_to"] = "color";
        }
        if (o.point_cloud)
          m["point_cloud"] = {{"frame", "color camera"},
                              {"voxel_m", o.voxel},
                              {"crop_min", {o.crop[0], o.crop[1], o.crop[2]}},
                              {"crop_max", {o.crop[3], o.crop[4], o.crop[5]}}};
        cam_meta["cameras"][cam.name] = m;
        cam_meta["sources"][sha] = {
            {"dropped", rep.dropped[c]}, {"repeated", rep.repeated[c]}, {"unused", rep.unused[c]}};
      }
      ep.set("observation.state.joint", log.joint);
      ep.set("observation.state.gripper", log.gripper);
      if (log.ee_dim > 0) ep.set("observation.state.ee", log.ee);
      ep.set("action", log.action);
      writer->append(ep);
      writer->set_metadata("realsense", cam_meta);
      writer->set_metadata("images",
                           {{"convention", "upright"},
                            {"flipped_on_ingest", false},
                            {"interpolation", "area"},
                            {"depth_interpolation", "nearest"},
                            {"depth_dtype", "uint16 depth units (see realsense.cameras.<name>.depth_unit_m)"}});
      writer->commit();
    } catch (...) {
      writer->rollback();
      throw;
    }
    report.timings.write += since(t_write);
    rep.steps = T;
    report.episodes.push_back(rep);
    progress.advance();
  }
  progress.finish();
  return report;
}

}  // namespace omla::ingest
