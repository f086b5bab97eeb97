#include "serve/observation.h"

#include <cmath>
#include <cstring>

#include "core/check.h"

namespace omla::serve {

namespace {

std::string* field_of(KeyMap& k, const std::string& name) {
  if (name == "image") return &k.image;
  if (name == "wrist_image") return &k.wrist_image;
  if (name == "state") return &k.state;
  if (name == "prompt") return &k.prompt;
  if (name == "task") return &k.task;
  if (name == "reset") return &k.reset;
  if (name == "seed") return &k.seed;
  if (name == "seed_stream") return &k.seed_stream;
  return nullptr;
}

const Value& required(const Message& m, const std::string& key, const char* what) {
  auto it = m.find(key);
  OMLA_CHECK(it != m.end(), key, "missing: the request has no '" << key << "' (" << what << ")");
  return it->second;
}

const Value* optional_key(const Message& m, const std::string& key) {
  auto it = m.find(key);
  return it == m.end() || it->second.type == Value::Type::kNil ? nullptr : &it->second;
}

// (1, S, S, 3) uint8 from an (H, W, 3) uint8 array of any size
torch::Tensor image_input(const Value& v, const std::string& key, int size) {
  const char* expected = "a uint8 array of shape (H, W, 3), RGB";
  OMLA_CHECK(v.type == Value::Type::kArray, key, "expected " << expected << ", got " << v.describe());
  const NdArray& a = v.array;
  OMLA_CHECK(a.kind() == 'u' && a.itemsize() == 1, key, "wrong dtype " << a.dtype << ": expected " << expected);
  OMLA_CHECK(a.shape.size() == 3, key,
             "wrong rank " << a.shape.size() << " (" << v.describe() << "): expected " << expected);
  OMLA_CHECK(a.shape[2] == 3, key,
             "wrong size: " << a.shape[2] << " channels (" << v.describe() << "), expected " << expected);
  OMLA_CHECK(a.shape[0] >= 1 && a.shape[1] >= 1 && a.shape[0] <= 16384 && a.shape[1] <= 16384, key,
             "wrong size " << v.describe() << ": expected 1 to 16384 pixels a side");
  return eval::camera_input(reinterpret_cast<const uint8_t*>(a.data.data()), int(a.shape[0]), int(a.shape[1]), size);
}

// (1, P) float32 from a float array (or list of numbers) of P finite values
torch::Tensor state_input(const Value& v, const std::string& key, int dim) {
  std::vector<float> values;
  if (v.type == Value::Type::kArray) {
    const NdArray& a = v.array;
    OMLA_CHECK(a.kind() == 'f', key, "wrong dtype " << a.dtype << ": expected a float32 or float64 vector of " << dim);
    OMLA_CHECK(a.shape.size() == 1 || (a.shape.size() == 2 && a.shape[0] == 1), key,
               "wrong rank (" << v.describe() << "): expected a float vector of " << dim);
    values.resize(size_t(a.elements()));
    for (size_t i = 0; i < values.size(); ++i) {
      if (a.itemsize() == 4) std::memcpy(&values[i], a.data.data() + 4 * i, 4);
      else {
        double d;
        std::memcpy(&d, a.data.data() + 8 * i, 8);
        values[i] = float(d);
      }
    }
  } else if (v.type == Value::Type::kList) {
    for (auto& e : v.list) {
      OMLA_CHECK(e.type == Value::Type::kFloat || e.type == Value::Type::kInt, key,
                 "expected a list of numbers, found " << e.describe());
      values.push_back(e.type == Value::Type::kFloat ? float(e.real) : float(e.integer));
    }
  } else {
    OMLA_FAIL(key, "expected a float vector of " << dim << ", got " << v.describe());
  }
  OMLA_CHECK(int(values.size()) == dim, key,
             "wrong size " << values.size() << ": the policy reads a state of " << dim << " values");
  for (size_t i = 0; i < values.size(); ++i)
    OMLA_CHECK(std::isfinite(values[i]), key, "value " << i << " is " << values[i] << ": expected finite numbers");
  return torch::from_blob(values.data(), {1, dim}, torch::kFloat32).clone();
}

std::string text_value(const Value& v, const std::string& key, const char* what) {
  OMLA_CHECK(v.type == Value::Type::kString || v.type == Value::Type::kBytes, key,
             "expected " << what << ", got " << v.describe());
  return std::string(v.text);
}

}  // namespace

void KeyMap::set(const std::string& assignment) {
  auto eq = assignment.find('=');
  OMLA_CHECK(eq != std::string::npos && eq > 0 && eq + 1 < assignment.size(), "--keys",
             "'" << assignment << "' is not name=key (e.g. image=observation/agentview)");
  std::string* f = field_of(*this, assignment.substr(0, eq));
  OMLA_CHECK(f != nullptr, "--keys",
             "unknown input '" << assignment.substr(0, eq)
                               << "': one of image, wrist_image, state, prompt, task, reset, seed, seed_stream");
  *f = assignment.substr(eq + 1);
}

nlohmann::json KeyMap::to_json() const {
  return {{"image", image}, {"wrist_image", wrist_image},
          {"state", state}, {"prompt", prompt},
          {"task", task},   {"reset", reset},
          {"seed", seed},   {"seed_stream", seed_stream}};
}

Request parse_request(const Message& m, const KeyMap& keys, const model::PolicyConfig& cfg) {
  Request r;
  r.inputs.cameras.push_back(image_input(required(m, keys.image, "the agent-view image"), keys.image, cfg.image_size));
  if (cfg.cameras > 1)
    r.inputs.cameras.push_back(
        image_input(required(m, keys.wrist_image, "the wrist image"), keys.wrist_image, cfg.image_size));
  r.inputs.proprio = state_input(required(m, keys.state, "the robot state"), keys.state, cfg.proprio_dim);
  r.prompt = text_value(required(m, keys.prompt, "the instruction"), keys.prompt, "the instruction as a string");
  if (const Value* t = optional_key(m, keys.task)) r.task = text_value(*t, keys.task, "an adapter's name as a string");
  if (const Value* v = optional_key(m, keys.reset)) {
    OMLA_CHECK(v->type == Value::Type::kBool, keys.reset, "expected true or false, got " << v->describe());
    r.reset = v->boolean;
  }
  if (const Value* v = optional_key(m, keys.seed)) {
    OMLA_CHECK(v->type == Value::Type::kInt && !v->negative, keys.seed,
               "expected a non-negative integer, got " << v->describe());
    r.seed = v->uinteger;
  }
  if (const Value* v = optional_key(m, keys.seed_stream)) {
    OMLA_CHECK(v->type == Value::Type::kInt && !v->negative, keys.seed_stream,
               "expected a non-negative integer, got " << v->describe());
    r.seed_stream = v->uinteger;
  }
  return r;
}

}  // namespace omla::serve
