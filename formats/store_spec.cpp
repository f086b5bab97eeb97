#include "formats/store_spec.h"

#include <algorithm>

#include "core/check.h"

namespace omla::formats {

const char* const kAutoColumns[4] = {"episode_index", "frame_index", "task_index", "timestamp"};

int64_t FeatureSpec::row_elements() const {
  int64_t n = 1;
  for (auto s : shape) n *= s;
  return n;
}

int64_t FeatureSpec::resolved_chunk_steps() const {
  if (chunk_steps > 0) return chunk_steps;
  const int64_t target = 256 * 1024;
  int64_t rows = target / int64_t(std::max<size_t>(1, row_bytes()));
  return std::clamp<int64_t>(rows, 1, 8192);
}

nlohmann::json FeatureSpec::to_json() const {
  nlohmann::json j;
  j["dtype"] = dtype.name();
  j["shape"] = shape;
  j["names"] = names.empty() ? nlohmann::json(nullptr) : nlohmann::json(names);
  j["codec"] = compressor.str();
  j["chunk_steps"] = resolved_chunk_steps();
  if (ragged) j["ragged"] = true;
  return j;
}

FeatureSpec FeatureSpec::from_json(const std::string& key, const nlohmann::json& j, const std::string& subject) {
  OMLA_CHECK(j.is_object(), subject, "feature '" << key << "' is not an object");
  FeatureSpec f;
  f.key = key;
  OMLA_CHECK(j.contains("dtype") && j["dtype"].is_string(), subject, "feature '" << key << "' has no dtype");
  f.dtype = DType::from_name(j["dtype"].get<std::string>(), subject);
  OMLA_CHECK(j.contains("shape") && j["shape"].is_array(), subject, "feature '" << key << "' has no shape");
  for (auto& s : j["shape"]) {
    OMLA_CHECK(s.is_number_integer() && s.get<int64_t>() >= 0, subject, "feature '" << key << "' has a bad shape");
    f.shape.push_back(s.get<int64_t>());
  }
  if (j.contains("names") && j["names"].is_array())
    for (auto& n : j["names"])
      if (n.is_string()) f.names.push_back(n.get<std::string>());
  if (j.contains("codec") && j["codec"].is_string())
    f.compressor = Compressor::parse(j["codec"].get<std::string>(), subject);
  if (j.contains("chunk_steps") && j["chunk_steps"].is_number_integer())
    f.chunk_steps = j["chunk_steps"].get<int64_t>();
  f.ragged = j.value("ragged", false);
  return f;
}

const FeatureSpec* StoreSpec::find(const std::string& key) const {
  for (auto& f : features)
    if (f.key == key) return &f;
  return nullptr;
}

std::vector<std::string> task_instructions(const nlohmann::json& o, const std::string& subject) {
  std::vector<std::string> out;
  if (!o.contains("tasks")) return out;
  const auto& tasks = o["tasks"];
  OMLA_CHECK(tasks.is_array(), subject,
             "field omla.tasks must be a list of {\"instruction\": ...} objects, not " << tasks.type_name());
  for (size_t i = 0; i < tasks.size(); ++i) {
    const auto& t = tasks[i];
    OMLA_CHECK(
        t.is_object() && t.contains("instruction") && t["instruction"].is_string(), subject,
        "field omla.tasks[" << i << "] must be an object with a text \"instruction\", not " << t.dump().substr(0, 60));
    out.push_back(t["instruction"].get<std::string>());
  }
  return out;
}

std::string data_array_path(const std::string& key) { return "data/" + key; }
std::string ragged_values_path(const std::string& key) { return "ragged/" + key + "/values"; }
std::string ragged_ends_path(const std::string& key) { return "ragged/" + key + "/step_ends"; }

}  // namespace omla::formats
