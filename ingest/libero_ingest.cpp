#include "ingest/libero_ingest.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstring>
#include <deque>
#include <exception>
#include <filesystem>
#include <future>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <sstream>
#include <thread>

#include "core/check.h"
#include "core/file_io.h"
#include "core/progress.h"
#include "core/sha256.h"
#include "core/thread_pool.h"
#include "core/version.h"
#include "formats/episode_writer.h"
#include "formats/image_preprocess.h"
#include "ingest/hdf5_file.h"
#include "ingest/new_store_guard.h"

namespace fs = std::filesystem;

namespace omla::ingest {

nlohmann::json LiberoOptions::to_json() const {
  return {{"keep_convention", keep_convention},
          {"image_size", image_size},
          {"keys", keys},
          {"demos", demos},
          {"filter_keys", filter_keys},
          {"order", order},
          {"image_codec", image_codec},
          {"lowdim_codec", lowdim_codec},
          {"fps", fps},
          {"depth", depth},
          {"threads", threads},
          {"max_abs", max_abs},
          {"skip_bad_demos", skip_bad_demos}};
}

namespace {

// a source's first bytes hashed apart ("sha256_head"): two files of one size that differ there are told apart
// without waiting for the whole file's hash
constexpr uint64_t kHeadHashBytes = 1 << 20;

enum class Kind { image, depth, lowdim, reward, done };

// One store column and where it comes from in a demo group.
struct Column {
  std::string key;      // store key
  std::string dataset;  // relative to data/demo_i: "obs/agentview_rgb", "actions"
  Kind kind;
  std::vector<int64_t> file_shape;  // per-step shape in the file
};

std::string base_name(const std::string& obs, const std::string& suffix) {
  std::string b = obs.substr(0, obs.size() - suffix.size());
  if (b.rfind("robot0_", 0) == 0) b = b.substr(7);
  return b;
}

bool ends_with(const std::string& s, const std::string& e) {
  return s.size() >= e.size() && s.compare(s.size() - e.size(), e.size(), e) == 0;
}

// Store key of an obs dataset name, or "" when it is not one we know.
std::pair<std::string, Kind> obs_key(const std::string& name) {
  static const std::map<std::string, std::string> lowdim = {{"joint_states", "observation.state.joint"},
                                                            {"robot0_joint_pos", "observation.state.joint"},
                                                            {"gripper_states", "observation.state.gripper"},
                                                            {"robot0_gripper_qpos", "observation.state.gripper"},
                                                            {"ee_states", "observation.state.ee"},
                                                            {"ee_pos", "observation.state.ee_pos"},
                                                            {"robot0_eef_pos", "observation.state.ee_pos"},
                                                            {"ee_ori", "observation.state.ee_ori"},
                                                            {"robot0_eef_quat", "observation.state.ee_quat"},
                                                            {"robot0_joint_vel", "observation.state.joint_vel"},
                                                            {"object", "observation.state.object"},
                                                            {"object_states", "observation.state.objects"}};
  auto it = lowdim.find(name);
  if (it != lowdim.end()) return {it->second, Kind::lowdim};
  if (ends_with(name, "_depth")) return {"observation.depth." + base_name(name, "_depth"), Kind::depth};
  if (ends_with(name, "_rgb")) return {"observation.images." + base_name(name, "_rgb"), Kind::image};
  if (ends_with(name, "_image")) return {"observation.images." + base_name(name, "_image"), Kind::image};
  return {"", Kind::lowdim};
}

int demo_number(const std::string& name) {
  auto p = name.rfind('_');
  try {
    return p == std::string::npos ? -1 : std::stoi(name.substr(p + 1));
  } catch (...) {
    return -1;
  }
}

// Demo names of a file in numeric order.
std::vector<std::string> list_demos(const H5File& f) {
  OMLA_CHECK(f.is_group("data"), f.path(), "group data is missing: not a LIBERO/robomimic demo file");
  std::vector<std::string> demos;
  for (auto& n : f.children("data"))
    if (n.rfind("demo", 0) == 0 && f.is_group("data/" + n)) demos.push_back(n);
  std::sort(demos.begin(), demos.end(), [](const std::string& a, const std::string& b) {
    int x = demo_number(a), y = demo_number(b);
    return x != y ? x < y : a < b;
  });
  return demos;
}

std::vector<std::string> select_demos(const std::vector<std::string>& all, const std::string& sel,
                                      const std::string& path) {
  if (sel.empty()) return all;
  std::set<std::string> want;
  size_t pos = 0;
  while (pos <= sel.size()) {
    size_t c = sel.find(',', pos);
    std::string item = sel.substr(pos, c == std::string::npos ? std::string::npos : c - pos);
    pos = c == std::string::npos ? sel.size() + 1 : c + 1;
    if (item.empty()) continue;
    if (item.rfind("demo", 0) == 0) {
      want.insert(item);
      continue;
    }
    auto dash = item.find('-');
    try {
      int a = std::stoi(item.substr(0, dash)), b = dash == std::string::npos ? a : std::stoi(item.substr(dash + 1));
      for (int i = a; i <= b; ++i) want.insert("demo_" + std::to_string(i));
    } catch (...) {
      OMLA_FAIL("--demos", "cannot parse demo selection '" << item << "' (use 0-9,12 or demo_3,demo_7)");
    }
  }
  std::vector<std::string> out;
  for (auto& d : all)
    if (want.count(d)) out.push_back(d);
  return out;
}

// The columns a file offers (from its first demo), filtered by the key selection.
std::vector<Column> discover_columns(const H5File& f, const std::string& demo, const LiberoOptions& o) {
  std::vector<Column> cols;
  std::string g = "data/" + demo;
  auto add = [&](const std::string& key, const std::string& ds, Kind kind) {
    if (!o.keys.empty() && std::find(o.keys.begin(), o.keys.end(), key) == o.keys.end()) return;
    if (kind == Kind::depth && !o.depth) return;
    for (auto& c : cols)
      if (c.key == key) return;  // first name wins (LIBERO and robomimic names of the same thing)
    auto s = f.shape(g + "/" + ds);
    OMLA_CHECK(!s.empty(), f.path(), "dataset " << g << "/" << ds << " has no step axis");
    cols.push_back({key, ds, kind, std::vector<int64_t>(s.begin() + 1, s.end())});
  };
  if (f.is_group(g + "/obs"))
    for (auto& n : f.children(g + "/obs")) {
      auto [key, kind] = obs_key(n);
      if (!key.empty()) add(key, "obs/" + n, kind);
    }
  if (f.exists(g + "/actions")) add("action", "actions", Kind::lowdim);
  if (f.exists(g + "/rewards")) add("reward", "rewards", Kind::reward);
  if (f.exists(g + "/dones")) add("done", "dones", Kind::done);
  if (f.exists(g + "/robot_states")) add("observation.state.robot", "robot_states", Kind::lowdim);
  // the flattened simulator state differs in size between tasks: only when asked for by name
  if (f.exists(g + "/states") && std::find(o.keys.begin(), o.keys.end(), "sim_state") != o.keys.end())
    add("sim_state", "states", Kind::lowdim);
  for (auto& k : o.keys) {
    bool found = false;
    for (auto& c : cols) found |= c.key == k;
    OMLA_CHECK(
        found, f.path(), "selected key '" << k << "' is not in " << g << " (keys: " << [&] {
          std::string s;
          for (auto& c : cols) s += (s.empty() ? "" : ", ") + c.key;
          return s;
        }() << ")");
  }
  return cols;
}

formats::FeatureSpec feature_of(const Column& c, const LiberoOptions& o) {
  formats::FeatureSpec f;
  f.key = c.key;
  auto img = formats::Compressor::parse(o.image_codec, "--image-codec");
  auto low = formats::Compressor::parse(o.lowdim_codec, "--lowdim-codec");
  switch (c.kind) {
    case Kind::image:
      f.dtype = formats::dtype_u8();
      f.shape = c.file_shape;
      if (o.image_size > 0 && f.shape.size() >= 2) f.shape[0] = f.shape[1] = o.image_size;
      f.names = {"height", "width", "channel"};
      f.compressor = img;
      break;
    case Kind::depth:
      f.dtype = formats::dtype_f32();
      f.shape = c.file_shape;
      if (o.image_size > 0 && f.shape.size() >= 2) f.shape[0] = f.shape[1] = o.image_size;
      f.compressor = img;
      break;
    case Kind::lowdim:
      f.dtype = formats::dtype_f32();
      f.shape = c.file_shape;
      f.compressor = low;
      break;
    case Kind::reward:
      f.dtype = formats::dtype_f32();
      f.shape = c.file_shape;
      f.compressor = low;
      break;
    case Kind::done:
      f.dtype = formats::dtype_u8();
      f.shape = c.file_shape;
      f.compressor = low;
      break;
  }
  return f;
}

// One demo read and converted, ready to append.
struct Demo {
  std::string name;
  int64_t steps = 0;
  std::map<std::string, std::vector<uint8_t>> bytes;  // key -> (steps, *shape) of the feature dtype
};

// Resizes (area) and flips (vertical) T frames of (H, W, C) elements of type T: the one preprocessing of
// policy inputs (formats/image_preprocess.h), frame by frame.
template <typename T>
void convert_frames(const std::vector<T>& src, int64_t steps, const std::vector<int64_t>& shape, bool flip,
                    int out_size, std::vector<uint8_t>& out) {
  int H = int(shape[0]), W = int(shape[1]), C = shape.size() > 2 ? int(shape[2]) : 1;
  int oh = out_size > 0 ? out_size : H, ow = out_size > 0 ? out_size : W;
  out.resize(size_t(steps) * size_t(oh) * size_t(ow) * size_t(C) * sizeof(T));
  size_t in_frame = size_t(H) * size_t(W) * size_t(C), out_frame = size_t(oh) * size_t(ow) * size_t(C);
  for (int64_t t = 0; t < steps; ++t)
    formats::preprocess_frame(src.data() + size_t(t) * in_frame, H, W, C,
                              reinterpret_cast<T*>(out.data()) + size_t(t) * out_frame, oh, ow, flip);
}

template <typename T>
void copy_bytes(const std::vector<T>& v, std::vector<uint8_t>& out) {
  out.resize(v.size() * sizeof(T));
  if (!v.empty()) std::memcpy(out.data(), v.data(), out.size());
}

// A reader's buffers of the datasets as read, kept from one demo to the next (with the demos' own buffers,
// handed back by DemoPipeline::recycle): a demo of the size of the last one allocates and zeroes nothing
struct ReadScratch {
  std::vector<uint8_t> u8;
  std::vector<float> f32;
};

// Reads one demo into `d`, reusing its buffers and `scratch`; gzip'd images inflate on `threads` threads.
void read_demo(const H5File& f, const std::string& demo, const std::vector<Column>& cols, bool flip, int image_size,
               int threads, Demo& d, ReadScratch& scratch) {
  d.name = demo;
  const std::string g = "data/" + demo;
  // the step count: the obs (first obs column), else the actions
  std::string ref_ds;
  for (auto& c : cols)
    if (c.dataset.rfind("obs/", 0) == 0) {
      ref_ds = c.dataset;
      break;
    }
  if (ref_ds.empty()) ref_ds = cols.front().dataset;
  auto ref_shape = f.shape(g + "/" + ref_ds);
  OMLA_CHECK(!ref_shape.empty() && ref_shape[0] > 0, f.path(), "dataset " << g << "/" << ref_ds << " has no steps");
  d.steps = ref_shape[0];
  for (auto& c : cols) {
    std::string ds = g + "/" + c.dataset;
    OMLA_CHECK(f.exists(ds), f.path(), "dataset " << ds << " is missing (the first demo has it)");
    auto s = f.shape(ds);
    OMLA_CHECK(!s.empty() && s[0] == d.steps, f.path(),
               "dataset " << ds << " has " << (s.empty() ? 0 : s[0]) << " rows but obs has " << d.steps);
    std::vector<int64_t> row(s.begin() + 1, s.end());
    OMLA_CHECK(row == c.file_shape, f.path(), "dataset " << ds << " has another per-step shape than in the first demo");
    H5Type type = f.type(ds);
    OMLA_CHECK(type.kind == 'u' || type.kind == 'i' || type.kind == 'f', f.path(),
               "dataset " << ds << " is not numeric");
    switch (c.kind) {
      case Kind::image: {
        OMLA_CHECK(type.kind == 'u' && type.size == 1 && c.file_shape.size() == 3, f.path(),
                   "dataset " << ds << " is not a (T, H, W, C) uint8 image array");
        f.read(ds, scratch.u8, threads);
        convert_frames(scratch.u8, d.steps, c.file_shape, flip, image_size, d.bytes[c.key]);
        break;
      }
      case Kind::depth: {
        OMLA_CHECK(c.file_shape.size() >= 2, f.path(), "dataset " << ds << " is not a (T, H, W[, 1]) depth array");
        f.read(ds, scratch.f32, threads);
        convert_frames(scratch.f32, d.steps, c.file_shape, flip, image_size, d.bytes[c.key]);
        break;
      }
      case Kind::lowdim:
      case Kind::reward:
        f.read(ds, scratch.f32);
        copy_bytes(scratch.f32, d.bytes[c.key]);
        break;
      case Kind::done:
        f.read(ds, scratch.u8);
        copy_bytes(scratch.u8, d.bytes[c.key]);
        break;
    }
  }
}

// The first low-dim value of a demo that is not finite or beyond `max_abs` (0 = no limit), named by dataset,
// step and element; "" when every value is sound.
std::string bad_value(const Demo& d, const std::vector<Column>& cols, double max_abs) {
  for (auto& c : cols) {
    if (c.kind != Kind::lowdim && c.kind != Kind::reward) continue;
    const auto& b = d.bytes.at(c.key);
    const float* v = reinterpret_cast<const float*>(b.data());  // (steps, per)
    const size_t n = b.size() / sizeof(float), per = std::max<size_t>(1, n / size_t(d.steps));
    for (size_t i = 0; i < n; ++i) {
      const bool finite = std::isfinite(v[i]);
      if (finite && (max_abs <= 0 || std::fabs(v[i]) <= max_abs)) continue;
      std::ostringstream s;
      s << "data/" << d.name << "/" << c.dataset << " step " << i / per << " element " << i % per << " is " << v[i];
      if (finite) s << ", beyond --max-abs " << max_abs << " (garbage?)";
      return s.str();
    }
  }
  return "";
}

bool valid_utf8(const std::string& text) {
  try {
    (void)nlohmann::json(text).dump();
    return true;
  } catch (const nlohmann::json::type_error&) {
    return false;
  }
}

nlohmann::json parse_json_or_string(const std::optional<std::string>& s) {
  if (!s) return nullptr;
  try {
    return nlohmann::json::parse(*s);
  } catch (...) {
    return *s;
  }
}

// Reads demos on a second thread while the caller appends: a bounded queue of converted demos. The caller hands
// each demo back (recycle) once appended, and the reader fills it again: the buffers move between the two
// threads instead of being freed by one and allocated afresh, page by page, by the other.
class DemoPipeline {
 public:
  DemoPipeline(const H5File& f, std::vector<std::string> demos, std::vector<Column> cols, bool flip, int size,
               bool threaded)
      : f_(f), demos_(std::move(demos)), cols_(std::move(cols)), flip_(flip), size_(size), threaded_(threaded) {
    if (threaded_) worker_ = std::thread([this] { run(); });
  }
  ~DemoPipeline() {
    {
      std::lock_guard<std::mutex> l(m_);
      stop_ = true;
    }
    cv_.notify_all();
    if (worker_.joinable()) worker_.join();
  }
  // The next demo, or nullopt at the end; rethrows a reader error.
  std::optional<Demo> next() {
    if (!threaded_) {
      if (next_ >= demos_.size()) return std::nullopt;
      Demo d = take_free();
      read_demo(f_, demos_[next_++], cols_, flip_, size_, 1, d, scratch_);
      return d;
    }
    std::unique_lock<std::mutex> l(m_);
    cv_.wait(l, [&] { return !queue_.empty() || done_ || error_; });
    if (error_) std::rethrow_exception(error_);
    if (queue_.empty()) return std::nullopt;
    Demo d = std::move(queue_.front());
    queue_.pop_front();
    cv_.notify_all();
    return d;
  }
  // Gives a demo's buffers back for a later one.
  void recycle(Demo&& d) {
    std::lock_guard<std::mutex> l(m_);
    free_.push_back(std::move(d));
  }

 private:
  Demo take_free() {
    std::lock_guard<std::mutex> l(m_);
    if (free_.empty()) return Demo{};
    Demo d = std::move(free_.back());
    free_.pop_back();
    return d;
  }

  void run() {
    try {
      for (auto& name : demos_) {
        Demo d = take_free();
        // the encoders are busy on both cores, but libhdf5 is serial: inflating under its lock made this thread
        // the one the others waited for (gzip'd demos: 1.35 of 2 cores busy)
        read_demo(f_, name, cols_, flip_, size_, 2, d, scratch_);
        std::unique_lock<std::mutex> l(m_);
        cv_.wait(l, [&] { return queue_.size() < 2 || stop_; });
        if (stop_) return;
        queue_.push_back(std::move(d));
        cv_.notify_all();
      }
    } catch (...) {
      std::lock_guard<std::mutex> l(m_);
      error_ = std::current_exception();
    }
    std::lock_guard<std::mutex> l(m_);
    done_ = true;
    cv_.notify_all();
  }

  const H5File& f_;
  std::vector<std::string> demos_;
  std::vector<Column> cols_;
  bool flip_;
  int size_;
  bool threaded_;
  size_t next_ = 0;
  ReadScratch scratch_;  // the reader's (one reader at a time: this thread, or the caller's)
  std::thread worker_;
  std::mutex m_;
  std::condition_variable cv_;
  std::deque<Demo> queue_;
  std::vector<Demo> free_;  // handed back, to be filled again
  bool done_ = false, stop_ = false;
  std::exception_ptr error_;
};

std::string stem_of(const std::string& path) {
  std::string n = fs::path(path).filename().string();
  for (const char* suf : {"_demo.hdf5", ".hdf5", ".h5"})
    if (ends_with(n, suf)) return n.substr(0, n.size() - std::strlen(suf));
  return n;
}

}  // namespace

std::vector<std::string> expand_libero_inputs(const std::vector<std::string>& inputs,
                                              const std::vector<std::string>& order) {
  std::vector<std::string> files;
  for (auto& in : inputs) {
    OMLA_CHECK(fs::exists(in), in, "no such file or folder");
    if (fs::is_directory(in)) {
      std::vector<std::string> found;
      for (auto& e : fs::directory_iterator(in))
        if (e.is_regular_file() && (ends_with(e.path().string(), ".hdf5") || ends_with(e.path().string(), ".h5")))
          found.push_back(e.path().string());
      OMLA_CHECK(!found.empty(), in, "folder holds no .hdf5 demo files");
      std::sort(found.begin(), found.end());
      files.insert(files.end(), found.begin(), found.end());
    } else {
      files.push_back(in);
    }
  }
  if (order.empty()) return files;
  std::vector<std::string> out;
  std::vector<bool> used(files.size(), false);
  for (auto& name : order) {
    bool found = false;
    for (size_t i = 0; i < files.size(); ++i) {
      if (used[i]) continue;
      std::string fn = fs::path(files[i]).filename().string();
      if (fn == name || stem_of(files[i]) == name || files[i] == name) {
        out.push_back(files[i]);
        used[i] = true;
        found = true;
      }
    }
    OMLA_CHECK(found, "--order", "task '" << name << "' of the order matches no input file");
  }
  for (size_t i = 0; i < files.size(); ++i)
    if (!used[i]) out.push_back(files[i]);
  return out;
}

std::string libero_instruction_fallback(const std::string& path) {
  std::string s = stem_of(path);
  auto scene = s.find("SCENE");
  if (scene != std::string::npos) {
    auto us = s.find('_', scene);
    if (us != std::string::npos) s = s.substr(us + 1);
  }
  std::replace(s.begin(), s.end(), '_', ' ');
  return s;
}

IngestReport ingest_libero(const std::vector<std::string>& inputs, const std::string& out, const LiberoOptions& o) {
  auto t0 = std::chrono::steady_clock::now();
  IngestReport report;
  auto files = expand_libero_inputs(inputs, o.order);
  formats::Compressor::parse(o.image_codec, "--image-codec");
  formats::Compressor::parse(o.lowdim_codec, "--lowdim-codec");
  OMLA_CHECK(o.image_size >= 0 && o.image_size <= 4096, "--image-size", "image size must be 0 (keep) or 1..4096");
  std::unique_ptr<formats::EpisodeWriter> writer;
  NewStoreGuard guard(out, writer);
  if (path_exists(out + "/.zgroup")) writer = formats::EpisodeWriter::open(out);
  // --threads bounds the column encoding too (the writer's default is every core): 1 thread means 1
  if (writer) writer->set_threads(resolve_threads(o.threads));

  for (auto& path : files) {
    IngestFileReport fr;
    fr.path = path;
    // the content hash runs beside the conversion (with --threads 1 after it, on the one thread); it is awaited
    // first only when a known source has this file's size and the same first MiB (a re-run), so new files do not
    // pay for hashing before their conversion, even beside others of the same size (a suite's files often are)
    const bool hash_beside = o.threads > 1;
    auto hashing =
        std::async(hash_beside ? std::launch::async : std::launch::deferred, [path] { return sha256_file(path); });
    std::string sha;
    const uint64_t size = file_size(path);
    const std::string head = sha256_file(path, kHeadHashBytes);
    bool maybe_known = false;
    if (writer)
      for (auto& src : writer->sources())
        maybe_known = maybe_known || (src.value("size", uint64_t(0)) == size &&
                                      src.value("sha256_head", head) == head);  // older stores: size alone
    if (maybe_known) sha = hashing.get();
    if (maybe_known && writer->find_source(sha)) {
      fr.skipped = true;
      fr.task = writer->tasks()[size_t(writer->sources()[size_t(*writer->find_source(sha))].value("task", int64_t(0)))];
      report.files.push_back(fr);
      continue;
    }
    OMLA_CHECK(valid_utf8(fs::absolute(path).string()), path,
               "the file name is not valid UTF-8: rename it (the store records source file names as JSON text)");
    H5File f(path);
    auto demos = select_demos(list_demos(f), o.demos, path);
    OMLA_CHECK(!demos.empty(), path, "no demos to ingest (group data has no demo_<i>, or --demos selects none)");
    auto cols = discover_columns(f, demos.front(), o);
    // every demo offers the same columns: one the first demo lacks is an error, not dropped for all
    for (size_t i = 1; i < demos.size(); ++i)
      for (auto& c : discover_columns(f, demos[i], o)) {
        bool in_first = false;
        for (auto& first : cols) in_first |= first.key == c.key;
        OMLA_CHECK(in_first, path,
                   "data/" << demos.front() << " has no " << c.dataset << " but data/" << demos[i]
                           << " has: every demo needs the same datasets (--keys names the columns to keep)");
      }
    OMLA_CHECK(!cols.empty(), path, "data/" << demos.front() << " has no dataset this converter knows");
    // the image convention: LIBERO renders with OpenGL (upside down); robomimic/opencv files are upright
    auto conv_attr = f.string_attr("data", "macros_image_convention");
    std::string source_conv = conv_attr ? *conv_attr : "opengl";
    bool flip = !o.keep_convention && source_conv == "opengl";
    nlohmann::json images = {
        {"convention", o.keep_convention ? source_conv : std::string("upright")},
        {"row_order", (flip || source_conv != "opengl") ? "first row is the top of the scene"
                                                        : "first row is the bottom of the scene (OpenGL)"},
        {"source_convention", source_conv},
        {"flipped_on_ingest", flip},
        {"flip", flip ? "vertical" : "none"},
        {"interpolation", o.image_size > 0 ? "area" : "none"}};
    if (!writer) {
      formats::StoreSpec spec;
      spec.fps = o.fps;
      for (auto& c : cols) spec.features.push_back(feature_of(c, o));
      writer = formats::EpisodeWriter::open_or_create(out, spec);
      writer->set_threads(resolve_threads(o.threads));
    } else {
      for (auto& feat : writer->spec().features) {
        bool have = false;
        for (auto& c : cols) have |= c.key == feat.key;
        OMLA_CHECK(have, path,
                   "the store has feature '" << feat.key << "' that data/" << demos.front()
                                             << " does not provide (field " << feat.key << ")");
      }
      std::vector<Column> kept;
      for (auto& c : cols)
        if (writer->spec().find(c.key)) kept.push_back(c);
      cols = kept;
      for (auto& c : cols) {
        auto want = feature_of(c, o);
        const auto* have = writer->spec().find(c.key);
        OMLA_CHECK(have->shape == want.shape, path,
                   "field " << c.key << " of data/" << demos.front()
                            << " has another shape than the store's (use the same --image-size)");
      }
    }
    auto prev_images = writer->metadata("images");
    if (!prev_images.is_null() && prev_images.contains("convention") && writer->committed_episodes() > 0)
      OMLA_CHECK(prev_images["convention"] == images["convention"], path,
                 "the store holds images in the '"
                     << prev_images["convention"].get<std::string>() << "' convention; this file would be '"
                     << images["convention"].get<std::string>() << "' (use the same --keep-convention)");
    try {
      // the task and the raw attributes
      auto problem = parse_json_or_string(f.string_attr("data", "problem_info"));
      std::string instruction;
      if (problem.is_object() && problem.contains("language_instruction") &&
          problem["language_instruction"].is_string())
        instruction = problem["language_instruction"].get<std::string>();
      if (instruction.empty()) instruction = libero_instruction_fallback(path);
      int64_t task = writer->add_task(instruction);
      nlohmann::json prov = {{"path", fs::absolute(path).string()},
                             {"size", file_size(path)},
                             {"sha256", sha},
                             {"sha256_head", head},
                             {"converter", "omla ingest libero"},
                             {"converter_version", omla::version()},
                             {"task", task},
                             {"demos", demos},
                             {"image_convention", images}};
      nlohmann::json raw = nlohmann::json::object();
      for (const char* a :
           {"env_name", "env_args", "bddl_file_name", "bddl_file_content", "problem_info", "macros_image_convention"}) {
        auto v = f.string_attr("data", a);
        if (v)
          raw[a] = (std::string(a) == "env_args" || std::string(a) == "problem_info") ? parse_json_or_string(v)
                                                                                      : nlohmann::json(*v);
      }
      try {
        raw["data_attrs"] = nlohmann::json::parse(f.attrs_json("data"));
      } catch (...) {
      }
      prov["attrs"] = raw;
      int64_t source = writer->add_source(prov);
      // robomimic filter keys: mask/<key> lists demo names
      std::map<std::string, std::set<std::string>> masks;
      if (f.is_group("mask"))
        for (auto& k : f.children("mask")) {
          if (!o.filter_keys.empty() && std::find(o.filter_keys.begin(), o.filter_keys.end(), k) == o.filter_keys.end())
            continue;
          auto names = f.read_strings("mask/" + k);
          masks[k] = std::set<std::string>(names.begin(), names.end());
        }
      for (auto& k : o.filter_keys) OMLA_CHECK(masks.count(k), path, "filter key mask/" << k << " is missing");

      Progress progress(fs::path(path).filename().string(), int64_t(demos.size()), "demos");
      DemoPipeline pipe(f, demos, cols, flip, o.image_size, o.threads > 1);
      while (auto d = pipe.next()) {
        std::string bad = bad_value(*d, cols, o.max_abs);
        if (!bad.empty()) {
          OMLA_CHECK(o.skip_bad_demos, path, bad << " (--skip-bad-demos leaves such demos out and reports them)");
          fr.bad_demos.push_back(bad);
          progress.advance();
          pipe.recycle(std::move(*d));
          continue;
        }
        formats::EpisodeData ep(d->steps);
        ep.task = task;
        ep.source = source;
        for (auto& [k, b] : d->bytes) ep.set(k, b.data(), b.size());
        int64_t e = writer->append(ep);
        for (auto& [k, names] : masks)
          if (names.count(d->name)) writer->add_to_episode_set(k, e);
        fr.episodes++;
        fr.steps += d->steps;
        progress.advance();
        pipe.recycle(std::move(*d));
      }
      progress.finish();
      OMLA_CHECK(fr.episodes > 0, path,
                 "every demo was left out for bad values (first: " << fr.bad_demos.front() << ")");
      // metadata: image convention, raw attributes per task file
      writer->set_metadata("images", images);
      if (sha.empty()) sha = hashing.get();
      writer->set_source_field(source, "sha256", sha);
      auto lib = writer->metadata("libero");
      if (!lib.is_object()) lib = nlohmann::json::object();
      lib["files"][sha] = {{"path", prov["path"]}, {"task", task}, {"instruction", instruction}, {"attrs", raw}};
      writer->set_metadata("libero", lib);
      writer->commit();
    } catch (...) {
      writer->rollback();
      if (hash_beside && hashing.valid()) hashing.wait();
      throw;
    }
    fr.task = writer->tasks()[size_t(writer->sources().back().value("task", int64_t(0)))];
    report.episodes += fr.episodes;
    report.steps += fr.steps;
    report.files.push_back(fr);
  }
  report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return report;
}

}  // namespace omla::ingest
