// `omla experiment`: the whole pipeline as one reproducible job — simulator demos, ingest, pretraining,
// feature cache, continual adaptation with every method, closed-loop evaluation, the report. Each stage
// records what it was run with; a stage whose inputs and settings are unchanged is skipped, so an
// interrupted experiment continues where it stopped.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "model/config.h"
#include "train/options.h"

namespace omla::pipeline {

struct ExperimentConfig {
  std::string name = "experiment";
  std::string out = "out/experiment";  // everything goes below this folder
  std::string suite = "tabletop-object";
  std::string preset = "small";                // model preset
  std::vector<std::string> encoders = {"A0"};  // A0 and/or A1: more than one adds the encoder table
  std::vector<std::string> methods = {"er", "lora", "omla"};
  std::vector<int64_t> demo_counts = {20};  // demos per adaptation task; more than one adds the demo-count table
  std::vector<uint64_t> seeds = {0};        // training seeds (each a full continual run per method)
  std::string scenario = "default";  // default, S1 (pretrain on other_suite), S2 (meta-learn on pretraining data only)
  std::string other_suite = "tabletop-spatial";  // S1's pretraining suite
  int history = 0;                               // steps of history the policy sees (0 = the preset's 10)
  int gmm_modes = 0;                             // mixture components of the action head (0 = the preset's 5)
  int image_size = 0;  // camera images' side in pixels, as ingested and as the policy reads them (0 = the preset's)
  int chunk = train::PretrainOptions().chunk;    // actions predicted per step, executed temporally ensembled
  std::vector<std::string> proprio = train::PretrainOptions().proprio;  // the store columns of the proprio input
  double goal_loss = 0;                          // weight of pretraining's auxiliary grasp-point loss (0 = none)
  double object_loss = 0;  // weight of pretraining's auxiliary loss on every object's position (0 = none)
  bool text_film = false;                        // A0: FiLM of the patch tokens by the task
  int object_keypoints = 0;  // A1: keypoints of the object head's own a camera (0: it reads f_ve; PolicyConfig)
  int object_cameras = 0;    // A1: the object head reads the first this many cameras (0: all; PolicyConfig)
  bool goal_select = false;  // the grasp point picked among the object head's objects, read by the proprio token
                             // (PolicyConfig::goal_select; only where goal_loss and object_loss train both heads)
  bool task_token = true;    // the sequence part reads the task as a token (PolicyConfig::task_token)
  bool resnet_film = true;   // A1: FiLM of the ResNet blocks by the task; false: task-agnostic visual features
  int resnet_stride = 4;     // A1: the stem's downsampling, 1, 2, 4 or 8 (PolicyConfig)
  int resnet_width = 0;      // A1: layer 1's channels (0 = the preset's: 16 small, 64 paper)
  int64_t pretrain_demos = 20;                   // demos per pretraining task
  // fraction of the recorded demos whose target slips out of the fingers once and is grasped again
  // (sim::ExpertOptions::slip_rate): demos of the recovery after a missed grasp
  double demo_slip = 0;
  int64_t pretrain_steps = 1500;                 // phase 1: end to end from images
  double pretrain_lr = 1e-3;                     // AdamW, cosine to a tenth
  int pretrain_batch = 32;                       // phase 1 windows per step
  int pretrain_window = 0;                       // phase 1 steps per window (0 = the policy's history, 1 = frame-level)
  int pretrain_shift = train::PretrainOptions().shift;  // phase 1 augmentation: random shift (pad + crop), pixels
  double pretrain_ema = 0;  // both phases: the base is the weights' moving average of this decay (0 = the last step's)
  int64_t sequence_epochs = 0;                   // phase 2: epochs of the sequence part on the frozen per-frame tokens
  double sequence_lr = 0;                        // phase 2 lr (0 = pretrain_lr)
  int64_t curve_every = 0;  // the base's learning curve: closed-loop evaluation every n pretraining steps (0 = none)
  int curve_scenes = 4;     // scenes per pretraining task at each point of the curve
  int64_t epochs = 10;      // fine-tuning epochs per adaptation task
  int64_t save_every = 5;   // epochs between evaluated checkpoints
  int64_t meta_iterations = 200;
  int lora_rank = model::LoraOptions().rank();  // alpha = rank
  std::string adapt_scope = "sequence";         // sequence (from the feature cache) or all (from images; adapt --scope)
  double adapt_goal_loss = 0;                   // adapt_scope all: weight of the grasp-point loss while adapting
  double adapter_lr = 0;                        // the adapter methods' fine-tuning rate (0 = adapt's default, 3e-4)
  int adapt_batch = 32;                         // fine-tuning windows per step
  double adapt_ema = 0;  // fine-tuning: a task's epoch files are the weights' moving average of this decay (0 = off)
  // evaluation
  int scenes = 20;
  std::vector<uint64_t> eval_seeds = {0, 1, 2};
  int max_steps = 300;
  int threads = 0;  // cores the stages use (0 = all); the training stages take omla pretrain's and adapt's default
                    // (1, the fastest measured on 2 cores) unless it is set
  // after pretraining and the feature cache, the stages of independent runs (each method and seed's adaptation
  // and its evaluation, the base's evaluations) run this many at once, each on one thread (0 = one per core of
  // `threads`; 1 = one after another, each with all of `threads`). A job computes what its stages compute alone
  // on one thread: at the default threads the results are the same for any value
  int jobs = 0;
  bool maps = true;  // the t-SNE figure (needs an omla run)

  nlohmann::json to_json() const;
  static ExperimentConfig from_json(const nlohmann::json& j);  // missing keys keep the defaults
  // These settings with `settings`' keys replaced (checked as from_json checks a file).
  ExperimentConfig with(const nlohmann::json& settings) const;
  // "key=value" (`omla experiment --set`) as {key: value}: the value read as JSON (3, 1e-3, [1, 2], true), else
  // as a string (suite=tabletop-spatial).
  static nlohmann::json setting_from_text(const std::string& key_equals_value);
  // Built-in configurations: "quickstart" (small, minutes), "standard" (small, about an hour on 2 cores)
  // and "paper" (the paper's protocol on our suite), with `changes`' keys replaced (`--set`). A built-in may
  // carry a recipe for one suite: it applies where the changes leave the suite as that one.
  static ExperimentConfig builtin(const std::string& name, const nlohmann::json& changes = nlohmann::json::object());
  // The settings built-in `name` sets for `suite` over its own (an empty object where it carries no recipe for it).
  static nlohmann::json builtin_recipe(const std::string& name, const std::string& suite);
};

struct ExperimentReport {
  std::string report_md, report_html;
  std::string table;  // Table I as markdown
  std::string verdict;
  std::vector<std::pair<std::string, double>>
      stage_seconds;  // (stage, wall seconds; a reused stage is named "<stage> (reused)" with what it took when it ran)
  double wall_seconds = 0;  // this run from start to report: less than the stages' sum where jobs ran at once
};

// Runs (or continues) the experiment; throws omla::Error naming the stage and file on failure.
ExperimentReport run_experiment(const ExperimentConfig& config);

// A stage of an experiment and the key that decides whether its last result is reused: its complete resolved
// options (to_json(); paths relative to the experiment's out, thread counts left out) and the keys of the
// stages it reads.
struct StageKey {
  std::string stage;                // "ingest", "pretrain-A0", "adapt-A0-omla-d20-s0", ...
  nlohmann::json key;               // {"options": ..., "inputs": {stage: key}}
  std::vector<std::string> inputs;  // the stages it reads
};
// The stages run_experiment runs for `config`, in order, with their keys; runs and writes nothing.
std::vector<StageKey> experiment_stage_keys(const ExperimentConfig& config);

}  // namespace omla::pipeline
