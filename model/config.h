// The policy's configuration (sizes of every part) and the LoRA adapter options; torch-free, JSON serialisable.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/columns.h"

namespace omla::model {

// The visual encoder family: A0 = ViLT-style patch encoder + spatial transformer (the paper's main
// architecture), A1 = ResNet-18-style stem + two stages with FiLM, spatial softmax, linear.
enum class Encoder { A0, A1 };
std::string encoder_name(Encoder e);             // "A0" / "A1"
Encoder parse_encoder(const std::string& name);  // throws omla::Error on anything else

// Every size of the policy. `PolicyConfig::preset("paper")` is the paper's (reference.md sections 1-2),
// `preset("small")` the CPU-friendly one with the same structure. Fields are plain; validate() checks them.
struct PolicyConfig {
  std::string preset = "paper";  // name it was made from (informative)
  Encoder encoder = Encoder::A0;
  // inputs
  int image_size = 128;  // H = W of every camera image
  int cameras = 2;       // agent view, eye in hand
  int proprio_dim = 9;   // joint 7 + gripper 2: the widths of proprio_keys
  // the store columns the proprio input concatenates, in order: what evaluation and serving build it from
  std::vector<std::string> proprio_keys = default_proprio_keys();
  int action_dim = 7;
  int text_dim = 768;  // task embedding size E (BERT pooled = 768)
  // temporal (sequence) part
  int embed = 64;    // D: token size of the temporal transformer
  int history = 10;  // C: steps per window
  int temporal_layers = 4;
  int temporal_heads = 6;
  int temporal_head_dim = 64;
  int temporal_mlp = 256;
  double dropout = 0.1;  // attention, residual and FF dropout of both transformers
  int proprio_hidden = 512;
  // A0: patch encoder + spatial transformer
  int patch_stem_channels = 64;  // Conv7x7 s2 output channels
  int patch_size = 8;            // second conv kernel = stride (patches = (image_size/2/patch_size)^2)
  int spatial_embed = 128;
  int spatial_layers = 7;
  int spatial_heads = 8;
  int spatial_head_dim = 120;
  int spatial_mlp = 256;
  bool text_film = false;   // A0: FiLM of every patch token by the task (language-conditioned patches)
  bool goal_head = false;   // a head f_ve -> the grasp point (3), trained as pretraining's auxiliary loss
  int object_head = 0;      // a head f_ve -> positions (object_head, 3) of every object, an auxiliary loss (0: none)
  // A1: the object head reads keypoints of its own, this many a camera from the last feature map (spatial softmax),
  // instead of f_ve: the ResNet learns every object while the task's keypoints stay free (0: it reads f_ve)
  int object_keypoints = 0;
  // A1: the object head reads the first this many cameras only (0 = all): an eye-in-hand view sees few objects
  int object_cameras = 0;
  // the grasp point as one of the object head's objects, picked by the task (a softmax over a Linear of it, an
  // adaptable slot), and fed to the proprio token: a new task's adapters then only pick which object (goal_head and
  // object_head needed)
  bool goal_select = false;
  // the sequence part reads the task as a token; false: that token is a learned constant and the task enters through
  // the per-frame part only (FiLM, goal_select's choice), so a new instruction meets no weights it never trained
  bool task_token = true;
  bool resnet_film = true;  // A1: FiLM of the ResNet blocks by the task; false: task-agnostic visual features (the
                            // task enters through the task token or goal_select's choice, where adapters re-select)
  // A1: ResNet-18 stem + layer1 (width) + layer2 (2*width), FiLM, spatial softmax (width keypoints)
  int resnet_width = 64;
  // A1: the stem's downsampling before layer1: 4 = ResNet's 7x7 stride-2 conv and 3x3 max-pool, 2 = the conv without
  // the pool, 1 = a stride-1 conv (small objects keep their shape on a finer grid; layer1 costs 4x / 16x), 8 = a
  // stride-4 conv and the pool (twice the pixels on layer1's grid of stride 4: 128 px costs what 64 px does)
  int resnet_stride = 4;
  // GMM head
  int gmm_modes = 5;
  int head_hidden = 1024;
  int head_layers = 2;   // hidden layers of the trunk: Linear(D,h)-ReLU-[Linear(h,h)-ReLU]x(layers-1)-Linear(h,h)
  double min_std = 0.1;  // std = scale * (softplus(.) + min_std), scale = each action dimension's half range
  // action chunking (ACT): each step predicts the next `chunk` actions as one distribution over (chunk * A);
  // control executes their temporal ensemble, weight exp(-chunk_decay * i) for the i-th oldest prediction
  int chunk = 1;
  double chunk_decay = 0.01;

  // "paper" or "small" with the given encoder; throws omla::Error for another name.
  static PolicyConfig make(const std::string& preset, Encoder encoder = Encoder::A0);
  void validate() const;  // throws omla::Error naming the bad field

  int patches_per_camera() const;  // A0: (image_size / 2 / patch_size)^2
  int image_tokens() const;        // image tokens per frame: A0 1 (the spatial token), A1 one per camera
  int frame_tokens() const;        // per-frame tokens cached for the sequence part: image tokens + 1 proprio
  int step_tokens() const;         // tokens per step in the temporal transformer: [ACT, task] + frame tokens
  int visual_dim() const;          // F, size of f_ve = image_tokens() * embed
  int object_input_dim() const;    // what the object head reads: D or 2 * object_keypoints a camera it reads (A0: F)
  int object_head_cameras() const;  // the cameras the object head reads: object_cameras, or all
  int head_dim() const;            // what the head predicts per step: chunk * action_dim

  nlohmann::json to_json() const;
  static PolicyConfig from_json(const nlohmann::json& j);  // missing keys keep the paper defaults
};

// What the policy knows of each action dimension, measured on the pretraining demos: its kind and its
// range. Continuous dimensions are learned normalised to [low, high]; binary ones (only two values, e.g.
// a gripper's -1/+1) as a Bernoulli; fixed ones (range below kFixedTolerance) output as low.
struct ActionSpec {
  enum Kind : int { kContinuous = 0, kFixed = 1, kBinary = 2 };
  static constexpr float kFixedTolerance = 1e-3f;  // a range at most this wide is a constant
  std::vector<int> kind;                           // (A,)
  std::vector<float> low, high;                    // (A,)
  // continuous over [-1, 1] in every dimension (what an untrained policy assumes)
  static ActionSpec uniform(int action_dim);
  // From the values of every step, row-major (steps, A): the range of each dimension and its kind.
  static ActionSpec measure(const std::vector<float>& actions, int64_t action_dim);
  std::vector<int64_t> dims(Kind k) const;  // the dimensions of that kind, ascending
  std::string describe() const;             // "fixed 3 4 (at 0 0); binary 6 (-1/1)" or "all continuous"
  void validate(int action_dim) const;      // throws omla::Error naming "actions"
  ActionSpec tiled(int times) const;        // the spec of `times` consecutive actions (a chunk): (times * A,)
};

// The training targets of action chunking: row s of `actions` (steps, A) followed by the next chunk - 1 rows
// of its episode, the episode's last action repeated past its end (the robot holds still): (steps, chunk * A).
// `episode_ends` are the exclusive end rows of the episodes, ascending, the last one = steps.
std::vector<float> chunk_actions(const std::vector<float>& actions, int64_t action_dim,
                                 const std::vector<int64_t>& episode_ends, int chunk);

// LoRA adapter options: LoraOptions().rank(32).alpha(32).dropout(0).targets({"q", "v", "ff1", "ff2"}).
// A target is a kind ("q", "k", "v", "out", "ff1", "ff2" of every temporal layer; "head" = every trunk
// linear of the GMM head) or one slot's full name ("temporal.2.q", "head.trunk.0").
struct LoraOptions {
  LoraOptions& rank(int r) {
    rank_ = r;
    return *this;
  }
  LoraOptions& alpha(double a) {
    alpha_ = a;
    return *this;
  }
  LoraOptions& dropout(double p) {
    dropout_ = p;
    return *this;
  }
  LoraOptions& targets(std::vector<std::string> t) {
    targets_ = std::move(t);
    return *this;
  }
  int rank() const { return rank_; }
  double alpha() const { return alpha_; }
  double dropout() const { return dropout_; }
  const std::vector<std::string>& targets() const { return targets_; }
  double scaling() const { return alpha_ / rank_; }  // applied to B A x

  void validate() const;  // throws omla::Error naming the bad field
  nlohmann::json to_json() const;
  static LoraOptions from_json(const nlohmann::json& j);

 private:
  int rank_ = 32;
  double alpha_ = 32;
  double dropout_ = 0;
  std::vector<std::string> targets_ = {"q", "v", "ff1", "ff2"};
};

// Where the task embedding comes from: "hashed" (built-in, deterministic, no weights) or "torchscript"
// (a TorchScript module file whose forward(List[str]) -> Tensor (N, E), e.g. an exported BERT wrapper).
struct TextEncoderOptions {
  std::string kind = "hashed";
  std::string path;   // the TorchScript file for kind "torchscript"
  int dim = 768;      // E; must equal PolicyConfig::text_dim
  uint64_t seed = 0;  // hashed: the projection's seed

  nlohmann::json to_json() const;
  static TextEncoderOptions from_json(const nlohmann::json& j);
};

}  // namespace omla::model
