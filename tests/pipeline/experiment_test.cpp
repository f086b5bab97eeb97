#include "pipeline/experiment.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <map>
#include <set>

#include "core/check.h"
#include "core/file_io.h"
#include "formats/episode_store.h"
#include "tests/expect_error.h"
#include "tests/scratch_dir.h"
#include "train/options.h"

namespace omla::pipeline {

TEST(Experiment, ConfigsParseWithDefaultsAndRejectMistakes) {
  auto q = ExperimentConfig::builtin("quickstart");
  EXPECT_EQ(q.preset, "small");
  EXPECT_EQ(q.out, "out/quickstart");
  auto p = ExperimentConfig::builtin("paper");
  EXPECT_EQ(p.encoders, std::vector<std::string>({"A0", "A1"}));
  EXPECT_EQ(p.demo_counts, std::vector<int64_t>({20, 10, 5}));
  // its adaptation settings are those of `omla adapt --paper` (train::PaperValues)
  train::AdaptOptions paper;
  train::apply_paper_values(paper);
  EXPECT_EQ(p.epochs, paper.epochs);
  EXPECT_EQ(p.save_every, paper.save_every);
  EXPECT_EQ(p.meta_iterations, paper.meta.iterations);
  EXPECT_EQ(p.lora_rank, paper.lora.rank());
  EXPECT_NE(std::find(p.demo_counts.begin(), p.demo_counts.end(), paper.demos), p.demo_counts.end());
  auto c =
      ExperimentConfig::from_json(nlohmann::json::parse(R"({"name": "x", "methods": ["lora", "omla"], "scenes": 3})"));
  EXPECT_EQ(c.methods, std::vector<std::string>({"lora", "omla"}));
  EXPECT_EQ(c.scenes, 3);
  EXPECT_EQ(c.epochs, ExperimentConfig().epochs);
  EXPECT_EQ(ExperimentConfig::from_json(c.to_json()).to_json(), c.to_json());
  EXPECT_THROW(ExperimentConfig::from_json(nlohmann::json::parse(R"({"sceens": 3})")), Error);
  EXPECT_THROW(ExperimentConfig::from_json(nlohmann::json::parse(R"({"methods": ["maml"]})")), Error);
  EXPECT_THROW(ExperimentConfig::from_json(nlohmann::json::parse(R"({"scenes": "many"})")), Error);
  EXPECT_THROW(ExperimentConfig::from_json(nlohmann::json::parse(R"({"scenario": "S3"})")), Error);
  EXPECT_THROW(ExperimentConfig::builtin("nope"), Error);
  // each encoder's own image-size rule, checked before anything is recorded
  test::expect_error(
      [] { ExperimentConfig::from_json(nlohmann::json::parse(R"({"encoders": ["A1"], "image_size": 100})")); },
      "image_size", "A1 needs image_size >= 16 and divisible by 8, got 100");
  test::expect_error(
      [] { ExperimentConfig::from_json(nlohmann::json::parse(R"({"encoders": ["A0"], "image_size": 72})")); },
      "image_size", "A0 needs image_size divisible by 2 * patch_size = 16, got 72");
  test::expect_error([] { ExperimentConfig::from_json(nlohmann::json::parse(R"({"image_size": -8})")); }, "image_size",
                     "got -8");
  test::expect_error([] { ExperimentConfig::from_json(nlohmann::json::parse(R"({"encoders": ["A2"]})")); }, "encoder",
                     "unknown encoder 'A2'");
  // counts and rates out of their range are refused before any stage runs
  test::expect_error([] { ExperimentConfig::from_json(nlohmann::json::parse(R"({"pretrain_demos": -5})")); },
                     "pretrain_demos", "got -5");
  test::expect_error([] { ExperimentConfig::from_json(nlohmann::json::parse(R"({"demo_counts": [20, 0]})")); },
                     "demo_counts", "got 0");
  test::expect_error([] { ExperimentConfig::from_json(nlohmann::json::parse(R"({"scenes": 0})")); }, "scenes", "got 0");
  test::expect_error([] { ExperimentConfig::from_json(nlohmann::json::parse(R"({"demo_slip": 2})")); }, "demo_slip",
                     "got 2");
  for (const char* name : {"quickstart", "standard", "paper"}) EXPECT_NO_THROW(ExperimentConfig::builtin(name));
  EXPECT_EQ(
      ExperimentConfig::from_json(nlohmann::json::parse(R"({"encoders": ["A0", "A1"], "image_size": 80})")).image_size,
      80);
  EXPECT_EQ(ExperimentConfig::from_json(nlohmann::json::parse(R"({"image_size": 96})")).image_size, 96);
}

// the standard's tabletop-object recipe applies to that suite only: on tabletop-spatial the standard is the
// settings it had before, and a user's change wins over the recipe
TEST(Experiment, TheStandardCarriesItsObjectRecipeOnItsSuiteOnly) {
  const ExperimentConfig defaults;
  auto object = ExperimentConfig::builtin("standard");
  EXPECT_EQ(object.suite, "tabletop-object");
  EXPECT_TRUE(object.goal_select);
  EXPECT_FALSE(object.resnet_film);
  EXPECT_FALSE(object.task_token);
  EXPECT_EQ(object.pretrain_demos, 400);
  EXPECT_DOUBLE_EQ(object.object_loss, 5);
  EXPECT_EQ(object.object_keypoints, 64);
  EXPECT_DOUBLE_EQ(object.pretrain_ema, 0.999);
  EXPECT_DOUBLE_EQ(object.demo_slip, 0.25);
  auto spatial = ExperimentConfig::builtin("standard", {{"suite", "tabletop-spatial"}});
  EXPECT_EQ(spatial.suite, "tabletop-spatial");
  EXPECT_EQ(spatial.goal_select, defaults.goal_select);
  EXPECT_EQ(spatial.resnet_film, defaults.resnet_film);
  EXPECT_EQ(spatial.task_token, defaults.task_token);
  EXPECT_EQ(spatial.pretrain_demos, 200);
  EXPECT_DOUBLE_EQ(spatial.object_loss, defaults.object_loss);
  EXPECT_EQ(spatial.object_keypoints, defaults.object_keypoints);
  EXPECT_DOUBLE_EQ(spatial.pretrain_ema, defaults.pretrain_ema);
  EXPECT_DOUBLE_EQ(spatial.demo_slip, defaults.demo_slip);
  // every other setting is the same in both
  const std::set<std::string> recipe = {"suite",       "goal_select",  "resnet_film",      "task_token",
                                        "object_loss", "pretrain_ema", "object_keypoints", "pretrain_demos",
                                        "demo_slip"};
  auto o = object.to_json(), s = spatial.to_json();
  for (auto it = o.begin(); it != o.end(); ++it)
    if (!recipe.count(it.key())) EXPECT_EQ(it.value(), s[it.key()]) << it.key();
  auto changed = ExperimentConfig::builtin("standard", {{"pretrain_demos", 200}, {"task_token", true}});
  EXPECT_EQ(changed.pretrain_demos, 200);
  EXPECT_TRUE(changed.task_token);
  EXPECT_TRUE(changed.goal_select);
  // without goal_select nothing would read the task: the change is refused, not run
  test::expect_error(
      [] {
        ExperimentConfig::builtin("standard", {{"goal_select", false}});
      },
      "task_token", "reads the task through FiLM or goal_select only");
  // the recipe is what builtin_recipe says, and nothing on another suite or built-in
  const auto object_recipe = ExperimentConfig::builtin_recipe("standard", "tabletop-object");
  EXPECT_EQ(object_recipe.size(), recipe.size() - 1);  // every recipe key but the suite
  for (auto it = object_recipe.begin(); it != object_recipe.end(); ++it) EXPECT_EQ(o[it.key()], it.value()) << it.key();
  EXPECT_TRUE(ExperimentConfig::builtin_recipe("standard", "tabletop-spatial").empty());
  EXPECT_TRUE(ExperimentConfig::builtin_recipe("quickstart", "tabletop-object").empty());
  // the other built-ins carry no recipe
  EXPECT_EQ(ExperimentConfig::builtin("quickstart").to_json(),
            ExperimentConfig::builtin("quickstart", {{"suite", "tabletop-object"}}).to_json());
  test::expect_error([] { ExperimentConfig::builtin("standard", {{"suite", 3}}); }, "suite", "expected a string");
}

// a value of the wrong type names its setting (and the list element) and says what it takes
TEST(Experiment, SettingsChangeFromTheCommandLineAndAreCheckedLikeAFile) {
  auto q = ExperimentConfig::builtin("quickstart");
  auto changes = ExperimentConfig::setting_from_text("suite=tabletop-spatial");
  changes.update(ExperimentConfig::setting_from_text("pretrain_steps=3000"));
  changes.update(ExperimentConfig::setting_from_text("seeds=[0, 1]"));
  changes.update(ExperimentConfig::setting_from_text("adapter_lr=1e-3"));
  auto c = q.with(changes);
  EXPECT_EQ(c.suite, "tabletop-spatial");
  EXPECT_EQ(c.pretrain_steps, 3000);
  EXPECT_EQ(c.seeds, (std::vector<uint64_t>{0, 1}));
  EXPECT_DOUBLE_EQ(c.adapter_lr, 1e-3);
  // the rest stays the built-in's
  EXPECT_EQ(c.pretrain_demos, q.pretrain_demos);
  EXPECT_EQ(c.name, "quickstart");
  EXPECT_EQ(c.out, q.out);
  test::expect_error([] { ExperimentConfig::setting_from_text("pretrain_steps"); }, "pretrain_steps", "key=value");
  test::expect_error([] { ExperimentConfig::setting_from_text("=3"); }, "=3", "key=value");
  test::expect_error([&] { q.with(ExperimentConfig::setting_from_text("pretrain_step=3")); }, "pretrain_step",
                     "unknown experiment setting");
  test::expect_error([&] { q.with(ExperimentConfig::setting_from_text("pretrain_steps=many")); }, "pretrain_steps");
  test::expect_error([&] { q.with(ExperimentConfig::setting_from_text("image_size=100")); }, "image_size",
                     "divisible by 8");
  test::expect_error([&] { q.with(ExperimentConfig::setting_from_text("suite=tabletop-spatail")); }, "suite",
                     "unknown suite 'tabletop-spatail'");
  // the A1 stem's downsampling is a setting, checked by the policy's rule when the config is read
  EXPECT_EQ(q.with(ExperimentConfig::setting_from_text("resnet_stride=2")).resnet_stride, 2);
  test::expect_error([&] { q.with(ExperimentConfig::setting_from_text("resnet_stride=3")); }, "resnet_stride",
                     "1, 2, 4 or 8");
  test::expect_error([&] { q.with(ExperimentConfig::setting_from_text("resnet_width=-1")); }, "resnet_width",
                     "0 (the preset's)");
  test::expect_error([&] { q.with(ExperimentConfig::setting_from_text("object_keypoints=-2")); }, "object_keypoints",
                     "0 (the object head reads f_ve)");
  // more cameras than the policy has is named before any work, where an object loss uses them
  test::expect_error(
      [&] {
        q.with({{"object_loss", 5}, {"object_cameras", 3}});
      },
      "object_cameras", "0 (all) to cameras = 2");
  // pretraining's random shift reaches omla pretrain's --shift; a negative one is named before any work
  EXPECT_EQ(q.with(ExperimentConfig::setting_from_text("pretrain_shift=1")).pretrain_shift, 1);
  test::expect_error([&] { q.with(ExperimentConfig::setting_from_text("pretrain_shift=-1")); }, "pretrain_shift",
                     "0 or more pixels");
}

TEST(Experiment, AWrongTypeNamesTheSettingAndWhatItTakes) {
  auto parse = [](const char* text) { return ExperimentConfig::from_json(nlohmann::json::parse(text)); };
  test::expect_error([&] { parse(R"({"chunk": "five"})"); }, "chunk", "expected a whole number, got \"five\"");
  test::expect_error([&] { parse(R"({"history": 2.5})"); }, "history", "expected a whole number, got 2.5");
  test::expect_error([&] { parse(R"({"text_film": 1})"); }, "text_film", "expected true or false");
  test::expect_error([&] { parse(R"({"demo_counts": [20, "10"]})"); }, "demo_counts[1]", "expected a whole number");
  test::expect_error([&] { parse(R"({"methods": "lora"})"); }, "methods", "expected a list");
  // a whole number stands for a number
  EXPECT_DOUBLE_EQ(parse(R"({"goal_loss": 2})").goal_loss, 2.0);
}

namespace {

// stage -> key
std::map<std::string, nlohmann::json> keys_by_stage(const ExperimentConfig& c) {
  std::map<std::string, nlohmann::json> keys;
  for (const auto& k : experiment_stage_keys(c)) {
    EXPECT_TRUE(keys.emplace(k.stage, k.key).second) << "stage " << k.stage << " twice";
  }
  return keys;
}

bool starts_with_any(const std::string& stage, const std::vector<std::string>& prefixes) {
  for (const auto& p : prefixes)
    if (stage.rfind(p, 0) == 0) return true;
  return false;
}

}  // namespace

TEST(Experiment, ChangingAnySettingReRunsItsStagesAndTheStagesAfterThemAndNothingBefore) {
  ExperimentConfig c;
  c.out = "/tmp/omla_experiment_keys";
  c.methods = {"er", "omla"};
  c.curve_every = 100;  // the base's learning curve is a result of pretraining
  c.text_film = true;   // so that the policy reads the task without its task token too
  const auto plan = experiment_stage_keys(c);
  const auto before = keys_by_stage(c);
  // every setting (a new one fails here until it is listed): a changed value, and the stages it changes
  // itself (prefixes); the stages reading those change with them, all others must not
  const std::map<std::string, std::pair<nlohmann::json, std::vector<std::string>>> changes = {
      {"name", {"renamed", {}}},
      {"out", {"/tmp/omla_experiment_keys_moved", {}}},  // paths are relative to it: a moved folder is reused
      {"suite", {"tabletop-spatial", {"demos-", "ingest", "pretrain-", "eval-"}}},
      {"preset", {"paper", {"ingest", "pretrain-"}}},
      {"encoders", {{"A0", "A1"}, {}}},  // adds A1's stages
      {"methods", {{"er", "omla", "lora"}, {}}},
      {"demo_counts", {{20, 10}, {}}},
      {"seeds", {{0, 1}, {}}},
      {"scenario", {"S2", {"adapt-"}}},
      {"other_suite", {"tabletop-object", {}}},  // only S1 records it
      {"history", {4, {"pretrain-"}}},
      {"gmm_modes", {3, {"pretrain-"}}},
      {"image_size", {96, {"ingest", "pretrain-"}}},
      {"chunk", {10, {"pretrain-"}}},
      {"proprio", {{"observation.state.joint", "observation.state.ee_pos"}, {"pretrain-"}}},
      {"goal_loss", {1.0, {"pretrain-"}}},
      {"object_loss", {1.0, {"pretrain-"}}},
      {"text_film", {false, {"pretrain-"}}},
      {"task_token", {false, {"pretrain-"}}},
      {"resnet_film", {false, {}}},   // A1's FiLM: this config pretrains A0 only
      {"resnet_stride", {2, {}}},     // A1's stem: this config pretrains A0 only
      {"resnet_width", {32, {}}},     // A1's too
      {"object_keypoints", {8, {}}},  // A1's, and only with an object loss
      {"object_cameras", {1, {}}},    // the same
      {"goal_select", {true, {}}},    // only with a grasp-point and an object loss
      {"pretrain_demos", {30, {"demos-", "pretrain-", "adapt-"}}},
      {"demo_slip", {0.25, {"demos-"}}},
      {"pretrain_steps", {10, {"pretrain-"}}},
      {"pretrain_lr", {1e-4, {"pretrain-"}}},
      {"pretrain_batch", {8, {"pretrain-"}}},
      {"pretrain_window", {1, {"pretrain-"}}},
      {"pretrain_shift", {1, {"pretrain-"}}},
      {"pretrain_ema", {0.99, {"pretrain-"}}},
      {"sequence_epochs", {2, {"pretrain-"}}},
      {"sequence_lr", {1e-4, {"pretrain-"}}},
      {"curve_every", {50, {"pretrain-"}}},
      {"curve_scenes", {2, {"pretrain-"}}},
      {"epochs", {3, {"adapt-"}}},
      {"save_every", {1, {"adapt-"}}},
      {"meta_iterations", {5, {"adapt-A0-omla"}}},  // OMLA's only: er and lora never meta-learn
      {"lora_rank", {4, {"adapt-"}}},
      {"adapt_scope", {"all", {"adapt-"}}},
      {"adapt_goal_loss", {0.5, {"adapt-"}}},
      {"adapter_lr", {1e-3, {"adapt-A0-omla"}}},  // the adapter methods only (er keeps its own rate)
      {"adapt_batch", {16, {"adapt-"}}},
      {"adapt_ema", {0.99, {"adapt-"}}},
      {"scenes", {3, {"eval-"}}},
      {"eval_seeds", {{0}, {"eval-"}}},
      {"max_steps", {100, {"pretrain-", "eval-"}}},
      {"threads", {1, {}}},   // results are the same for any thread count
      {"jobs", {1, {}}},      // and for any number of stages run at once
      {"maps", {false, {}}},  // the report's figure only
  };
  const nlohmann::json settings = c.to_json();
  for (auto it = settings.begin(); it != settings.end(); ++it) {
    const std::string setting = it.key();
    auto change = changes.find(setting);
    ASSERT_NE(change, changes.end()) << "setting " << setting << ": say which stages a change of it re-runs";
    nlohmann::json j = settings;
    j[setting] = change->second.first;
    const auto changed_plan = experiment_stage_keys(ExperimentConfig::from_json(j));
    // changed: a stage that is new, or whose key differs
    std::set<std::string> changed;
    for (const auto& k : changed_plan)
      if (!before.count(k.stage) || before.at(k.stage) != k.key) changed.insert(k.stage);
    for (const auto& k : changed_plan) {
      if (!before.count(k.stage)) continue;  // a stage only the new settings run
      bool reads_changed = false;
      for (const auto& i : k.inputs) reads_changed |= changed.count(i) > 0;
      const bool changes_itself = starts_with_any(k.stage, change->second.second);
      EXPECT_EQ(changed.count(k.stage) > 0, reads_changed || changes_itself)
          << setting << ": stage " << k.stage << (reads_changed ? " reads a changed stage" : "")
          << (changes_itself ? " is one the setting changes" : "");
      if (changes_itself && !reads_changed) {
        EXPECT_NE(before.at(k.stage)["options"], k.key["options"]) << setting << ": stage " << k.stage;
      }
    }
  }
  // the stages read what they are built on
  auto inputs_of = [&](const std::string& stage) {
    for (const auto& k : plan)
      if (k.stage == stage) return k.inputs;
    ADD_FAILURE() << "no stage " << stage;
    return std::vector<std::string>();
  };
  EXPECT_EQ(inputs_of("ingest"), std::vector<std::string>({"demos-tabletop-object"}));
  EXPECT_EQ(inputs_of("adapt-A0-omla-d20-s0"), std::vector<std::string>({"pretrain-A0", "features-A0"}));
  EXPECT_EQ(inputs_of("eval-A0-omla-d20-s0"), std::vector<std::string>({"adapt-A0-omla-d20-s0"}));
  // A1's stem stride re-runs A1's pretraining (and what reads it), not A0's
  auto expect_a1_pretraining_only = [&](const ExperimentConfig& from, const ExperimentConfig& to) {
    const auto k_from = keys_by_stage(from), k_to = keys_by_stage(to);
    EXPECT_EQ(k_from.at("pretrain-A0"), k_to.at("pretrain-A0"));
    EXPECT_NE(k_from.at("pretrain-A1"), k_to.at("pretrain-A1"));
  };
  auto both = c;
  both.encoders = {"A0", "A1"};
  auto finer = both;
  finer.resnet_stride = 2;
  expect_a1_pretraining_only(both, finer);
  // and A1's FiLM
  auto agnostic = both;
  agnostic.resnet_film = false;
  expect_a1_pretraining_only(both, agnostic);
  // so does A1's width; the object head's own keypoints only where an object loss trains them
  auto wider = both;
  wider.resnet_width = 32;
  expect_a1_pretraining_only(both, wider);
  auto points = both;
  points.object_keypoints = 8;
  EXPECT_EQ(keys_by_stage(both).at("pretrain-A1"), keys_by_stage(points).at("pretrain-A1"));
  auto objects = both;
  objects.object_loss = 5;
  auto object_points = objects;
  object_points.object_keypoints = 8;
  expect_a1_pretraining_only(objects, object_points);
  auto agent_view = objects;
  agent_view.object_cameras = 1;
  EXPECT_NE(keys_by_stage(objects).at("pretrain-A1"), keys_by_stage(agent_view).at("pretrain-A1"));
  // the grasp point picked among the objects: only where both heads are trained, and then every encoder's
  auto select = objects;
  select.goal_select = true;
  EXPECT_EQ(keys_by_stage(objects), keys_by_stage(select));  // no grasp-point loss
  auto goals = objects;
  goals.goal_loss = 1;
  auto goals_select = goals;
  goals_select.goal_select = true;
  EXPECT_NE(keys_by_stage(goals).at("pretrain-A0"), keys_by_stage(goals_select).at("pretrain-A0"));
  EXPECT_NE(keys_by_stage(goals).at("pretrain-A1"), keys_by_stage(goals_select).at("pretrain-A1"));
}

}  // namespace omla::pipeline

#include <unistd.h>

#include <filesystem>

#include "core/file_io.h"
#include "core/progress.h"

namespace omla::pipeline {

// the whole pipeline on a tiny budget: every stage runs, writes its outputs, and is reused the second time
TEST(Experiment, TinyPipelineRunsEndToEndAndIsReusedWhenRunAgain) {
  Progress::set_quiet(true);
  test::ScratchDir scratch("experiment");
  const std::filesystem::path dir = scratch.path();
  auto c =
      ExperimentConfig::from_json(nlohmann::json::parse(R"({"name": "tiny", "pretrain_demos": 3, "demo_counts": [2],
      "pretrain_steps": 4, "epochs": 2, "save_every": 1, "meta_iterations": 3, "lora_rank": 4, "scenes": 1, "eval_seeds": [0],
      "max_steps": 8, "methods": ["er", "lora", "omla"]})"));
  c.out = dir.string();
  auto first = run_experiment(c);
  EXPECT_TRUE(path_exists(first.report_md));
  EXPECT_TRUE(path_exists(first.report_html));
  EXPECT_TRUE(path_exists(dir.string() + "/report/figures/fwt.svg"));
  EXPECT_TRUE(path_exists(dir.string() + "/report/figures/tsne_after.svg"));
  auto results = nlohmann::json::parse(read_text_file(dir.string() + "/report/results.json"));
  ASSERT_EQ(results["methods"].size(), 3u);
  for (auto& m : results["methods"]) {
    EXPECT_EQ(m["record"]["tasks"], nlohmann::json({5, 6, 7, 8, 9}));
    // adapters never forget: their backward transfer is measured as exactly 0
    if (m["method"] != "er") {
      EXPECT_EQ(m["metrics"]["bwt_mean"], 0.0);
    }
    EXPECT_FALSE(m["evaluations"].empty());
    // a kept adapter is the same file after every later task: its result is reused, not run again (the same
    // checkpoint's learning evaluation); ER's kept policy changes with each task, so all of its evaluations run
    for (auto& e : m["evaluations"]) {
      const bool after = e["role"].get<std::string>().rfind("after task", 0) == 0;
      EXPECT_EQ(e.value("reused", false), after && m["method"] != "er") << m["method"] << " " << e["role"];
      if (!e.value("reused", false)) continue;
      int found = 0;
      for (auto& l : m["evaluations"])
        if (l["role"] == "learning" && l["checkpoint"] == e["checkpoint"] && l["store_task"] == e["store_task"]) {
          EXPECT_EQ(l["steps"], e["steps"]);
          EXPECT_EQ(l["stages"], e["stages"]);
          ++found;
        }
      EXPECT_EQ(found, 1) << e["checkpoint"];
    }
  }
  EXPECT_NE(first.table.find("OMLA FWT"), std::string::npos);
  // pretraining tasks get pretrain_demos, the adaptation tasks only the demos adaptation reads
  auto store = formats::EpisodeStore::open(dir.string() + "/store.zarr");
  for (int64_t t = 0; t < 10; ++t) EXPECT_EQ(store->episodes_of_task(t).size(), t < 5 ? 3u : 2u) << "task " << t + 1;
  // the base was evaluated on its five pretraining tasks, and the report says how to read the table
  auto base_eval = nlohmann::json::parse(read_text_file(dir.string() + "/base_A0_eval.json"));
  EXPECT_EQ(base_eval["tasks"].size(), 5u);
  EXPECT_NE(first.verdict.find("pretraining tasks"), std::string::npos);
  EXPECT_NE(read_text_file(first.report_md).find("The base policy on its pretraining tasks"), std::string::npos);
  auto second = run_experiment(c);
  // the report gives this run's wall time beside the stages' sum: all reused, the second took less
  EXPECT_NE(read_text_file(first.report_md).find("this run, start to report (wall)"), std::string::npos);
  EXPECT_GT(first.wall_seconds, 0);
  EXPECT_LT(second.wall_seconds, first.wall_seconds);
  ASSERT_EQ(second.stage_seconds.size(), first.stage_seconds.size());
  for (size_t i = 0; i < second.stage_seconds.size(); ++i) {
    // reused, and reported with the time it took when it ran
    EXPECT_EQ(second.stage_seconds[i].first, first.stage_seconds[i].first + " (reused)");
    EXPECT_DOUBLE_EQ(second.stage_seconds[i].second, first.stage_seconds[i].second);
  }
  // a record is not trusted over the files: with its base gone, pretraining runs again, and so does every stage
  // that reads it, directly or not (their inputs are new), and nothing before it
  const std::string base = dir.string() + "/base_A0.safetensors";
  std::filesystem::remove(base);
  auto third = run_experiment(c);
  ASSERT_EQ(third.stage_seconds.size(), first.stage_seconds.size());
  for (size_t i = 0; i < third.stage_seconds.size(); ++i) {
    const auto& stage = first.stage_seconds[i].first;
    const bool before = stage == "ingest" || stage.rfind("demos-", 0) == 0;
    EXPECT_EQ(third.stage_seconds[i].first, before ? stage + " (reused)" : stage);
  }
  EXPECT_TRUE(path_exists(base));
  // a stage whose record says it was still running (killed while it replaced its outputs) runs again
  const std::string eval_record = dir.string() + "/stages/eval-base-A0.json";
  auto killed = nlohmann::json::parse(read_text_file(eval_record));
  killed.erase("seconds");
  killed["running"] = true;
  write_file_atomic(eval_record, killed.dump());
  auto fourth = run_experiment(c);
  for (size_t i = 0; i < fourth.stage_seconds.size(); ++i) {
    const auto& stage = first.stage_seconds[i].first;
    EXPECT_EQ(fourth.stage_seconds[i].first, stage == "eval-base-A0" ? stage : stage + " (reused)");
  }
}

}  // namespace omla::pipeline

namespace omla::pipeline {

// the stages of independent runs run at once (jobs) and compute exactly what they compute one after another:
// the same adapters, byte for byte, and the same episodes
TEST(Experiment, RunsAtOnceComputeWhatTheyComputeOneAfterAnother) {
  Progress::set_quiet(true);
  test::ScratchDir scratch("experiment_jobs");
  const std::string one = scratch.path() + "/one", two = scratch.path() + "/two";
  auto c = ExperimentConfig::from_json(nlohmann::json::parse(R"({"name": "tiny", "pretrain_demos": 3,
      "demo_counts": [2], "pretrain_steps": 4, "epochs": 2, "save_every": 1, "meta_iterations": 3, "lora_rank": 4,
      "scenes": 1, "eval_seeds": [0], "max_steps": 8, "methods": ["er", "lora", "omla"], "maps": false,
      "threads": 1, "jobs": 1})"));
  c.out = one;
  run_experiment(c);
  // the same demos, store, base and cache; only the stages after the cache run again, three at once
  std::filesystem::copy(one, two, std::filesystem::copy_options::recursive);
  std::filesystem::remove_all(two + "/runs");
  for (const auto& e : std::filesystem::directory_iterator(two + "/stages")) {
    const std::string name = e.path().filename().string();
    if (name.rfind("adapt-", 0) == 0 || name.rfind("eval-", 0) == 0) std::filesystem::remove(e.path());
  }
  c.out = two;
  c.jobs = 3;
  const auto report = run_experiment(c);
  size_t ran = 0;
  for (const auto& [stage, s] : report.stage_seconds) ran += stage.find("(reused)") == std::string::npos;
  EXPECT_EQ(ran, 2u * 3u + 2u);  // adapt and eval of 3 methods, the base's two evaluations
  size_t checkpoints = 0;
  for (const auto& e : std::filesystem::recursive_directory_iterator(one + "/runs")) {
    if (e.path().extension() != ".safetensors") continue;
    const std::string rel = std::filesystem::relative(e.path(), one).string();
    EXPECT_TRUE(read_text_file(one + "/" + rel) == read_text_file(two + "/" + rel)) << rel;
    ++checkpoints;
  }
  EXPECT_GT(checkpoints, 10u);
  for (const auto& e : std::filesystem::directory_iterator(one + "/runs")) {
    const std::string run = e.path().filename().string();
    auto a = nlohmann::json::parse(read_text_file(one + "/runs/" + run + "/eval.json"));
    auto b = nlohmann::json::parse(read_text_file(two + "/runs/" + run + "/eval.json"));
    EXPECT_EQ(a["record"], b["record"]) << run;
    ASSERT_EQ(a["evaluations"].size(), b["evaluations"].size()) << run;
    for (size_t i = 0; i < a["evaluations"].size(); ++i) {
      EXPECT_EQ(a["evaluations"][i]["steps"], b["evaluations"][i]["steps"]) << run << " " << i;
      EXPECT_EQ(a["evaluations"][i]["stages"], b["evaluations"][i]["stages"]) << run << " " << i;
    }
  }
  for (const std::string f : {"/base_A0_eval.json", "/base_A0_zero_shot.json"}) {
    auto a = nlohmann::json::parse(read_text_file(one + f)), b = nlohmann::json::parse(read_text_file(two + f));
    EXPECT_EQ(a["summary"], b["summary"]) << f;
    EXPECT_EQ(a["tasks"], b["tasks"]) << f;
  }
}

}  // namespace omla::pipeline
