#include "view/dataset_viewer.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <mutex>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "core/check.h"
#include "core/file_io.h"
#include "core/progress.h"
#include "core/thread_pool.h"
#include "features/cache_reader.h"
#include "formats/episode_store.h"
#include "index/anchor_table.h"
#include "index/features.h"
#include "view/viewer_page.h"

namespace fs = std::filesystem;

namespace omla::view {

namespace {

bool starts_with(const std::string& s, const std::string& p) { return s.rfind(p, 0) == 0; }

// the file-name part of a feature key: observation.images.agentview -> agentview
std::string short_name(const std::string& key) {
  auto dot = key.rfind('.');
  return dot == std::string::npos ? key : key.substr(dot + 1);
}

std::string episode_id(int64_t e) {
  char b[16];
  std::snprintf(b, sizeof b, "e%05lld", static_cast<long long>(e));
  return b;
}

int fourcc_of(const std::string& format) {
  return format == "mp4" ? cv::VideoWriter::fourcc('a', 'v', 'c', '1') : cv::VideoWriter::fourcc('V', 'P', '9', '0');
}

// frames of any size as even-sized BGR images (H.264 needs even sides)
cv::Mat even_sized(const cv::Mat& bgr) {
  int w = bgr.cols + (bgr.cols % 2), h = bgr.rows + (bgr.rows % 2);
  if (w == bgr.cols && h == bgr.rows) return bgr;
  cv::Mat out;
  cv::copyMakeBorder(bgr, out, 0, h - bgr.rows, 0, w - bgr.cols, cv::BORDER_REPLICATE);
  return out;
}

// One camera or depth stream of an episode, written as a video (or frames) plus a poster.
struct Stream {
  std::string key;   // store key
  std::string name;  // camera name
  bool depth = false;
};

// Per-step values of a numeric column as doubles: (steps, row_elements).
std::vector<double> column_values(const formats::EpisodeStore& store, const std::string& key, int64_t row0,
                                  int64_t steps) {
  const auto& a = store.array(key);
  std::vector<uint8_t> raw(size_t(steps) * a.row_bytes());
  a.read_rows(row0, steps, raw.data());
  const auto& dt = a.meta().dtype;
  const size_t n = raw.size() / size_t(dt.size);
  std::vector<double> out(n);
  for (size_t i = 0; i < n; ++i) {
    const uint8_t* p = raw.data() + i * size_t(dt.size);
    double v = 0;
    if (dt.kind == 'f' && dt.size == 4) {
      float f;
      std::memcpy(&f, p, 4);
      v = f;
    } else if (dt.kind == 'f' && dt.size == 8) {
      std::memcpy(&v, p, 8);
    } else if (dt.kind == 'i' && dt.size == 8) {
      int64_t x;
      std::memcpy(&x, p, 8);
      v = double(x);
    } else if (dt.kind == 'i' && dt.size == 4) {
      int32_t x;
      std::memcpy(&x, p, 4);
      v = x;
    } else if (dt.kind == 'u' && dt.size == 2) {
      uint16_t x;
      std::memcpy(&x, p, 2);
      v = x;
    } else if (dt.size == 1) {
      v = dt.kind == 'i' ? double(int8_t(*p)) : double(*p);
    } else v = std::nan("");
    out[i] = v;
  }
  return out;
}

// 4 significant digits keep the page small
nlohmann::json rounded(double v) {
  if (!std::isfinite(v)) return nullptr;
  if (v == 0) return 0;
  double scale = std::pow(10.0, 3 - std::floor(std::log10(std::fabs(v))));
  return std::round(v * scale) / scale;
}

// depth (H, W) uint16 as a turbo colour map over the episode's 2nd..98th percentile; 0 (no depth) is black
cv::Mat depth_colours(const uint16_t* d, int H, int W, double lo, double hi) {
  cv::Mat scaled(H, W, CV_8UC1);
  for (int i = 0; i < H * W; ++i) {
    double t = hi > lo ? (double(d[i]) - lo) / (hi - lo) : 0.5;
    scaled.data[i] = uint8_t(std::clamp(t, 0.0, 1.0) * 254 + 1);
  }
  cv::Mat bgr;
  cv::applyColorMap(scaled, bgr, cv::COLORMAP_TURBO);
  for (int i = 0; i < H * W; ++i)
    if (d[i] == 0) bgr.at<cv::Vec3b>(i / W, i % W) = cv::Vec3b(20, 20, 20);
  return bgr;
}

struct Writer {
  const formats::EpisodeStore& store;
  std::string out;
  std::string format;
  int64_t media = 0;
  std::mutex mutex;

  // writes the frames of one stream; returns its JSON (src, poster or frame pattern, size)
  nlohmann::json write_stream(int64_t e, const Stream& s) {
    const auto& a = store.array(s.key);
    const int64_t row0 = store.episode_start(e), T = store.episode_length(e);
    const int H = int(a.meta().shape[1]), W = int(a.meta().shape[2]);
    std::vector<uint8_t> raw(size_t(T) * a.row_bytes());  // (T, H, W, 3) uint8 or (T, H, W) uint16
    a.read_rows(row0, T, raw.data());
    double lo = 0, hi = 1;
    if (s.depth) {
      std::vector<uint16_t> nz;
      const auto* d = reinterpret_cast<const uint16_t*>(raw.data());
      for (size_t i = 0; i < size_t(T) * H * W; i += 7)
        if (d[i]) nz.push_back(d[i]);
      if (!nz.empty()) {
        std::sort(nz.begin(), nz.end());
        lo = nz[nz.size() * 2 / 100];
        hi = nz[nz.size() * 98 / 100];
      }
    }
    auto frame = [&](int64_t t) {
      if (s.depth)
        return depth_colours(reinterpret_cast<const uint16_t*>(raw.data()) + size_t(t) * H * W, H, W, lo, hi);
      cv::Mat rgb(H, W, CV_8UC3, raw.data() + size_t(t) * a.row_bytes()), bgr;
      cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
      return bgr;
    };
    std::string stem = episode_id(e) + "_" + s.name + (s.depth ? "_depth" : "");
    nlohmann::json j = {{"name", s.name + (s.depth ? " (depth)" : "")}, {"key", s.key}, {"width", W}, {"height", H}};
    int64_t files = 1;
    cv::imwrite(out + "/media/" + stem + ".jpg", frame(T / 2), {cv::IMWRITE_JPEG_QUALITY, 90});
    j["poster"] = "media/" + stem + ".jpg";
    if (format == "frames") {
      make_dirs(out + "/media/" + stem);
      for (int64_t t = 0; t < T; ++t) {
        char name[32];
        std::snprintf(name, sizeof name, "/%05lld.jpg", static_cast<long long>(t));
        cv::imwrite(out + "/media/" + stem + name, frame(t), {cv::IMWRITE_JPEG_QUALITY, 88});
      }
      files += T;
      j["frames"] = "media/" + stem + "/";
    } else {
      std::string file = stem + (format == "mp4" ? ".mp4" : ".webm");
      cv::Mat first = even_sized(frame(0));
      cv::VideoWriter w(out + "/media/" + file, fourcc_of(format), store.fps(), first.size(), true);
      OMLA_CHECK(w.isOpened(), out + "/media/" + file, "OpenCV cannot write this video (try --video frames)");
      for (int64_t t = 0; t < T; ++t) w.write(t ? even_sized(frame(t)) : first);
      w.release();
      files += 1;
      j["src"] = "media/" + file;
    }
    std::lock_guard<std::mutex> lock(mutex);
    media += files;
    return j;
  }
};

// success of an episode when the store records it (a done or success column), else null
nlohmann::json episode_success(const formats::EpisodeStore& store, int64_t e) {
  const int64_t last = store.episode_start(e) + store.episode_length(e) - 1;
  for (const char* key : {"next.success", "success", "done", "next.done"})
    if (store.spec().find(key)) return column_values(store, key, last, 1)[0] != 0;
  return nullptr;
}

}  // namespace

std::string resolve_video_format(const std::string& requested, const std::string& scratch_dir) {
  OMLA_CHECK(requested == "auto" || requested == "mp4" || requested == "webm" || requested == "frames", "--video",
             "unknown video format '" << requested << "'; use auto, mp4, webm or frames");
  if (requested == "frames") return requested;
  auto works = [&](const std::string& format) {
    std::string probe = scratch_dir + "/.probe." + format;
    bool ok = false;
    {
      cv::VideoWriter w(probe, fourcc_of(format), 10, cv::Size(16, 16), true);
      if (w.isOpened()) {
        cv::Mat m(16, 16, CV_8UC3, cv::Scalar(40, 80, 120));
        for (int i = 0; i < 3; ++i) w.write(m);
        w.release();
        ok = path_exists(probe) && file_size(probe) > 0;
      }
    }
    std::error_code ec;
    fs::remove(probe, ec);
    return ok;
  };
  if (requested != "auto") {
    OMLA_CHECK(works(requested), "--video",
               "OpenCV's VideoWriter cannot encode " << requested << " here; use --video frames");
    return requested;
  }
  for (const char* f : {"mp4", "webm"})
    if (works(f)) return f;
  return "frames";
}

ViewerReport write_viewer(const formats::EpisodeStore& store, const std::string& out_dir, const ViewerOptions& o) {
  OMLA_CHECK(!out_dir.empty(), "--out", "name the viewer's folder");
  OMLA_CHECK(o.max_episodes >= 0, "--max-episodes", "must be at least 0");
  OMLA_CHECK(store.num_episodes() > 0, store.path(), "the store has no episodes to view");
  ViewerReport report;
  make_dirs(out_dir);
  std::error_code ec;
  fs::remove_all(out_dir + "/media", ec);
  fs::remove_all(out_dir + "/episodes", ec);
  make_dirs(out_dir + "/media");
  make_dirs(out_dir + "/episodes");
  report.video_format = resolve_video_format(o.video, out_dir);

  // which columns are what
  std::vector<Stream> streams;
  std::vector<std::string> action_keys, proprio_keys, other_keys;
  for (auto& f : store.spec().features) {
    if (f.ragged) continue;
    bool image = f.dtype == formats::dtype_u8() && f.shape.size() == 3 && f.shape[2] == 3;
    bool depth = f.dtype == formats::dtype_u16() && f.shape.size() == 2;
    if (image || depth) {
      streams.push_back({f.key, short_name(f.key), depth});
      continue;
    }
    if (f.row_elements() < 1 || f.row_elements() > 32 || f.dtype.kind == 'b') continue;
    if (f.key == "action") action_keys.push_back(f.key);
    else if (starts_with(f.key, "observation.state")) proprio_keys.push_back(f.key);
    else if (starts_with(f.key, "observation.")) other_keys.push_back(f.key);
  }
  // images first, then depth, each in store order
  std::stable_sort(streams.begin(), streams.end(),
                   [](const Stream& a, const Stream& b) { return !a.depth && b.depth; });

  const int64_t E = o.max_episodes > 0 ? std::min(o.max_episodes, store.num_episodes()) : store.num_episodes();
  if (E < store.num_episodes())
    report.notes.push_back("the first " + std::to_string(E) + " of " + std::to_string(store.num_episodes()) +
                           " episodes have pages (--max-episodes)");

  // anchors: the exact lookup the OMLA sampler uses, over the chosen feature cache
  std::map<int64_t, std::vector<std::pair<int64_t, std::vector<int32_t>>>> anchors;  // episode -> (partner, (T,) steps)
  auto caches = features::list_caches(store);
  if (!caches.empty() || !o.encoder.empty()) {
    report.anchors_from =
        features::resolve_cache(store, o.encoder.empty() && caches.size() > 1 ? caches.front() : o.encoder);
    if (caches.size() > 1 && o.encoder.empty())
      report.notes.push_back("anchors from feature cache " + report.anchors_from + " (" +
                             std::to_string(caches.size()) + " caches; --features-id picks one)");
    auto features = std::make_shared<index::FeatureMatrix>(index::load_features(store, report.anchors_from, o.threads));
    for (int64_t task = 0; task < int64_t(store.tasks().size()); ++task) {
      std::vector<int64_t> shown;
      for (auto e : store.episodes_of_task(task))
        if (e < E) shown.push_back(e);
      if (shown.size() < 2) continue;
      auto table = index::AnchorTable::for_task(store, features, task);
      for (size_t k = 0; k < shown.size(); ++k)
        for (int p = 1; p <= o.anchor_partners && p < int(shown.size()); ++p) {
          int64_t j = shown[k], i = shown[(k + size_t(p)) % shown.size()];
          const int32_t* m = table->anchors(j, i);
          anchors[j].emplace_back(i, std::vector<int32_t>(m, m + store.episode_length(j)));
        }
    }
  } else {
    report.notes.push_back("no feature cache in the store: no anchors (run omla features first to see them)");
  }

  auto sources = store.attrs().value("sources", nlohmann::json::array());
  nlohmann::json index = nlohmann::json::array();
  for (int64_t e = 0; e < E; ++e) {
    int64_t src = store.episode_source(e);
    std::string source = "-";
    if (src >= 0 && src < int64_t(sources.size()))
      source = fs::path(sources[size_t(src)].value("path", std::string("-"))).filename().string();
    index.push_back({{"episode", e},
                     {"task", store.episode_task(e)},
                     {"length", store.episode_length(e)},
                     {"source", source},
                     {"success", episode_success(store, e)},
                     {"anchors", anchors.count(e) > 0}});
  }

  Writer writer{store, out_dir, report.video_format};
  Progress progress("view", E, "episodes");
  parallel_for(0, E, std::max(1, o.threads), [&](int64_t e) {
    const int64_t row0 = store.episode_start(e), T = store.episode_length(e);
    nlohmann::json ep = {{"episode", e}, {"task", store.episode_task(e)}, {"length", T}};
    nlohmann::json cams = nlohmann::json::array();
    for (auto& s : streams) cams.push_back(writer.write_stream(e, s));
    ep["streams"] = cams;
    auto series = [&](const std::vector<std::string>& keys) {
      nlohmann::json plots = nlohmann::json::array();
      for (auto& key : keys) {
        const auto* f = store.spec().find(key);
        const int64_t D = f->row_elements();
        auto v = column_values(store, key, row0, T);
        nlohmann::json dims = nlohmann::json::array();
        for (int64_t d = 0; d < D; ++d) {
          nlohmann::json line = nlohmann::json::array();
          for (int64_t t = 0; t < T; ++t) line.push_back(rounded(v[size_t(t * D + d)]));
          dims.push_back(line);
        }
        nlohmann::json names = nlohmann::json::array();
        for (int64_t d = 0; d < D; ++d)
          names.push_back(d < int64_t(f->names.size()) ? f->names[size_t(d)] : key + "[" + std::to_string(d) + "]");
        plots.push_back({{"key", key}, {"names", names}, {"values", dims}});
      }
      return plots;
    };
    ep["actions"] = series(action_keys);
    ep["proprio"] = series(proprio_keys);
    ep["other"] = series(other_keys);
    nlohmann::json anc = nlohmann::json::array();
    if (anchors.count(e))
      for (auto& [partner, steps] : anchors.at(e)) anc.push_back({{"partner", partner}, {"steps", steps}});
    ep["anchors"] = anc;
    // one script per episode: pages opened from disk may load scripts but not fetch JSON
    write_file_atomic(out_dir + "/episodes/" + episode_id(e) + ".js", "omlaView.episodeLoaded(" + ep.dump() + ");\n",
                      false);
    progress.advance();
  });
  progress.finish();

  nlohmann::json page = {{"store", fs::path(store.path()).filename().string()},
                         {"store_path", fs::absolute(store.path()).lexically_normal().string()},
                         {"fps", store.fps()},
                         {"episodes_total", store.num_episodes()},
                         {"steps_total", store.num_steps()},
                         {"tasks", store.tasks()},
                         {"episodes", index},
                         {"video", report.video_format},
                         {"anchors_from", report.anchors_from},
                         {"foreign", store.foreign()},
                         {"notes", report.notes}};
  report.index_html = out_dir + "/index.html";
  write_file_atomic(report.index_html, viewer_page_html(page));
  report.episodes = E;
  report.media_files = writer.media;
  return report;
}

}  // namespace omla::view
