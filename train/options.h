// Settings of `omla pretrain` and `omla adapt` (torch-free; the verbs bind every field to a flag).
// Defaults make the small-preset quickstart feasible on 2 CPU cores; `PaperValues` are the paper's.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/columns.h"
#include "core/task_split.h"
#include "formats/store_spec.h"
#include "model/config.h"

namespace omla::model {
class PerFrameEncoderImpl;
}

namespace omla::train {

// Optimizer and schedule of one training phase: AdamW, cosine from lr to lr_min, gradient clipping.
struct OptimOptions {
  double lr = 1e-4;
  double lr_min = 1e-5;  // end of the cosine schedule (cosine = false: constant lr)
  bool cosine = true;
  double weight_decay = 1e-4;
  int batch = 32;          // windows per optimizer step (global, over all ranks)
  double grad_clip = 100;  // max total gradient norm (0 = no clipping)
  double ema = 0;  // the run evaluates and saves its weights' moving average of this decay (train::WeightAverage;
                   // 0 = the last step's weights)
  nlohmann::json to_json() const;
};

// What every run shares: seeds, threads, device, logging, resume checkpoints, divergence checks.
struct RunOptions {
  uint64_t seed = 0;
  int threads = 1;  // torch intra-op threads (measured default: see docs/train.md)
  std::string device = "cpu";
  int64_t log_every = 10;          // optimizer steps between metrics lines
  int64_t checkpoint_every = 200;  // optimizer steps between resume checkpoints (also at every epoch end)
  double explode_grad_norm = 1e6;  // a gradient norm above this (or a non-finite loss) stops the run
  // test hooks (not flags of the verbs' --help defaults worth changing)
  int64_t stop_after_steps = -1;    // return after this many optimizer steps of this invocation, as if killed
  int64_t inject_nan_at_step = -1;  // make the loss NaN at this global optimizer step
  nlohmann::json to_json() const;
};

// `omla pretrain`: multitask behaviour cloning of the whole policy from images.
struct PretrainOptions {
  std::string store;
  std::string out;               // the base checkpoint written
  std::string preset = "small";  // model preset: small or paper
  std::string encoder = "A0";    // A0 (ViLT) or A1 (ResNet)
  bool text_film = false;        // A0: FiLM of the patch tokens by the task (PolicyConfig::text_film)
  bool resnet_film = true;       // A1: FiLM of the ResNet blocks by the task (PolicyConfig::resnet_film)
  bool task_token = true;        // the sequence part reads the task as a token (PolicyConfig::task_token)
  int resnet_stride = 4;         // A1: the stem's downsampling, 1, 2, 4 or 8 (PolicyConfig::resnet_stride)
  int resnet_width = 0;          // A1: layer 1's channels (PolicyConfig::resnet_width; 0 = the preset's)
  int history = 0;               // steps the policy sees (PolicyConfig::history; 0 = the preset's 10)
  int gmm_modes = 0;             // mixture components of the action head (PolicyConfig::gmm_modes; 0 = the preset's 5)
  int image_size = 0;  // camera images' side in pixels (PolicyConfig::image_size; 0 = the preset's; the store's)
  int chunk = 5;                 // actions predicted per step, executed temporally ensembled (PolicyConfig::chunk;
                                 // 5 measured best of 1, 5, 10, 20: docs/train.md, session 8)
  std::vector<int64_t> tasks = pretrain_task_indices();  // store task indices
  int64_t demos = 0;                                     // episodes per task (first N of the train set), 0 = all
  int64_t steps = 300;                                   // phase 1: optimizer steps end to end from images
  int window = 0;               // phase 1: steps per training window (0 = the policy's history; 1 = frame-level)
  OptimOptions optim;           // lr 1e-4, wd 1e-4, batch 32, cosine to 1e-5, clip 100
  int64_t sequence_epochs = 0;  // phase 2: epochs of the sequence part on the frozen per-frame part's tokens (0 = none)
  int sequence_batch = 64;      // phase 2: windows per step
  double sequence_lr = 0;       // phase 2: AdamW lr, cosine to a tenth (0 = optim.lr)
  int64_t eval_every = 0;  // closed-loop evaluation of the base every n steps of either phase (0 = never; needs a hook)
  double goal_loss = 0;    // phase 1: weight of the grasp-point loss on f_ve (0 = none; ImageData::use_grasp_goals)
  std::string goal_key = "observation.state.ee_pos";  // the gripper position column the grasp points come from
  double object_loss = 0;  // phase 1: weight of the object-position loss on f_ve (0 = none; use_object_positions)
  std::string object_key = "observation.state.objects";  // per step and object: x, y, z, 1 when in the scene
  int object_keypoints = 0;             // A1: the object head reads this many keypoints of its own a camera (0 = f_ve)
  int object_cameras = 0;               // A1: the object head reads the first this many cameras (0 = all)
  bool goal_select = false;             // the grasp point picked among the object head's objects by the task, an
                                        // input of the proprio token (PolicyConfig::goal_select; needs both losses)
  std::string init;                     // start from this checkpoint (its sizes, weights and statistics); "" = fresh
  std::vector<std::string> train_only;  // phase 1 trains only parameters whose name contains one of these ("" = all)
  double jitter = 0.3;                  // colour jitter
  int shift = 4;                        // random shift (pad + crop), pixels
  std::vector<std::string> cameras = default_camera_keys();
  std::vector<std::string> proprio = default_proprio_keys();
  model::TextEncoderOptions text;  // dim = the preset's text_dim
  int64_t save_every = 0;          // also write <out>.step_<n>.safetensors every n steps (0 = no)
  RunOptions run;
  nlohmann::json to_json() const;
};

// Meta-learning settings of OMLA (Algorithm 1).
struct MetaOptions {
  int64_t iterations = 200;  // meta iterations per adaptation task (paper code: 10,000)
  int meta_batch = 4;        // meta tasks per iteration (each: its own inner step)
  int support = 5;           // b: meta-train windows per meta task
  int half_window = 10;      // s: meta-train windows start in [m - s, m + s]
  int inner_steps = 1;
  double inner_lr = 0.4;              // alpha (initial value when learnable)
  bool learn_inner_lr = true;         // one learnable alpha per adapter tensor (the authors' code)
  bool first_order = false;           // first-order MAML: no gradient through the inner step
  std::string anchor = "feature";     // feature: nearest f_ve frame (the paper); index: the same step (authors' code)
  std::string train_data = "anchor";  // anchor: b windows around m; trajectory: every window of episode i
  double outer_lr = 1e-4;             // outer AdamW (constant)
  double outer_weight_decay = 1e-4;
  double grad_clip = 100;
  int threads =
      2;  // threads running the meta tasks of one iteration in parallel (measured: docs/train.md), when not batched
  bool batch_tasks = true;  // the meta tasks of an iteration in one batched forward (stacked adapters; up to 32 windows
                            // each); false: one forward each
  nlohmann::json to_json() const;
};

// Fine-tuning defaults of `omla adapt`: lr 0 = the method's default.
inline OptimOptions adapt_optim() {
  OptimOptions o;
  o.lr = 0;
  return o;
}

// The fine-tuning rate `omla adapt` uses: optim.lr, or for 0 the method's default (3e-4 adapters, 1e-4 whole model).
inline double finetune_lr(const OptimOptions& optim, bool adapters) {
  return optim.lr > 0 ? optim.lr : (adapters ? 3e-4 : 1e-4);
}

// `omla adapt`: continual adaptation over a task sequence.
struct AdaptOptions {
  std::string method = "omla";  // a registered method: omla | lora | er | seqft (core/methods.h)
  std::string store;
  std::string base;                                   // base checkpoint
  std::string out;                                    // run folder (core/run_layout.h)
  std::string encoder;                                // feature cache id (empty: the cache made by `base`)
  std::vector<int64_t> tasks = adapt_task_indices();  // adaptation order (store task indices)
  std::vector<int64_t> pretrain_tasks = pretrain_task_indices();
  int64_t demos = 20;                  // episodes per adaptation task (5, 10, 20)
  int64_t pretrain_demos = 0;          // episodes per pretraining task in D (0 = all)
  std::string meta_tasks = "all";      // all: D grows with each task; pretrain: S2 (pretraining only)
  std::string scope = "sequence";      // sequence (from the cache) or all (from images; adapters also on
                                       // the per-frame part's film and visual_out linears)
  model::LoraOptions lora;             // rank 32, alpha 32, q v ff1 ff2 (model/config.h)
  int64_t epochs = 10;                 // fine-tuning epochs per task (paper: 50)
  int64_t save_every = 5;              // epochs between epoch files (the last epoch is always saved)
  OptimOptions optim = adapt_optim();  // lr 0 = the method's default (3e-4 adapters, 1e-4 whole model)
  MetaOptions meta;
  int64_t replay_windows = 1000;  // ER: first windows kept per earlier task
  int replay_batch = 32;          // ER: replay windows per step (beside optim.batch new ones)
  double goal_loss = 0;           // scope all: weight of the grasp-point loss (pretrain --goal-loss)
  std::string goal_key = "observation.state.ee_pos";  // scope all: the gripper position column of the grasp points
  // scope all, a goal_select base: the object states that name the object each demo grasps (where the store has them)
  std::string object_key = "observation.state.objects";
  std::vector<std::string> cameras = default_camera_keys();  // scope all
  std::vector<std::string> proprio;  // scope all; empty: the base's (model::PolicyConfig::proprio_keys)
  RunOptions run;
  nlohmann::json to_json() const;
};

// The LoRA options the adapters of `o` get: o.lora, with --scope all also on the film and visual_out linears
// `frame` has (unless the targets already name a per-frame slot).
model::LoraOptions adapter_lora_options(const AdaptOptions& o, const model::PerFrameEncoderImpl& frame);

// The paper's adaptation protocol, the one definition behind `omla adapt --paper` and `omla experiment paper`
// (docs/train.md, "The paper's values", says where each comes from).
struct PaperValues {
  int64_t demos = 20;               // episodes per adaptation task (paper, "Experiment Setup")
  int64_t epochs = 50;              // fine-tuning epochs per task (LIBERO's default, which the paper follows)
  int64_t save_every = 5;           // evaluated every 5 epochs (LIBERO)
  int64_t meta_iterations = 10000;  // meta iterations per task (the authors' code; the paper gives no number)
  int lora_rank = 32;               // rank 32, alpha 32 (paper, "Implementation Details": 0.23M parameters per adapter)
};

// Sets the PaperValues fields of `o` except those named in `keep` ("demos", "epochs", "save_every",
// "meta_iterations", "lora": the settings a user gave, which win).
void apply_paper_values(AdaptOptions& o, const std::vector<std::string>& keep = {});

}  // namespace omla::train
