// PolicyConfig presets, validation and JSON; LoraOptions and TextEncoderOptions JSON.
#include "model/config.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "core/check.h"

namespace omla::model {

ActionSpec ActionSpec::uniform(int action_dim) {
  ActionSpec s;
  s.kind.assign(size_t(action_dim), kContinuous);
  s.low.assign(size_t(action_dim), -1.f);
  s.high.assign(size_t(action_dim), 1.f);
  return s;
}

ActionSpec ActionSpec::measure(const std::vector<float>& actions, int64_t A) {
  OMLA_CHECK(A > 0 && actions.size() % size_t(A) == 0, "actions",
             "action values do not form (steps, " << A << ") rows");
  const size_t n = actions.size() / size_t(A);
  ActionSpec s = uniform(int(A));
  if (n == 0) return s;
  for (int64_t d = 0; d < A; ++d) {
    float lo = INFINITY, hi = -INFINITY;
    for (size_t r = 0; r < n; ++r) {
      float v = actions[r * size_t(A) + size_t(d)];
      OMLA_CHECK(std::isfinite(v), "actions", "action dimension " << d << " is not finite at step " << r);
      lo = std::min(lo, v);
      hi = std::max(hi, v);
    }
    // two values only (both ends): a switch such as the gripper, learned as a Bernoulli
    bool two_valued = hi - lo > kFixedTolerance;
    for (size_t r = 0; r < n && two_valued; ++r) {
      float v = actions[r * size_t(A) + size_t(d)];
      two_valued = std::abs(v - lo) <= 1e-6f || std::abs(v - hi) <= 1e-6f;
    }
    s.low[size_t(d)] = lo;
    s.high[size_t(d)] = hi;
    s.kind[size_t(d)] = hi - lo <= kFixedTolerance ? kFixed : two_valued ? kBinary : kContinuous;
  }
  return s;
}

std::vector<int64_t> ActionSpec::dims(Kind k) const {
  std::vector<int64_t> out;
  for (size_t d = 0; d < kind.size(); ++d)
    if (kind[d] == k) out.push_back(int64_t(d));
  return out;
}

std::string ActionSpec::describe() const {
  std::ostringstream o;
  auto fixed = dims(kFixed), binary = dims(kBinary);
  if (!fixed.empty()) {
    o << "fixed";
    for (auto d : fixed) o << " " << d;
    o << " (at";
    for (auto d : fixed) o << " " << low[size_t(d)];
    o << ")";
  }
  if (!binary.empty()) {
    o << (fixed.empty() ? "" : "; ") << "binary";
    for (auto d : binary) o << " " << d;
    o << " (";
    for (size_t i = 0; i < binary.size(); ++i)
      o << (i ? " " : "") << low[size_t(binary[i])] << "/" << high[size_t(binary[i])];
    o << ")";
  }
  return fixed.empty() && binary.empty() ? "all continuous" : o.str();
}

void ActionSpec::validate(int A) const {
  OMLA_CHECK(int(kind.size()) == A && int(low.size()) == A && int(high.size()) == A, "actions",
             "the action spec needs " << A << " entries per field, got " << kind.size() << ", " << low.size() << ", "
                                      << high.size());
  for (int d = 0; d < A; ++d) {
    OMLA_CHECK(kind[size_t(d)] >= kContinuous && kind[size_t(d)] <= kBinary, "actions",
               "unknown kind of dimension " << d);
    OMLA_CHECK(std::isfinite(low[size_t(d)]) && std::isfinite(high[size_t(d)]) && low[size_t(d)] <= high[size_t(d)],
               "actions",
               "dimension " << d << " has no finite range [" << low[size_t(d)] << ", " << high[size_t(d)] << "]");
  }
}

std::string encoder_name(Encoder e) { return e == Encoder::A0 ? "A0" : "A1"; }

Encoder parse_encoder(const std::string& name) {
  if (name == "A0" || name == "a0" || name == "vit") return Encoder::A0;
  if (name == "A1" || name == "a1" || name == "resnet") return Encoder::A1;
  OMLA_FAIL("encoder", "unknown encoder '" << name << "'; use A0 (ViT) or A1 (ResNet-18)");
}

PolicyConfig PolicyConfig::make(const std::string& preset, Encoder encoder) {
  PolicyConfig c;
  c.encoder = encoder;
  c.preset = preset;
  if (preset == "paper") return c;
  OMLA_CHECK(preset == "small", "preset", "unknown preset '" << preset << "'; use paper or small");
  c.image_size = 64;
  c.text_dim = 128;
  c.embed = 32;
  c.temporal_layers = 2;
  c.temporal_heads = 2;
  c.temporal_head_dim = 16;
  c.temporal_mlp = 64;
  c.proprio_hidden = 64;
  c.patch_stem_channels = 16;
  c.patch_size = 8;
  c.spatial_embed = 32;
  c.spatial_layers = 2;
  c.spatial_heads = 2;
  c.spatial_head_dim = 16;
  c.spatial_mlp = 64;
  c.resnet_width = 16;
  c.head_hidden = 128;
  return c;
}

void PolicyConfig::validate() const {
  auto positive = [](int v, const char* field) { OMLA_CHECK(v > 0, field, field << " must be positive, got " << v); };
  positive(image_size, "image_size");
  positive(cameras, "cameras");
  positive(proprio_dim, "proprio_dim");
  OMLA_CHECK(!proprio_keys.empty(), "proprio_keys", "the policy reads at least one proprio column");
  positive(action_dim, "action_dim");
  positive(text_dim, "text_dim");
  positive(embed, "embed");
  positive(history, "history");
  positive(temporal_layers, "temporal_layers");
  positive(temporal_heads, "temporal_heads");
  positive(temporal_head_dim, "temporal_head_dim");
  positive(temporal_mlp, "temporal_mlp");
  positive(proprio_hidden, "proprio_hidden");
  positive(gmm_modes, "gmm_modes");
  positive(head_hidden, "head_hidden");
  positive(head_layers, "head_layers");
  positive(chunk, "chunk");
  OMLA_CHECK(chunk_decay >= 0, "chunk_decay", "chunk_decay must be at least 0, got " << chunk_decay);
  OMLA_CHECK(dropout >= 0 && dropout < 1, "dropout", "dropout must be in [0, 1), got " << dropout);
  OMLA_CHECK(object_head >= 0, "object_head", "object_head must be at least 0, got " << object_head);
  OMLA_CHECK(object_keypoints >= 0, "object_keypoints",
             "object_keypoints must be at least 0, got " << object_keypoints);
  OMLA_CHECK(object_keypoints == 0 || encoder == Encoder::A1, "object_keypoints",
             "object keypoints are A1's (a ResNet feature map); A0 has none");
  OMLA_CHECK(object_keypoints == 0 || object_head > 0, "object_keypoints",
             "object keypoints feed the object head: object_head must be positive");
  OMLA_CHECK(object_cameras >= 0 && object_cameras <= cameras, "object_cameras",
             "object_cameras is 0 (all) to cameras = " << cameras << ", got " << object_cameras);
  OMLA_CHECK(object_cameras == 0 || encoder == Encoder::A1, "object_cameras",
             "A0's image token holds every camera: object_cameras must be 0");
  OMLA_CHECK(!goal_select || (goal_head && object_head > 0), "goal_select",
             "goal_select picks the grasp point among the object head's objects: it needs goal_head and object_head");
  OMLA_CHECK(task_token || goal_select || (encoder == Encoder::A0 ? text_film : resnet_film), "task_token",
             "without its task token the policy reads the task through FiLM or goal_select only: enable one");
  OMLA_CHECK(min_std > 0, "min_std", "min_std must be positive, got " << min_std);
  OMLA_CHECK(embed % 2 == 0, "embed", "embed must be even (sinusoidal position encoding), got " << embed);
  if (encoder == Encoder::A0) {
    positive(patch_stem_channels, "patch_stem_channels");
    positive(patch_size, "patch_size");
    positive(spatial_embed, "spatial_embed");
    positive(spatial_layers, "spatial_layers");
    positive(spatial_heads, "spatial_heads");
    positive(spatial_head_dim, "spatial_head_dim");
    positive(spatial_mlp, "spatial_mlp");
    OMLA_CHECK(image_size % (2 * patch_size) == 0, "image_size",
               "A0 needs image_size divisible by 2 * patch_size = " << 2 * patch_size << ", got " << image_size);
  } else {
    positive(resnet_width, "resnet_width");
    OMLA_CHECK(resnet_stride == 1 || resnet_stride == 2 || resnet_stride == 4 || resnet_stride == 8, "resnet_stride",
               "resnet_stride is 1, 2, 4 or 8 (the stem's downsampling), got " << resnet_stride);
    OMLA_CHECK(image_size >= 16 && image_size % 8 == 0, "image_size",
               "A1 needs image_size >= 16 and divisible by 8, got " << image_size);
  }
}

int PolicyConfig::patches_per_camera() const {
  int side = image_size / 2 / patch_size;
  return side * side;
}
int PolicyConfig::image_tokens() const { return encoder == Encoder::A0 ? 1 : cameras; }
int PolicyConfig::frame_tokens() const { return image_tokens() + 1; }
int PolicyConfig::step_tokens() const { return 2 + frame_tokens(); }
int PolicyConfig::visual_dim() const { return image_tokens() * embed; }
int PolicyConfig::object_head_cameras() const { return object_cameras > 0 ? object_cameras : cameras; }
int PolicyConfig::object_input_dim() const {
  if (encoder == Encoder::A0) return visual_dim();
  return object_head_cameras() * (object_keypoints > 0 ? 2 * object_keypoints : embed);
}
int PolicyConfig::head_dim() const { return chunk * action_dim; }

// the fields every JSON copy of a config holds (clang-format reflows this macro differently on every pass)
// clang-format off
#define OMLA_CONFIG_FIELDS(X)                                                                                \
  X(image_size) X(cameras) X(proprio_dim) X(action_dim) X(text_dim) X(embed) X(history) X(temporal_layers)   \
  X(temporal_heads) X(temporal_head_dim) X(temporal_mlp) X(dropout) X(proprio_hidden) X(patch_stem_channels) \
  X(patch_size) X(spatial_embed) X(spatial_layers) X(spatial_heads) X(spatial_head_dim) X(spatial_mlp)       \
  X(text_film) X(goal_head) X(object_head) X(object_keypoints) X(object_cameras) X(goal_select) X(task_token) X(resnet_film) X(resnet_width) X(resnet_stride) X(gmm_modes) X(head_hidden)      \
  X(head_layers) X(min_std) X(chunk) X(chunk_decay)
// clang-format on

nlohmann::json PolicyConfig::to_json() const {
  nlohmann::json j;
  j["preset"] = preset;
  j["encoder"] = encoder_name(encoder);
#define X(f) j[#f] = f;
  OMLA_CONFIG_FIELDS(X)
#undef X
  j["proprio_keys"] = proprio_keys;
  return j;
}

PolicyConfig PolicyConfig::from_json(const nlohmann::json& j) {
  OMLA_CHECK(j.is_object(), "policy config", "policy config must be a JSON object");
  PolicyConfig c;
  try {
    if (j.contains("preset")) c.preset = j.at("preset").get<std::string>();
    if (j.contains("encoder")) c.encoder = parse_encoder(j.at("encoder").get<std::string>());
#define X(f) \
  if (j.contains(#f)) j.at(#f).get_to(c.f);
    OMLA_CONFIG_FIELDS(X)
#undef X
    // a checkpoint from before the keys were recorded read the default columns
    if (j.contains("proprio_keys")) c.proprio_keys = j.at("proprio_keys").get<std::vector<std::string>>();
  } catch (const nlohmann::json::exception& e) {
    OMLA_FAIL("policy config", "bad policy config: " << e.what());
  }
  c.validate();
  return c;
}

ActionSpec ActionSpec::tiled(int times) const {
  OMLA_CHECK(times > 0, "chunk", "a chunk has at least one action, got " << times);
  ActionSpec t;
  for (int i = 0; i < times; ++i) {
    t.kind.insert(t.kind.end(), kind.begin(), kind.end());
    t.low.insert(t.low.end(), low.begin(), low.end());
    t.high.insert(t.high.end(), high.begin(), high.end());
  }
  return t;
}

std::vector<float> chunk_actions(const std::vector<float>& actions, int64_t action_dim,
                                 const std::vector<int64_t>& episode_ends, int chunk) {
  OMLA_CHECK(chunk > 0, "chunk", "a chunk has at least one action, got " << chunk);
  OMLA_CHECK(action_dim > 0 && actions.size() % size_t(action_dim) == 0, "actions",
             actions.size() << " action values are not whole steps of " << action_dim);
  const int64_t steps = int64_t(actions.size()) / action_dim;
  OMLA_CHECK(!episode_ends.empty() && episode_ends.back() == steps, "actions",
             "the episodes end at row " << (episode_ends.empty() ? 0 : episode_ends.back()) << ", not at the " << steps
                                        << " action rows");
  if (chunk == 1) return actions;
  std::vector<float> out(size_t(steps * chunk * action_dim));
  int64_t start = 0;
  for (int64_t end : episode_ends) {
    OMLA_CHECK(end >= start, "actions", "episode ends must ascend");
    for (int64_t s = start; s < end; ++s)
      for (int j = 0; j < chunk; ++j)
        std::copy_n(actions.data() + std::min(s + j, end - 1) * action_dim, action_dim,
                    out.data() + (s * chunk + j) * action_dim);
    start = end;
  }
  return out;
}

void LoraOptions::validate() const {
  OMLA_CHECK(rank_ > 0, "rank", "LoRA rank must be positive, got " << rank_);
  OMLA_CHECK(alpha_ > 0, "alpha", "LoRA alpha must be positive, got " << alpha_);
  OMLA_CHECK(dropout_ >= 0 && dropout_ < 1, "dropout", "LoRA dropout must be in [0, 1), got " << dropout_);
  OMLA_CHECK(!targets_.empty(), "targets", "LoRA needs at least one target");
}

nlohmann::json LoraOptions::to_json() const {
  return {{"rank", rank_}, {"alpha", alpha_}, {"dropout", dropout_}, {"targets", targets_}};
}

LoraOptions LoraOptions::from_json(const nlohmann::json& j) {
  LoraOptions o;
  try {
    if (j.contains("rank")) o.rank(j.at("rank").get<int>());
    if (j.contains("alpha")) o.alpha(j.at("alpha").get<double>());
    if (j.contains("dropout")) o.dropout(j.at("dropout").get<double>());
    if (j.contains("targets")) o.targets(j.at("targets").get<std::vector<std::string>>());
  } catch (const nlohmann::json::exception& e) {
    OMLA_FAIL("lora options", "bad LoRA options: " << e.what());
  }
  o.validate();
  return o;
}

nlohmann::json TextEncoderOptions::to_json() const {
  return {{"kind", kind}, {"path", path}, {"dim", dim}, {"seed", seed}};
}

TextEncoderOptions TextEncoderOptions::from_json(const nlohmann::json& j) {
  TextEncoderOptions o;
  try {
    if (j.contains("kind")) o.kind = j.at("kind").get<std::string>();
    if (j.contains("path")) o.path = j.at("path").get<std::string>();
    if (j.contains("dim")) o.dim = j.at("dim").get<int>();
    if (j.contains("seed")) o.seed = j.at("seed").get<uint64_t>();
  } catch (const nlohmann::json::exception& e) {
    OMLA_FAIL("text encoder options", "bad text encoder options: " << e.what());
  }
  return o;
}

}  // namespace omla::model
