#include "pipeline/experiment.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <filesystem>
#include <functional>
#include <iostream>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <sstream>
#include <utility>

#include "core/check.h"
#include "core/file_io.h"
#include "core/methods.h"
#include "core/progress.h"
#include "core/run_layout.h"
#include "core/sha256.h"
#include "core/task_split.h"
#include "core/thread_pool.h"
#include "core/version.h"
#include "eval/continual.h"
#include "eval/plots.h"
#include "eval/report.h"
#include "eval/representations.h"
#include "features/cache_writer.h"
#include "formats/episode_store.h"
#include "ingest/libero_ingest.h"
#include "model/dropout.h"
#include "model/policy.h"
#include "sim/recorder.h"
#include "sim/suite.h"
#include "train/loop.h"
#include "train/train.h"
#include "train/weight_average.h"

namespace omla::pipeline {

using namespace eval;  // the evaluation and the report this stage runs
namespace fs = std::filesystem;

nlohmann::json ExperimentConfig::to_json() const {
  return {{"name", name},
          {"out", out},
          {"suite", suite},
          {"preset", preset},
          {"encoders", encoders},
          {"methods", methods},
          {"demo_counts", demo_counts},
          {"seeds", seeds},
          {"scenario", scenario},
          {"other_suite", other_suite},
          {"history", history},
          {"gmm_modes", gmm_modes},
          {"image_size", image_size},
          {"chunk", chunk},
          {"proprio", proprio},
          {"goal_loss", goal_loss},
          {"object_loss", object_loss},
          {"text_film", text_film},
          {"object_keypoints", object_keypoints},
          {"object_cameras", object_cameras},
          {"goal_select", goal_select},
          {"task_token", task_token},
          {"resnet_film", resnet_film},
          {"resnet_stride", resnet_stride},
          {"resnet_width", resnet_width},
          {"pretrain_demos", pretrain_demos},
          {"demo_slip", demo_slip},
          {"pretrain_steps", pretrain_steps},
          {"pretrain_lr", pretrain_lr},
          {"pretrain_batch", pretrain_batch},
          {"pretrain_window", pretrain_window},
          {"pretrain_shift", pretrain_shift},
          {"pretrain_ema", pretrain_ema},
          {"sequence_epochs", sequence_epochs},
          {"sequence_lr", sequence_lr},
          {"curve_every", curve_every},
          {"curve_scenes", curve_scenes},
          {"epochs", epochs},
          {"save_every", save_every},
          {"meta_iterations", meta_iterations},
          {"lora_rank", lora_rank},
          {"adapt_scope", adapt_scope},
          {"adapt_goal_loss", adapt_goal_loss},
          {"adapter_lr", adapter_lr},
          {"adapt_batch", adapt_batch},
          {"adapt_ema", adapt_ema},
          {"scenes", scenes},
          {"eval_seeds", eval_seeds},
          {"max_steps", max_steps},
          {"threads", threads},
          {"jobs", jobs},
          {"maps", maps}};
}

namespace {

// what a setting's value is, in the words of the error
std::string setting_kind(const nlohmann::json& v) {
  if (v.is_boolean()) return "true or false";
  if (v.is_number_integer()) return "a whole number";
  if (v.is_number()) return "a number";
  if (v.is_string()) return "a string";
  if (v.is_array()) return "a list";
  if (v.is_object()) return "a table";
  return "null";
}

// a user's value has the default's type (a whole number may stand for a number, not the reverse; a list's
// elements have the default's first element's type), so a wrong type names its setting
void check_setting_type(const std::string& key, const nlohmann::json& given, const nlohmann::json& like) {
  const bool number_for_number = like.is_number_float() && given.is_number();
  OMLA_CHECK(number_for_number || setting_kind(given) == setting_kind(like), key,
             "expected " << setting_kind(like) << ", got " << given.dump());
  if (given.is_array() && like.is_array() && !like.empty())
    for (size_t i = 0; i < given.size(); ++i)
      check_setting_type(key + "[" + std::to_string(i) + "]", given[i], like[0]);
}

// goal_select needs both heads it chooses between: without a goal or object loss the setting has no effect
bool goal_select_applies(const ExperimentConfig& c) { return c.goal_select && c.goal_loss > 0 && c.object_loss > 0; }

}  // namespace

ExperimentConfig ExperimentConfig::from_json(const nlohmann::json& j) {
  ExperimentConfig c;
  nlohmann::json merged = c.to_json();
  OMLA_CHECK(j.is_object(), "config", "an experiment config is an object of settings");
  for (auto it = j.begin(); it != j.end(); ++it) {
    OMLA_CHECK(
        merged.contains(it.key()), it.key(), "unknown experiment setting (known: " << [&] {
          std::string names;
          for (auto k = merged.begin(); k != merged.end(); ++k) names += (names.empty() ? "" : ", ") + k.key();
          return names;
        }() << ")");
    check_setting_type(it.key(), it.value(), merged[it.key()]);
    merged[it.key()] = it.value();
  }
  try {
    c.name = merged["name"];
    c.out = merged["out"];
    c.suite = merged["suite"];
    c.preset = merged["preset"];
    c.encoders = merged["encoders"].get<std::vector<std::string>>();
    c.methods = merged["methods"].get<std::vector<std::string>>();
    c.demo_counts = merged["demo_counts"].get<std::vector<int64_t>>();
    c.seeds = merged["seeds"].get<std::vector<uint64_t>>();
    c.scenario = merged["scenario"];
    c.other_suite = merged["other_suite"];
    c.history = merged["history"];
    c.gmm_modes = merged["gmm_modes"];
    c.image_size = merged["image_size"];
    c.chunk = merged["chunk"];
    c.proprio = merged["proprio"].get<std::vector<std::string>>();
    c.goal_loss = merged["goal_loss"];
    c.object_loss = merged["object_loss"];
    c.text_film = merged["text_film"];
    c.object_keypoints = merged["object_keypoints"];
    c.object_cameras = merged["object_cameras"];
    c.goal_select = merged["goal_select"];
    c.task_token = merged["task_token"];
    c.resnet_film = merged["resnet_film"];
    c.resnet_stride = merged["resnet_stride"];
    c.resnet_width = merged["resnet_width"];
    c.pretrain_demos = merged["pretrain_demos"];
    c.demo_slip = merged["demo_slip"];
    c.pretrain_steps = merged["pretrain_steps"];
    c.pretrain_lr = merged["pretrain_lr"];
    c.pretrain_batch = merged["pretrain_batch"];
    c.pretrain_window = merged["pretrain_window"];
    c.pretrain_shift = merged["pretrain_shift"];
    c.pretrain_ema = merged["pretrain_ema"];
    c.sequence_epochs = merged["sequence_epochs"];
    c.sequence_lr = merged["sequence_lr"];
    c.curve_every = merged["curve_every"];
    c.curve_scenes = merged["curve_scenes"];
    c.epochs = merged["epochs"];
    c.save_every = merged["save_every"];
    c.meta_iterations = merged["meta_iterations"];
    c.lora_rank = merged["lora_rank"];
    c.adapt_scope = merged["adapt_scope"];
    c.adapt_goal_loss = merged["adapt_goal_loss"];
    c.adapter_lr = merged["adapter_lr"];
    c.adapt_batch = merged["adapt_batch"];
    c.adapt_ema = merged["adapt_ema"];
    c.scenes = merged["scenes"];
    c.eval_seeds = merged["eval_seeds"].get<std::vector<uint64_t>>();
    c.max_steps = merged["max_steps"];
    c.threads = merged["threads"];
    c.jobs = merged["jobs"];
    c.maps = merged["maps"];
  } catch (const nlohmann::json::exception& e) {
    OMLA_FAIL("config", "a setting has the wrong type: " << e.what());
  }
  OMLA_CHECK(!c.methods.empty() && !c.encoders.empty() && !c.demo_counts.empty() && !c.seeds.empty(), "config",
             "methods, encoders, demo_counts and seeds need at least one value each");
  for (auto& m : c.methods) find_method(m, "methods");
  sim::get_suite(c.suite, "suite");
  sim::get_suite(c.other_suite, "other_suite");
  OMLA_CHECK(c.image_size >= 0 && c.image_size <= 1024, "image_size",
             "image_size is 0 (the preset's) or 1 to 1024 pixels, got " << c.image_size);
  // each encoder's own size rule (PolicyConfig::validate), here rather than after ingest and recording
  for (auto& e : c.encoders) {
    auto policy = model::PolicyConfig::make(c.preset, model::parse_encoder(e));
    if (c.image_size > 0) policy.image_size = c.image_size;
    policy.resnet_stride = c.resnet_stride;
    if (c.resnet_width > 0) policy.resnet_width = c.resnet_width;
    policy.text_film = c.text_film;
    policy.resnet_film = c.resnet_film;
    policy.task_token = c.task_token;
    // the object head's settings, as pretraining will set them (its object count comes with the store)
    if (policy.encoder == model::Encoder::A1 && c.object_loss > 0) {
      policy.object_head = 1;
      policy.object_keypoints = c.object_keypoints;
      policy.object_cameras = c.object_cameras;
    }
    if (goal_select_applies(c)) {
      policy.goal_head = true;
      policy.object_head = 1;
      policy.goal_select = true;
    }
    policy.validate();
  }
  OMLA_CHECK(c.resnet_width >= 0, "resnet_width",
             "resnet_width is 0 (the preset's) or more channels, got " << c.resnet_width);
  OMLA_CHECK(
      c.object_keypoints >= 0, "object_keypoints",
      "object_keypoints is 0 (the object head reads f_ve) or more keypoints a camera, got " << c.object_keypoints);
  OMLA_CHECK(c.object_cameras >= 0, "object_cameras",
             "object_cameras is 0 (the object head reads every camera) or more, got " << c.object_cameras);
  OMLA_CHECK(c.threads >= 0, "threads", "threads is 0 (all cores) or more, got " << c.threads);
  // counts and rates: a value below its least would reach a stage as a nonsense size
  const std::pair<const char*, std::pair<double, double>> least[] = {
      {"pretrain_demos", {double(c.pretrain_demos), 1}},
      {"pretrain_steps", {double(c.pretrain_steps), 1}},
      {"pretrain_batch", {double(c.pretrain_batch), 1}},
      {"pretrain_window", {double(c.pretrain_window), 0}},
      {"sequence_epochs", {double(c.sequence_epochs), 0}},
      {"sequence_lr", {c.sequence_lr, 0}},
      {"curve_every", {double(c.curve_every), 0}},
      {"curve_scenes", {double(c.curve_scenes), 1}},
      {"epochs", {double(c.epochs), 1}},
      {"save_every", {double(c.save_every), 0}},
      {"meta_iterations", {double(c.meta_iterations), 0}},
      {"lora_rank", {double(c.lora_rank), 1}},
      {"adapter_lr", {c.adapter_lr, 0}},
      {"adapt_batch", {double(c.adapt_batch), 1}},
      {"scenes", {double(c.scenes), 1}},
      {"max_steps", {double(c.max_steps), 1}}};
  for (const auto& [field, v] : least)
    OMLA_CHECK(v.first >= v.second, field, field << " is at least " << v.second << ", got " << v.first);
  for (auto n : c.demo_counts) OMLA_CHECK(n >= 1, "demo_counts", "every demo count is 1 or more, got " << n);
  OMLA_CHECK(c.pretrain_lr > 0, "pretrain_lr", "pretrain_lr is positive, got " << c.pretrain_lr);
  OMLA_CHECK(!c.eval_seeds.empty(), "eval_seeds", "eval_seeds needs at least one seed");
  OMLA_CHECK(c.demo_slip >= 0 && c.demo_slip <= 1, "demo_slip", "demo_slip is a fraction 0-1, got " << c.demo_slip);
  OMLA_CHECK(c.jobs >= 0, "jobs", "jobs is 0 (one per core) or more, got " << c.jobs);
  OMLA_CHECK(c.pretrain_shift >= 0, "pretrain_shift",
             "pretrain_shift is 0 or more pixels of random shift, got " << c.pretrain_shift);
  train::WeightAverage::check_decay(c.pretrain_ema, "pretrain_ema");
  train::WeightAverage::check_decay(c.adapt_ema, "adapt_ema");
  OMLA_CHECK(c.chunk >= 1, "chunk", "chunk is at least 1 (actions predicted per step), got " << c.chunk);
  OMLA_CHECK(c.adapt_scope == "sequence" || c.adapt_scope == "all", "adapt_scope", "adapt_scope is sequence or all");
  OMLA_CHECK(c.scenario == "default" || c.scenario == "S1" || c.scenario == "S2", "scenario",
             "scenario is default, S1 or S2");
  return c;
}

ExperimentConfig ExperimentConfig::with(const nlohmann::json& settings) const {
  OMLA_CHECK(settings.is_object(), "config", "settings to change are an object of settings");
  // from_json names an unknown key or a value of the wrong type
  nlohmann::json merged = to_json();
  for (auto it = settings.begin(); it != settings.end(); ++it) merged[it.key()] = it.value();
  return from_json(merged);
}

nlohmann::json ExperimentConfig::setting_from_text(const std::string& text) {
  const auto eq = text.find('=');
  OMLA_CHECK(eq != std::string::npos && eq > 0, text, "a setting to change is key=value (e.g. suite=tabletop-spatial)");
  const std::string value = text.substr(eq + 1);
  auto v = nlohmann::json::parse(value, nullptr, false);
  return {{text.substr(0, eq), v.is_discarded() ? nlohmann::json(value) : v}};
}

nlohmann::json ExperimentConfig::builtin_recipe(const std::string& name, const std::string& suite) {
  // a built-in's recipe for one suite, over its settings (builtin, below). The standard's on tabletop-object: the task
  // only picks the object (goal_select), the visual features, the object head and the sequence part see no task (FiLM
  // and the task token off), 400 demos a pretraining task (docs/train.md, sessions 23-24: FWT 0.21-0.24
  // -> 0.42-0.43), a quarter of the demos with a slip and a re-grasp (session 25: FWT 0.42-0.43 -> 0.47-0.48,
  // ER 0.13 -> 0.25), 64 object keypoints a camera for the ten objects' positions (session 26: the base 0.60 ->
  // 0.90 over three eval seeds; 16 were too few to place ten objects). Not on tabletop-spatial, whose target is
  // one of two identical objects told apart by relations a task-agnostic object head cannot see
  static const std::map<std::pair<std::string, std::string>, const char*> suite_recipes = {
      {{"standard", "tabletop-object"},
       R"({"object_loss": 5, "object_keypoints": 64, "pretrain_ema": 0.999, "goal_select": true,
           "resnet_film": false, "task_token": false, "pretrain_demos": 400, "demo_slip": 0.25})"},
  };
  auto r = suite_recipes.find({name, suite});
  return r == suite_recipes.end() ? nlohmann::json::object() : nlohmann::json::parse(r->second);
}

ExperimentConfig ExperimentConfig::builtin(const std::string& name, const nlohmann::json& changes) {
  // each built-in is the defaults plus these settings, read like a user's file
  static const std::map<std::string, const char*> builtins = {
      // small and fast: about 10 minutes on 2 cores. A1 (ResNet + FiLM + spatial softmax: keypoints localise the
      // instructed object far better than the small A0's 4x4 patches) with the grasp-point loss, frame-level
      // (history 1: with 10 steps it copies the last motion); docs/train.md, "Recipes tried". Both built-ins
      // predict chunks of 5 actions (the `chunk` default; session 8) and read the gripper's position beside its
      // joints (session 9: the action points from it to the target). 100 demos a pretraining task: at 1,500
      // steps the base gains from scenes, not steps (20 demos 0.18, 50 0.30, 100 0.40, 200 0.41; 20 demos at
      // 3,000 steps 0.16: docs/train.md, session 11); ~1 more minute. It adapts as the standard does, from
      // images with the adapters on FiLM too: from the feature cache no method learned a tabletop-object task
      // (0.00, sessions 11-13), from images ER and OMLA place new objects (docs/train.md, session 14); the
      // methods' runs take ~2.5 more minutes, run two at once (jobs)
      {"quickstart", R"({"encoders": ["A1"], "history": 1, "goal_loss": 5, "pretrain_demos": 100, "proprio": [
                         "observation.state.joint", "observation.state.gripper", "observation.state.ee_pos"],
                         "demo_counts": [10], "pretrain_steps": 1500, "pretrain_batch": 64,
                         "pretrain_window": 1, "sequence_epochs": 5, "curve_every": 500, "curve_scenes": 2, "epochs": 20,
                         "save_every": 10, "meta_iterations": 100, "adapt_scope": "all", "adapt_goal_loss": 1,
                         "adapter_lr": 1e-3, "adapt_batch": 64, "scenes": 4, "eval_seeds": [0], "max_steps": 150})"},
      // the same recipe with enough training to compare the methods on closed-loop success: 200 demos a
      // pretraining task and 10,000 frame-level steps end to end from images (the best base measured, 0.61;
      // with 6,000 steps 200 demos gave no more than 100: docs/train.md, session 10), then the sequence part 3
      // epochs on the frozen tokens; 300 steps is 3-5x
      // the expert's 53-90, like LIBERO's limit. Adaptation from images, the adapters also on FiLM and the
      // visual outputs, with the grasp-point loss: the frozen per-frame part does not find an object it was
      // never asked for (docs/train.md, session 7)
      {"standard", R"({"encoders": ["A1"], "history": 1, "goal_loss": 1, "pretrain_demos": 200, "proprio": [
                       "observation.state.joint", "observation.state.gripper", "observation.state.ee_pos"],
                       "demo_counts": [20], "pretrain_steps": 10000, "pretrain_batch": 64,
                       "pretrain_window": 1, "sequence_epochs": 3, "curve_every": 2000, "curve_scenes": 4, "epochs": 20,
                       "save_every": 10, "meta_iterations": 100, "adapt_scope": "all", "adapt_goal_loss": 1,
                       "adapter_lr": 1e-3, "adapt_batch": 64, "scenes": 20, "seeds": [0, 1, 2], "eval_seeds": [0],
                       "max_steps": 300})"},
      // the adaptation settings (epochs, save_every, meta_iterations, lora_rank) are train::PaperValues, below
      {"paper",
       R"({"encoders": ["A0", "A1"], "demo_counts": [20, 10, 5], "pretrain_demos": 50, "pretrain_steps": 20000})"},
  };
  auto it = builtins.find(name);
  OMLA_CHECK(it != builtins.end(), name,
             "unknown built-in experiment (quickstart, standard or paper), and no such config file");
  auto j = nlohmann::json::parse(it->second);
  // the suite the run will have: the changes' (a wrong type is named by from_json below), else the default
  std::string suite = ExperimentConfig().suite;
  if (changes.contains("suite") && changes["suite"].is_string()) suite = changes["suite"].get<std::string>();
  j.update(builtin_recipe(name, suite));
  if (name == "paper") {  // one definition with `omla adapt --paper`
    const train::PaperValues paper;
    j["epochs"] = paper.epochs;
    j["save_every"] = paper.save_every;
    j["meta_iterations"] = paper.meta_iterations;
    j["lora_rank"] = paper.lora_rank;
  }
  j["name"] = name;
  j["out"] = "out/" + name;
  // with() checks the changes as a file's settings
  return from_json(j).with(changes);
}

namespace {

// a stage's key without what never changes a result: the experiment folder (paths are relative to it) and
// thread counts (runs are deterministic for any)
nlohmann::json result_settings(const nlohmann::json& j, const std::string& out) {
  if (j.is_string()) {
    const std::string v = j;
    return v == out || v.rfind(out + "/", 0) == 0 ? nlohmann::json("<out>" + v.substr(out.size())) : j;
  }
  nlohmann::json r = j;
  if (j.is_object()) {
    r.erase("threads");
    for (auto it = r.begin(); it != r.end(); ++it) it.value() = result_settings(it.value(), out);
  } else if (j.is_array()) {
    for (auto& v : r) v = result_settings(v, out);
  }
  return r;
}

// The stages' records: a stage done before with the same key is skipped. A stage's key is its complete
// resolved options (to_json()) and the keys of the stages it reads, so that changing a setting re-runs its
// stage and every stage after it, and nothing before. A plan runs nothing: it only derives the keys.
// Stages of independent runs may run at once (jobs): the bookkeeping below is under `mutex`, the stages'
// work is not.
struct Stages {
  std::string dir, out;  // <out>/stages, <out>
  bool plan = false;
  std::vector<StageKey> keys;  // in run order
  std::vector<std::pair<std::string, double>> seconds;
  std::set<std::string> ran;  // stages run (not reused) this time: whatever reads them runs again too
  std::unique_ptr<std::mutex> mutex = std::make_unique<std::mutex>();

  std::string path(const std::string& stage) const { return dir + "/" + stage + ".json"; }
  // under `mutex`
  const nlohmann::json& key_of(const std::string& stage) const {
    for (const auto& k : keys)
      if (k.stage == stage) return k.key;
    OMLA_FAIL(stage, "internal: a stage reads a stage that has not run before it");
  }
  nlohmann::json record(const std::string& stage) const {
    std::vector<uint8_t> bytes;
    if (!read_file_if_exists(path(stage), bytes)) return nlohmann::json();
    auto j = nlohmann::json::parse(bytes.begin(), bytes.end(), nullptr, false);
    return j.is_object() ? j : nlohmann::json();
  }
  // `j` (the stage's record) says finished with this key, and what it wrote is still there (a user may have
  // deleted a base)
  static bool done(const std::string& stage, const nlohmann::json& j, const nlohmann::json& key,
                   const std::vector<std::string>& outputs) {
    if (!j.is_object() || j.value("key", nlohmann::json()) != key || j.value("running", false)) return false;
    for (const auto& o : outputs)
      if (!path_exists(o)) {
        std::cerr << "omla experiment: " << stage << ": done before, but " << o << " is gone: running it again\n";
        return false;
      }
    return true;
  }
  // `options`: the stage's resolved options; `inputs`: the stages whose results it reads; `outputs`: what the
  // stage writes. They are removed first when they are another run's: one with other settings or inputs that
  // ran again, or a finished one whose outputs are partly gone. An interrupted run with the same settings and
  // inputs keeps them, to resume. The record says "running" until fn() returns, so a stage killed while it
  // replaces its outputs is not reused
  template <typename Fn>
  void run(const std::string& stage, const nlohmann::json& options, const std::vector<std::string>& inputs, Fn&& fn,
           const std::vector<std::string>& outputs = {}) {
    nlohmann::json key = {{"options", result_settings(options, out)}, {"inputs", nlohmann::json::object()}};
    bool input_ran = false;
    {
      std::lock_guard<std::mutex> lock(*mutex);
      for (const auto& i : inputs) key["inputs"][i] = key_of(i);
      keys.push_back({stage, key, inputs});
      if (plan) return;
      input_ran = std::any_of(inputs.begin(), inputs.end(), [&](const auto& i) { return ran.count(i) > 0; });
    }
    const auto last = record(stage);
    if (!input_ran && done(stage, last, key, outputs)) {
      std::cerr << "omla experiment: " + stage + ": done before with the same settings, reused\n";
      std::lock_guard<std::mutex> lock(*mutex);
      seconds.push_back({stage + " (reused)", last.value("seconds", 0.0)});
      return;
    }
    std::cerr << "omla experiment: " + stage + "\n";
    {
      std::lock_guard<std::mutex> lock(*mutex);
      ran.insert(stage);
    }
    const bool resumable =
        !input_ran && last.is_object() && last.value("key", nlohmann::json()) == key && last.value("running", false);
    write_file_atomic(path(stage), nlohmann::json({{"key", key}, {"running", true}}).dump(2));
    if (last.is_object() && !resumable)
      for (const auto& o : outputs) std::filesystem::remove_all(o);
    auto t0 = std::chrono::steady_clock::now();
    fn();
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    {
      std::lock_guard<std::mutex> lock(*mutex);
      seconds.push_back({stage, s});
    }
    write_file_atomic(path(stage), nlohmann::json({{"key", key}, {"seconds", s}, {"omla", git_version()}}).dump(2));
  }
};

std::string fmt2(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.2f", v);
  return b;
}

// the mean over training seeds of a method's success record (same tasks and epochs)
MethodResults mean_over_seeds(const std::vector<MethodResults>& runs) {
  MethodResults m = runs[0];
  for (size_t s = 1; s < runs.size(); ++s)
    for (size_t k = 0; k < m.record.curve.size(); ++k) {
      for (size_t e = 0; e < m.record.curve[k].size(); ++e) m.record.curve[k][e] += runs[s].record.curve[k][e];
      for (size_t j = 0; j < m.record.kept[k].size(); ++j) m.record.kept[k][j] += runs[s].record.kept[k][j];
    }
  for (auto& c : m.record.curve)
    for (auto& v : c) v /= double(runs.size());
  for (auto& c : m.record.kept)
    for (auto& v : c) v /= double(runs.size());
  // each seed's metrics averaged: the metrics of the mean curves took FWT's best of a mean and mixed the seeds'
  // kept checkpoints (an adapter method, which cannot forget, showed a BWT of 0.02 over 3 seeds)
  std::vector<TransferMetrics> per_seed;
  for (auto& r : runs) per_seed.push_back(r.metrics);
  m.metrics = mean_metrics(per_seed);
  for (auto& r : runs) {
    m.seed_fwt_means.push_back(r.metrics.fwt_mean);
    m.seed_fwt.push_back(r.metrics.fwt);
    m.seed_bwt_means.push_back(r.metrics.bwt_mean);
  }
  return m;
}

// one continual run: an encoder's base adapted by one method with one demo count and training seed
struct Run {
  std::string encoder, method;
  int64_t demos;
  uint64_t seed;
  std::string dir;
  MethodResults results;
};

// what the stages of one experiment share: its settings, the task split, the paths and the results so far
struct Experiment {
  const ExperimentConfig& c;
  const sim::SuiteSpec& suite;
  Stages stages;
  std::string store;           // <out>/store.zarr
  int image_size = 0;          // the policy's, the store's images
  int64_t recorded = 0;        // demos per pretraining task (held-out ones beyond pretrain_demos allow offline checks)
  int64_t adapt_recorded = 0;  // demos per adaptation task: the most any run adapts from
  std::vector<int> all_tasks;  // the suite's tasks
  std::vector<int64_t> pretrain_tasks, adapt_tasks;  // store task indices
  std::vector<std::string> demo_files;               // in store task order
  std::vector<std::string> demo_stages;              // the stages that record them
  std::map<std::string, std::string> bases;          // encoder -> base checkpoint
  std::map<std::string, nlohmann::json> base_evals;  // encoder -> the base's results on its pretraining tasks
  std::map<std::string, nlohmann::json> zero_shot;   // encoder -> the base's results on the adaptation tasks
  std::vector<Run> runs;
  std::chrono::steady_clock::time_point started = std::chrono::steady_clock::now();
};

double seconds_since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

// `plan`: only the stages' keys are derived; nothing is run or written
Experiment start_experiment(const ExperimentConfig& c, bool plan) {
  Experiment x{c, sim::get_suite(c.suite), Stages{c.out + "/stages", c.out, plan, {}, {}}};
  if (!plan) {
    make_dirs(c.out + "/stages");
    write_file_atomic(c.out + "/experiment.json", c.to_json().dump(2));
  }
  x.store = c.out + "/store.zarr";
  x.image_size = c.image_size > 0 ? c.image_size : model::PolicyConfig::make(c.preset).image_size;
  x.adapt_recorded = *std::max_element(c.demo_counts.begin(), c.demo_counts.end());
  x.recorded = std::max(c.pretrain_demos, x.adapt_recorded);
  for (auto& t : x.suite.tasks) x.all_tasks.push_back(t.index);
  x.pretrain_tasks = pretrain_task_indices();
  x.adapt_tasks = adapt_task_indices();
  // S1 pretrains on the other suite's pretraining tasks: the store holds them after the suite's own (10-14)
  if (c.scenario == "S1") x.pretrain_tasks = pretrain_task_indices(int64_t(x.suite.tasks.size()));
  return x;
}

// the suite the base is evaluated in: the one its pretraining tasks were recorded in
const std::string& base_suite(const ExperimentConfig& c) { return c.scenario == "S1" ? c.other_suite : c.suite; }

// the pretraining tasks as tasks of the suite they were recorded in (its first ones)
std::vector<int> base_tasks(const Experiment& x) {
  std::vector<int> tasks;
  for (int t = 0; t < int(x.pretrain_tasks.size()); ++t) tasks.push_back(t);
  return tasks;
}

// `adapt_tasks`: the tasks that only adaptation reads; they get the demos it needs, not the pretraining count
// (the standard's 200 a pretraining task would add ~2 minutes of unused adaptation demos)
void record_suite(Experiment& x, const sim::SuiteSpec& s, const std::vector<int>& tasks, const std::string& dir,
                  const std::vector<int64_t>& adapt_tasks) {
  std::vector<int> counts;
  for (int t : tasks) {
    x.demo_files.push_back(dir + "/" + s.tasks[size_t(t)].name + "_demo.hdf5");
    const bool adapt_only = std::find(adapt_tasks.begin(), adapt_tasks.end(), int64_t(t)) != adapt_tasks.end();
    counts.push_back(int(adapt_only ? x.adapt_recorded : x.recorded));
  }
  sim::RecordOptions ro;
  ro.threads = x.c.threads;
  ro.expert.slip_rate = x.c.demo_slip;
  x.demo_stages.push_back("demos-" + s.name);
  x.stages.run(x.demo_stages.back(),
               {{"suite", s.name}, {"tasks", tasks}, {"demos_per_task", counts}, {"record", ro.to_json()}}, {}, [&] {
                 for (size_t i = 0; i < tasks.size(); ++i) {
                   ro.demos = counts[i];
                   sim::record_task(s, tasks[i], ro, dir);
                 }
               });
}

// 1. demos from the simulator (one LIBERO-layout file per task)
void record_demos(Experiment& x) {
  record_suite(x, x.suite, x.all_tasks, x.c.out + "/demos/" + x.suite.name, x.adapt_tasks);
  if (x.c.scenario == "S1") {
    const auto& other = sim::get_suite(x.c.other_suite);
    const auto first = pretrain_task_indices();
    record_suite(x, other, std::vector<int>(first.begin(), first.end()), x.c.out + "/demos/" + other.name, {});
  }
}

// 2. the episode store (tasks in suite order, images at the policy's size)
void ingest_demos(Experiment& x) {
  ingest::LiberoOptions lo;
  lo.image_size = x.image_size;
  lo.order = x.demo_files;
  x.stages.run("ingest", {{"files", x.demo_files}, {"store", x.store}, {"ingest", lo.to_json()}}, x.demo_stages,
               [&] { ingest::ingest_libero(x.demo_files, x.store, lo); });
}

// the training stages' threads: `threads` when set, else omla pretrain's and adapt's default. Their steps are
// bound by per-op overhead at the built-in sizes: 2 threads ran A1's frame-level pretraining at 611-663 frames/s
// against 720-725 on one (2 cores, docs/train.md, session 14)
int training_threads(const ExperimentConfig& c) { return c.threads > 0 ? c.threads : train::RunOptions().threads; }

train::PretrainOptions pretrain_options(const Experiment& x, const std::string& enc) {
  const auto& c = x.c;
  train::PretrainOptions po;
  po.store = x.store;
  po.out = x.bases.at(enc);
  po.preset = c.preset;
  po.encoder = enc;
  po.history = c.history;
  po.gmm_modes = c.gmm_modes;
  po.image_size = x.image_size;
  po.chunk = c.chunk;
  po.proprio = c.proprio;
  po.goal_loss = c.goal_loss;
  po.object_loss = c.object_loss;
  po.text_film = c.text_film;
  po.task_token = c.task_token;
  // A0 has no ResNet: its stage stays the same
  po.resnet_film = enc == "A1" ? c.resnet_film : true;
  po.resnet_stride = enc == "A1" ? c.resnet_stride : 4;
  po.resnet_width = enc == "A1" ? c.resnet_width : 0;
  po.object_keypoints = enc == "A1" && c.object_loss > 0 ? c.object_keypoints : 0;
  po.object_cameras = enc == "A1" && c.object_loss > 0 ? c.object_cameras : 0;
  po.goal_select = goal_select_applies(c);
  po.tasks = x.pretrain_tasks;
  po.demos = c.pretrain_demos;
  po.steps = c.pretrain_steps;
  po.window = c.pretrain_window;
  po.shift = c.pretrain_shift;
  po.optim.ema = c.pretrain_ema;
  po.optim.lr = c.pretrain_lr;
  po.optim.lr_min = c.pretrain_lr / 10;
  po.optim.cosine = true;
  po.optim.batch = c.pretrain_batch;
  po.sequence_epochs = c.sequence_epochs;
  po.sequence_lr = c.sequence_lr;
  po.eval_every = c.curve_every;
  po.run.threads = training_threads(c);
  return po;
}

// the closed-loop settings of every evaluation: the experiment's suite, step limit and threads (one inside a job)
RolloutOptions rollout_options(const ExperimentConfig& c, const std::string& suite, int scenes, int threads) {
  RolloutOptions ro;
  ro.suite = suite;
  ro.scenes = scenes;
  ro.seeds = c.eval_seeds;
  ro.max_steps = c.max_steps;
  ro.threads = threads;
  return ro;
}

std::string pretrain_stage(const std::string& enc) { return "pretrain-" + enc; }
std::string features_stage(const std::string& enc) { return "features-" + enc; }

// 3. pretraining, with the base's learning curve (evaluated every curve_every steps; its points are results)
void pretrain_base(Experiment& x, const std::string& enc) {
  const auto& c = x.c;
  const std::string base = c.out + "/base_" + enc + ".safetensors";
  x.bases[enc] = base;
  const train::PretrainOptions po = pretrain_options(x, enc);
  RolloutOptions curve = rollout_options(c, base_suite(c), c.curve_scenes, c.threads);
  curve.seeds = {0};
  const nlohmann::json options = {{"pretrain", po.to_json()},
                                  {"curve", c.curve_every > 0 ? curve.to_json() : nlohmann::json()},
                                  {"curve_tasks", base_tasks(x)}};
  x.stages.run(pretrain_stage(enc), options, {"ingest"},
               [&] {
                 train::PretrainHooks hooks;
                 if (c.curve_every > 0)
                   hooks.evaluate = [&](const model::Policy& policy) {
                     auto summary = summarize(evaluate_tasks(policy, base_tasks(x), curve));
                     std::cerr << "omla experiment: base at this step: " << describe_summary(summary) << "\n";
                     return summary;
                   };
                 train::pretrain(po, hooks);
               },
               {base, pretrain_layout(base).dir()});
}

// the base on its own pretraining tasks: whether it learned them says how to read the adaptation table
void evaluate_base(Experiment& x, const std::string& enc, int threads) {
  const auto& c = x.c;
  const std::string base = x.bases.at(enc), base_eval = c.out + "/base_" + enc + "_eval.json";
  RolloutOptions ro = rollout_options(c, base_suite(c), c.scenes, threads);
  ro.videos = 1;
  ro.video_dir = c.out + "/base_" + enc + "_videos";
  x.stages.run("eval-base-" + enc, {{"rollout", ro.to_json()}, {"tasks", base_tasks(x)}}, {pretrain_stage(enc)}, [&] {
    auto policy = model::Policy::load(base);
    auto all = evaluate_tasks(policy, base_tasks(x), ro);
    nlohmann::json results = nlohmann::json::array();
    for (auto& r : all) results.push_back(r.to_json());
    write_file_atomic(
        base_eval,
        nlohmann::json{{"base", base}, {"rollout", ro.to_json()}, {"tasks", results}, {"summary", summarize(all)}}.dump(
            2));
  });
  if (!x.stages.plan) x.base_evals[enc] = nlohmann::json::parse(read_text_file(base_eval));
}

// the base on the adaptation tasks before any adapting: a method's FWT above it is what the method learned
void evaluate_zero_shot(Experiment& x, const std::string& enc, int threads) {
  const auto& c = x.c;
  const std::string base = x.bases.at(enc), out = c.out + "/base_" + enc + "_zero_shot.json";
  RolloutOptions ro = rollout_options(c, c.suite, c.scenes, threads);
  const std::vector<int> tasks(x.adapt_tasks.begin(), x.adapt_tasks.end());
  x.stages.run("eval-zero-shot-" + enc, {{"rollout", ro.to_json()}, {"tasks", tasks}}, {pretrain_stage(enc)}, [&] {
    auto policy = model::Policy::load(base);
    auto all = evaluate_tasks(policy, tasks, ro);
    nlohmann::json results = nlohmann::json::array();
    for (auto& r : all) results.push_back(r.to_json());
    write_file_atomic(
        out,
        nlohmann::json{{"base", base}, {"rollout", ro.to_json()}, {"tasks", results}, {"summary", summarize(all)}}.dump(
            2));
  });
  if (!x.stages.plan) x.zero_shot[enc] = nlohmann::json::parse(read_text_file(out));
}

// 4. the feature cache of the base
void cache_base_features(Experiment& x, const std::string& enc) {
  features::FeatureCacheOptions fo;
  fo.checkpoint = x.bases.at(enc);
  x.stages.run(features_stage(enc), {{"store", x.store}, {"features", fo.to_json()}}, {pretrain_stage(enc)},
               [&] { features::cache_features(x.store, fo); });
}

std::string run_dir(const ExperimentConfig& c, const std::string& enc, const std::string& method, int64_t demos,
                    uint64_t seed) {
  return c.out + "/runs/" + enc + "_" + method + "_d" + std::to_string(demos) + "_s" + std::to_string(seed);
}

train::AdaptOptions adapt_options(const Experiment& x, const Run& r) {
  const auto& c = x.c;
  train::AdaptOptions ao;
  ao.method = r.method;
  ao.store = x.store;
  ao.base = x.bases.at(r.encoder);
  ao.out = r.dir;
  ao.tasks = x.adapt_tasks;
  ao.pretrain_tasks = x.pretrain_tasks;
  ao.demos = r.demos;
  ao.pretrain_demos = c.pretrain_demos;
  ao.epochs = c.epochs;
  ao.save_every = c.save_every;
  ao.meta.iterations = c.meta_iterations;
  ao.lora.rank(c.lora_rank).alpha(c.lora_rank);
  ao.scope = c.adapt_scope;
  ao.goal_loss = c.adapt_goal_loss;
  ao.optim.lr = find_method(r.method).adapters ? c.adapter_lr : 0;  // whole-model methods keep their own rate
  ao.optim.batch = c.adapt_batch;
  ao.optim.ema = c.adapt_ema;
  ao.meta_tasks = c.scenario == "S2" ? "pretrain" : "all";
  ao.run.seed = r.seed;
  ao.run.threads = training_threads(c);
  return ao;
}

// 5. continual adaptation of the base with one method, demo count and seed
void adapt_base(Experiment& x, const Run& r, const std::string& tag, int threads) {
  train::AdaptOptions ao = adapt_options(x, r);
  ao.run.threads = threads;
  // a method that does not meta-learn never reads the meta-learning settings: a change of them keeps its runs
  nlohmann::json key = ao.to_json();
  if (!find_method(r.method).meta_learns) key.erase("meta");
  x.stages.run("adapt-" + tag, key, {pretrain_stage(r.encoder), features_stage(r.encoder)}, [&] { train::adapt(ao); },
               {r.dir});
}

// 6. the run's closed-loop evaluation after every saved epoch: its success record and transfer metrics
MethodResults evaluate_adapted(Experiment& x, const Run& r, const std::string& tag, int threads) {
  const auto& c = x.c;
  const std::string eval_file = r.dir + "/eval.json";
  ContinualEvalOptions eo;
  eo.rollout = rollout_options(c, c.suite, c.scenes, threads);
  eo.rollout.videos = 2;
  eo.rollout.video_dir = r.dir + "/videos";
  x.stages.run("eval-" + tag, eo.to_json(), {"adapt-" + tag},
               [&] { write_file_atomic(eval_file, evaluate_run(r.dir, eo).to_json().dump(2)); });
  if (x.stages.plan) return {};
  return MethodResults::from_json(nlohmann::json::parse(read_text_file(eval_file)));
}

std::string run_tag(const Run& r) {
  return r.encoder + "-" + r.method + "-d" + std::to_string(r.demos) + "-s" + std::to_string(r.seed);
}

// torch's and OpenBLAS's thread counts at 1 while it lives, then as they were
struct OneThreadEach {
  const int torch_threads = torch::get_num_threads(), blas = blas_threads();
  OneThreadEach() { train::set_torch_threads(1); }
  ~OneThreadEach() {
    torch::set_num_threads(torch_threads);
    if (blas > 0) set_blas_threads(blas);
  }
  OneThreadEach(const OneThreadEach&) = delete;
  OneThreadEach& operator=(const OneThreadEach&) = delete;
};

// How many of the encoder's independent stage chains run at once (`jobs`): one (the plan, and 1) or one per core
int jobs_of(const Experiment& x) {
  if (x.stages.plan) return 1;
  return x.c.jobs > 0 ? x.c.jobs : resolve_threads(x.c.threads);
}

// the feature cache, then the base's evaluations and 5 and 6 for every method, demo count and seed of the
// encoder: one chain of stages each, in this order one after another. With several jobs they run at once, one
// thread each, the longest first (the whole-model methods' runs, then the adapters', then the base's
// evaluations). Each job draws its dropout masks from a generator of its own and every thread count is 1
// throughout, so each stage computes what it computes alone
void evaluate_and_adapt(Experiment& x, const std::string& enc) {
  const auto& c = x.c;
  const int jobs = jobs_of(x);
  const int eval_threads = jobs > 1 ? 1 : c.threads, train_threads = jobs > 1 ? 1 : training_threads(c);
  cache_base_features(x, enc);
  x.base_evals[enc];  // filled by the chains: no map insertion while jobs run
  x.zero_shot[enc];
  std::vector<Run> runs;
  for (auto demos : c.demo_counts)
    for (auto seed : c.seeds)
      for (auto& method : c.methods)
        runs.push_back({enc, method, demos, seed, run_dir(c, enc, method, demos, seed), {}});
  // `failed`: another job failed, stop between stages; `rank`: the longer, the lower
  struct Chain {
    std::string label;
    int rank;
    std::function<void(const std::atomic<bool>& failed)> run;
  };
  std::vector<Chain> chains = {
      {"eval-base-" + enc, 2, [&](const std::atomic<bool>&) { evaluate_base(x, enc, eval_threads); }},
      {"eval-zero-shot-" + enc, 2, [&](const std::atomic<bool>&) { evaluate_zero_shot(x, enc, eval_threads); }}};
  for (auto& r : runs)
    chains.push_back({run_tag(r), find_method(r.method).adapters ? 1 : 0, [&](const std::atomic<bool>& failed) {
                        adapt_base(x, r, run_tag(r), train_threads);
                        if (!failed) r.results = evaluate_adapted(x, r, run_tag(r), eval_threads);
                      }});
  std::atomic<bool> failed{false};
  if (jobs <= 1) {
    for (auto& chain : chains) chain.run(failed);
  } else {
    std::stable_sort(chains.begin(), chains.end(), [](const Chain& a, const Chain& b) { return a.rank < b.rank; });
    std::cerr << "omla experiment: " + std::to_string(chains.size()) + " stage chains of " + enc + ", " +
                     std::to_string(std::min<size_t>(size_t(jobs), chains.size())) + " at once, one thread each\n";
    // every thread count 1 while they run: torch's and OpenBLAS's are the process's, and BLAS results depend
    // on them
    const OneThreadEach one_thread_each;
    parallel_for(0, int64_t(chains.size()), jobs, [&](int64_t i) {
      if (failed) return;
      model::ThreadGeneratorScope own_generator;
      ProgressJob job(chains[size_t(i)].label);
      try {
        chains[size_t(i)].run(failed);
      } catch (...) {
        failed = true;
        throw;
      }
    });
  }
  x.runs.insert(x.runs.end(), runs.begin(), runs.end());
}

// a method's results with one encoder and demo count, averaged over training seeds
MethodResults select_results(const Experiment& x, const std::string& enc, int64_t demos, const std::string& method) {
  std::vector<MethodResults> rs;
  for (auto& r : x.runs)
    if (r.encoder == enc && r.demos == demos && r.method == method) rs.push_back(r.results);
  return mean_over_seeds(rs);
}

// Table I from the first encoder and demo count, and the tables over demo counts and encoders when there are several
void add_method_tables(const Experiment& x, ReportInputs& in) {
  const auto& c = x.c;
  for (auto& m : c.methods) in.methods.push_back(select_results(x, c.encoders[0], c.demo_counts[0], m));
  if (c.demo_counts.size() > 1) {
    ReportTable t{"Average FWT against demos per adaptation task (" + c.encoders[0] + ")", {"Method"}, {}};
    for (auto d : c.demo_counts) t.columns.push_back(std::to_string(d) + " demos");
    for (auto& m : c.methods) {
      std::vector<std::string> row = {m};
      for (auto d : c.demo_counts) row.push_back(fmt2(select_results(x, c.encoders[0], d, m).metrics.fwt_mean));
      t.rows.push_back(row);
    }
    in.extra_tables.push_back(t);
  }
  if (c.encoders.size() > 1) {
    ReportTable t{"Average FWT per visual encoder (" + std::to_string(c.demo_counts[0]) + " demos)", {"Method"}, {}};
    for (auto& e : c.encoders) t.columns.push_back(e);
    for (auto& m : c.methods) {
      std::vector<std::string> row = {m};
      for (auto& e : c.encoders) row.push_back(fmt2(select_results(x, e, c.demo_counts[0], m).metrics.fwt_mean));
      t.rows.push_back(row);
    }
    in.extra_tables.push_back(t);
  }
}

// the representation maps: the base before, the base + the meta-learned adapter of the last task after
void add_representation_maps(const Experiment& x, ReportInputs& in) {
  const auto& c = x.c;
  // the first method that meta-learns an adapter init (omla)
  auto meta = std::find_if(c.methods.begin(), c.methods.end(),
                           [](const std::string& m) { return find_method(m, "methods").meta_learns; });
  if (!c.maps || meta == c.methods.end()) return;
  const std::string meta_init =
      RunLayout(run_dir(c, c.encoders[0], *meta, c.demo_counts[0], c.seeds[0])).meta_init_file(x.adapt_tasks.back());
  if (!path_exists(meta_init)) return;
  auto st = formats::EpisodeStore::open(x.store);
  auto base = model::Policy::load(x.bases.at(c.encoders[0]));
  // the cache of this base: the store may hold others of earlier bases
  auto cache = features::load_feature_cache(
      *st, features::resolve_cache_for_base(*st, "", base.checksum(), x.bases.at(c.encoders[0])));
  std::vector<int64_t> shown(x.all_tasks.begin(), x.all_tasks.end());
  model::TextEncoderOptions text;
  in.before = representation_map(base, *st, frame_tokens_of(cache), shown, text, 40);
  base.set_adapter(std::make_shared<model::Adapter>(base.load_adapter(meta_init)));
  in.after = representation_map(base, *st, frame_tokens_of(cache), shown, text, 40);
  in.has_maps = true;
}

// the base's learning curve: the closed-loop evaluations pretraining ran (none without curve_every)
std::vector<Series> base_curve(const std::string& base) {
  std::vector<Series> curve;
  for (int k = 1; k <= kNumStages; ++k) curve.push_back({stage_name(k), {}, {}});
  std::vector<uint8_t> bytes;
  if (!read_file_if_exists(pretrain_layout(base).metrics(), bytes)) return curve;
  std::string text(bytes.begin(), bytes.end());
  std::istringstream lines(text);
  for (std::string line; std::getline(lines, line);) {
    auto j = nlohmann::json::parse(line, nullptr, false);
    if (!j.is_object() || j.value("phase", "") != "eval") continue;
    for (int k = 1; k <= kNumStages; ++k) {
      curve[size_t(k - 1)].x.push_back(j.value("step", 0.0));
      curve[size_t(k - 1)].y.push_back(j["stages"].value(stage_name(k), 0.0));
    }
  }
  return curve;
}

// the base of each encoder on its pretraining tasks (first table) and its learning curve; returns the line
// that says how to read the adaptation table
std::string add_base_results(const Experiment& x, ReportInputs& in) {
  const auto& c = x.c;
  std::string base_line;
  ReportTable t{
      "The base policy on its pretraining tasks (closed loop, the same scenes and step limit)", {"Encoder"}, {}};
  for (size_t k = 0; k < x.pretrain_tasks.size(); ++k) t.columns.push_back("Task " + std::to_string(k + 1));
  t.columns.push_back("Average");
  for (int k = 1; k <= kNumStages; ++k) t.columns.push_back(std::string(stage_name(k)) + " (all tasks)");
  for (auto& enc : c.encoders) {
    std::vector<std::string> row = {enc};
    double sum = 0;
    const auto& evals = x.base_evals.at(enc);
    const auto& tasks = evals["tasks"];
    for (auto& task : tasks) {
      row.push_back(fmt2(task.value("success_rate", 0.0)));
      sum += task.value("success_rate", 0.0);
    }
    const double mean = tasks.empty() ? 0.0 : sum / double(tasks.size());
    row.push_back(fmt2(mean));
    auto stages_of = evals.value("summary", nlohmann::json::object()).value("stages", nlohmann::json::object());
    for (int k = 1; k <= kNumStages; ++k) row.push_back(fmt2(stages_of.value(stage_name(k), 0.0)));
    t.rows.push_back(row);
    const auto curve = base_curve(x.bases.at(enc));
    if (!curve[0].x.empty())
      in.extra_figures.push_back({"base_curve_" + enc + ".svg",
                                  svg_lines("The base (" + enc + ") while pretraining: the furthest stage reached",
                                            "optimizer step", "fraction of episodes", curve)});
    if (base_line.empty())
      base_line =
          "The base (" + enc + ") reaches " + fmt2(mean) + " average success on its own pretraining tasks" +
          (mean < 0.05 ? ": it has not learned them, so the adaptation table cannot separate the methods." : ".");
  }
  // the base on the adaptation tasks, unadapted: the floor each method's FWT is read against
  ReportTable z{
      "The base on the adaptation tasks before adapting (zero-shot: what FWT is read against)", {"Encoder"}, {}};
  for (auto t : x.adapt_tasks) z.columns.push_back("Task " + std::to_string(t + 1));
  z.columns.push_back("Average");
  for (auto& enc : c.encoders) {
    std::vector<std::string> row = {enc};
    double sum = 0;
    const auto& tasks = x.zero_shot.at(enc)["tasks"];
    for (auto& task : tasks) {
      row.push_back(fmt2(task.value("success_rate", 0.0)));
      sum += task.value("success_rate", 0.0);
    }
    const double mean = tasks.empty() ? 0.0 : sum / double(tasks.size());
    row.push_back(fmt2(mean));
    z.rows.push_back(row);
    if (enc == c.encoders.front())
      base_line += " Unadapted, it reaches " + fmt2(mean) +
                   " on the adaptation tasks (zero-shot): a method's FWT above that is what it learned.";
  }
  in.extra_tables.insert(in.extra_tables.begin(), z);
  in.extra_tables.insert(in.extra_tables.begin(), t);
  in.notes = base_line;
  return base_line;
}

void add_stage_times(const Experiment& x, ReportInputs& in) {
  ReportTable times{"Wall time per stage (s; a reused stage shows what it took when it ran)", {"Stage", "Seconds"}, {}};
  double total = 0;
  for (auto& [s, sec] : x.stages.seconds) {
    times.rows.push_back({s, fmt2(sec)});
    total += sec;
  }
  times.rows.push_back({"**sum of the stages**", fmt2(total)});
  // jobs run stages at once: the wall time of this run is what a user waited (reused stages took none of it)
  times.rows.push_back({"**this run, start to report (wall)**", fmt2(seconds_since(x.started))});
  in.extra_tables.push_back(times);
}

// 7. the report
ExperimentReport write_experiment_report(const Experiment& x) {
  const auto& c = x.c;
  ReportInputs in;
  in.title = "OMLA on " + c.suite + " (" + c.name + ")";
  in.suite = c.suite;
  in.preset = c.preset;
  in.config = c.to_json();
  add_method_tables(x, in);
  add_representation_maps(x, in);
  const std::string base_line = add_base_results(x, in);
  add_stage_times(x, in);
  const std::string report_dir = c.out + "/report";
  write_report(in, report_dir);

  ExperimentReport rep;
  rep.report_md = report_dir + "/report.md";
  rep.report_html = report_dir + "/report.html";
  rep.table = markdown_table(transfer_table(in.methods));
  rep.verdict = verdict(in.methods) + "\n" + base_line;
  rep.stage_seconds = x.stages.seconds;
  rep.wall_seconds = seconds_since(x.started);
  return rep;
}

void run_stages(Experiment& x) {
  record_demos(x);
  ingest_demos(x);
  for (auto& enc : x.c.encoders) {
    pretrain_base(x, enc);
    evaluate_and_adapt(x, enc);
  }
}

}  // namespace

ExperimentReport run_experiment(const ExperimentConfig& c) {
  Experiment x = start_experiment(c, /*plan*/ false);
  run_stages(x);
  // the stage times in plan order, whatever order jobs finished in
  std::map<std::string, size_t> order;
  for (const auto& k : experiment_stage_keys(c)) order.emplace(k.stage, order.size());
  auto position = [&](const std::string& name) {
    const std::string reused = " (reused)";
    const bool r = name.size() > reused.size() && name.compare(name.size() - reused.size(), reused.size(), reused) == 0;
    auto it = order.find(r ? name.substr(0, name.size() - reused.size()) : name);
    return it == order.end() ? order.size() : it->second;
  };
  std::stable_sort(x.stages.seconds.begin(), x.stages.seconds.end(),
                   [&](const auto& a, const auto& b) { return position(a.first) < position(b.first); });
  return write_experiment_report(x);
}

std::vector<StageKey> experiment_stage_keys(const ExperimentConfig& c) {
  Experiment x = start_experiment(c, /*plan*/ true);
  run_stages(x);
  return x.stages.keys;
}

}  // namespace omla::pipeline
