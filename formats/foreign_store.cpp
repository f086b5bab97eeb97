#include "formats/foreign_store.h"

#include <algorithm>
#include <filesystem>
#include <mutex>
#include <set>
#include <sstream>

#include "core/check.h"
#include "core/file_io.h"
#include "formats/zarr_array.h"
#include "formats/zarr_group.h"

namespace omla::formats {

namespace fs = std::filesystem;

namespace {

std::mutex g_defaults_mutex;
ForeignOptions& defaults() {
  static ForeignOptions o;
  return o;
}

bool starts_with(const std::string& s, const std::string& p) { return s.rfind(p, 0) == 0; }
bool ends_with(const std::string& s, const std::string& e) {
  return s.size() >= e.size() && s.compare(s.size() - e.size(), e.size(), e) == 0;
}

std::string trim(const std::string& s) {
  auto a = s.find_first_not_of(" \t\r\n");
  if (a == std::string::npos) return "";
  auto b = s.find_last_not_of(" \t\r\n");
  return s.substr(a, b - a + 1);
}

std::string unquote(const std::string& s) {
  std::string t = trim(s);
  if (t.size() >= 2 && (t.front() == '"' || t.front() == '\'') && t.back() == t.front())
    return t.substr(1, t.size() - 2);
  return t;
}

// camera name of an image array: robomimic's robot0_eye_in_hand_image -> eye_in_hand, agentview_rgb -> agentview
std::string camera_name(std::string name, const char* suffix) {
  if (ends_with(name, suffix) && name.size() > std::string(suffix).size())
    name = name.substr(0, name.size() - std::string(suffix).size());
  if (starts_with(name, "robot0_") && name.size() > 7) name = name.substr(7);
  return name;
}

// proprio names used by diffusion_policy's replay buffers (Push-T, robomimic, real-robot) and LIBERO
const std::map<std::string, std::string>& known_state_keys() {
  static const std::map<std::string, std::string> m = {
      {"state", "observation.state"},
      {"robot0_joint_pos", "observation.state.joint"},
      {"joint_states", "observation.state.joint"},
      {"robot_joint", "observation.state.joint"},
      {"robot0_gripper_qpos", "observation.state.gripper"},
      {"gripper_states", "observation.state.gripper"},
      {"robot0_eef_pos", "observation.state.ee_pos"},
      {"robot0_eef_quat", "observation.state.ee_quat"},
      {"ee_states", "observation.state.ee"},
      {"robot_eef_pose", "observation.state.ee_pose"},
  };
  return m;
}

std::string role_of_key(const std::string& key) {
  if (key == "action") return "action";
  if (starts_with(key, "observation.images.")) return "camera";
  if (starts_with(key, "observation.depth.")) return "depth";
  if (key == "observation.state" || starts_with(key, "observation.state.")) return "proprio";
  return "lowdim";
}

// store key of an array from an explicit role ("camera:front", "proprio", "observation.images.x")
std::string key_of_role(const std::string& array, const std::string& role, const std::string& subject) {
  auto colon = role.find(':');
  std::string kind = role.substr(0, colon), name = colon == std::string::npos ? "" : role.substr(colon + 1);
  OMLA_CHECK(colon == std::string::npos || !name.empty(), subject,
             "role '" << role << "' of array '" << array << "' has an empty name");
  if (kind == "camera") return "observation.images." + (name.empty() ? camera_name(array, "_image") : name);
  if (kind == "depth") return "observation.depth." + (name.empty() ? camera_name(array, "_depth") : name);
  if (kind == "proprio" || kind == "state") return name.empty() ? "observation.state" : "observation.state." + name;
  if (kind == "lowdim") return "observation." + (name.empty() ? array : name);
  if (kind == "action" && name.empty()) return "action";
  if (kind == "ignore") return "";
  OMLA_CHECK(role.find('.') != std::string::npos && colon == std::string::npos, subject,
             "unknown role '"
                 << role << "' for array '" << array
                 << "': use camera[:name], depth[:name], proprio[:name], lowdim[:name], action, ignore or a store key "
                    "such as observation.images.front");
  return role;
}

// store key inferred from the array alone: its name (ours or diffusion_policy's), dtype and shape
std::string inferred_key(const std::string& array, const ArrayMeta& m) {
  if (array == "action" || array == "actions") return "action";
  if (starts_with(array, "observation.")) return array;
  if (m.dtype.kind == 'u' && m.dtype.size == 1 && m.ndim() == 4 && m.shape[3] == 3)
    return "observation.images." + camera_name(camera_name(array, "_image"), "_rgb");
  if (m.dtype.kind == 'u' && m.dtype.size == 2 && m.ndim() == 3)
    return "observation.depth." + camera_name(array, "_depth");
  auto known = known_state_keys().find(array);
  if (known != known_state_keys().end()) return known->second;
  return "observation." + array;
}

std::string shape_text(const std::vector<int64_t>& shape) {
  std::ostringstream s;
  s << "(";
  for (size_t i = 0; i < shape.size(); ++i) s << (i ? ", " : "") << shape[i];
  s << (shape.size() == 1 ? ",)" : ")");
  return s.str();
}

}  // namespace

ForeignOptions default_foreign_options() {
  std::lock_guard<std::mutex> lock(g_defaults_mutex);
  return defaults();
}

void set_default_foreign_options(const ForeignOptions& options) {
  std::lock_guard<std::mutex> lock(g_defaults_mutex);
  defaults() = options;
}

std::vector<std::pair<std::string, std::string>> parse_foreign_map(const std::vector<std::string>& values,
                                                                   const std::string& subject) {
  std::vector<std::pair<std::string, std::string>> out;
  auto add = [&](const std::string& array, const std::string& role, const std::string& where) {
    OMLA_CHECK(!array.empty() && !role.empty(), where, "a mapping is ARRAY=ROLE, got '" << array << "=" << role << "'");
    for (auto& [a, r] : out) OMLA_CHECK(a != array, where, "array '" << array << "' is mapped twice");
    out.emplace_back(array, role);
  };
  for (auto& v : values) {
    auto eq = v.find('=');
    if (eq != std::string::npos) {
      add(trim(v.substr(0, eq)), trim(v.substr(eq + 1)), subject);
      continue;
    }
    OMLA_CHECK(path_exists(v), subject, "'" << v << "' is neither ARRAY=ROLE nor a mapping file");
    std::string text = read_text_file(v);
    auto first = text.find_first_not_of(" \t\r\n");
    if (first != std::string::npos && text[first] == '{') {
      nlohmann::json j;
      try {
        j = nlohmann::json::parse(text);
      } catch (const std::exception& e) {
        OMLA_FAIL(v, "the mapping file is not valid JSON: " << e.what());
      }
      if (j.contains("map") && j["map"].is_object()) j = j["map"];
      for (auto it = j.begin(); it != j.end(); ++it) {
        OMLA_CHECK(it->is_string(), v, "the role of array '" << it.key() << "' must be a string");
        add(it.key(), it->get<std::string>(), v);
      }
      continue;
    }
    std::istringstream in(text);
    int line_no = 0;
    for (std::string line; std::getline(in, line);) {
      ++line_no;
      line = trim(line);
      if (line.empty() || line[0] == '#' || line == "[map]") continue;
      auto e = line.find('=');
      OMLA_CHECK(e != std::string::npos, v + ":" + std::to_string(line_no),
                 "expected array = \"role\", got '" << line << "'");
      add(unquote(line.substr(0, e)), unquote(line.substr(e + 1)), v + ":" + std::to_string(line_no));
    }
  }
  return out;
}

bool is_foreign_store(const std::string& path) {
  if (!is_group(path) || !is_array(path + "/meta/episode_ends") || !fs::is_directory(path + "/data")) return false;
  auto attrs = read_attrs(path);
  return !attrs.contains("omla");
}

ForeignLayout infer_foreign_layout(const std::string& path, int64_t num_steps, const ForeignOptions& o) {
  ForeignLayout layout;
  layout.spec.fps = o.fps;
  std::vector<std::string> arrays;
  for (auto& entry : fs::directory_iterator(path + "/data"))
    if (entry.is_directory() && fs::exists(entry.path() / ".zarray"))
      arrays.push_back(entry.path().filename().string());
  std::sort(arrays.begin(), arrays.end());
  std::map<std::string, std::string> explicit_role;
  for (auto& [array, role] : o.map) {
    OMLA_CHECK(std::find(arrays.begin(), arrays.end(), array) != arrays.end(), "--map",
               "array '" << array << "' is not in " << path << "/data (it has " << arrays.size() << " arrays)");
    explicit_role[array] = role;
  }
  std::map<std::string, std::string> source_of_key;
  nlohmann::json features = nlohmann::json::object();
  for (auto& array : arrays) {
    std::string rel = "data/" + array;
    auto meta = ZarrArray::open(path + "/" + rel).meta();
    auto given = explicit_role.find(array);
    std::string key =
        given != explicit_role.end() ? key_of_role(array, given->second, "--map") : inferred_key(array, meta);
    if (key.empty()) {
      layout.notes.push_back(rel + ": ignored (--map)");
      continue;
    }
    if (meta.ndim() < 1 || meta.shape[0] < num_steps) {
      OMLA_CHECK(given == explicit_role.end(), rel,
                 "--map names this array but it has " << (meta.ndim() ? meta.shape[0] : 0) << " rows, fewer than the "
                                                      << num_steps << " steps of meta/episode_ends");
      layout.notes.push_back(rel + ": skipped (not one row per step)");
      continue;
    }
    auto clash = source_of_key.find(key);
    OMLA_CHECK(clash == source_of_key.end(), "--map",
               "arrays '" << clash->second << "' and '" << array << "' would both be '" << key
                          << "'; name one with --map ARRAY=ROLE");
    source_of_key[key] = array;
    FeatureSpec f;
    f.key = key;
    f.dtype = meta.dtype;
    f.dtype.big_endian = false;  // reads return native (little-endian) order
    f.shape.assign(meta.shape.begin() + 1, meta.shape.end());
    f.compressor = meta.compressor;
    f.chunk_steps = meta.chunks[0];
    std::string role = role_of_key(key);
    if (role == "camera") f.names = {"height", "width", "channel"};
    layout.spec.features.push_back(f);
    layout.array_paths[key] = rel;
    layout.roles[key] = role;
    auto fj = f.to_json();
    fj["source_array"] = rel;
    fj["role"] = role;
    features[key] = fj;
    layout.notes.push_back(rel + " -> " + key + " (" + role + ", " + f.dtype.name() + " " + shape_text(f.shape) +
                           (given != explicit_role.end() ? ", from --map)" : ")"));
  }
  layout.task = o.task;
  if (layout.task.empty()) {
    std::string stem = fs::path(path).filename().string();
    if (stem.empty()) stem = fs::path(path).parent_path().filename().string();
    if (ends_with(stem, ".zarr")) stem = stem.substr(0, stem.size() - 5);
    std::replace(stem.begin(), stem.end(), '_', ' ');
    layout.task = stem;
    layout.notes.push_back("one task \"" + layout.task + "\" (from the folder name; --foreign-task names it)");
  } else {
    layout.notes.push_back("one task \"" + layout.task + "\"");
  }
  std::ostringstream fps;
  fps << "fps " << o.fps << " assumed (the store does not record its rate)";
  layout.notes.push_back(fps.str());
  std::string source = fs::absolute(path).lexically_normal().string();
  layout.attrs = {
      {"format_version", kStoreFormatVersion},
      {"fps", o.fps},
      {"features", features},
      {"tasks", nlohmann::json::array({{{"instruction", layout.task}}})},
      {"sources", nlohmann::json::array({{{"path", source}, {"converter", "read in place (foreign store)"}}})},
      {"foreign",
       {{"layout", "diffusion_policy ReplayBuffer"}, {"arrays", layout.array_paths}, {"notes", layout.notes}}}};
  return layout;
}

}  // namespace omla::formats
