#include "pipeline/experiment.h"

#include <gtest/gtest.h>

#include "core/check.h"
#include "tests/scratch_dir.h"

namespace omla::pipeline {

TEST(Experiment, ConfigsParseWithDefaultsAndRejectMistakes) {
  auto q = ExperimentConfig::builtin("quickstart");
  EXPECT_EQ(q.preset, "small");
  EXPECT_EQ(q.out, "out/quickstart");
  auto p = ExperimentConfig::builtin("paper");
  EXPECT_EQ(p.encoders, std::vector<std::string>({"A0", "A1"}));
  EXPECT_EQ(p.demo_counts, std::vector<int64_t>({20, 10, 5}));
  auto c = ExperimentConfig::from_json(nlohmann::json::parse(R"({"name": "x", "methods": ["lora", "omla"], "scenes": 3})"));
  EXPECT_EQ(c.methods, std::vector<std::string>({"lora", "omla"}));
  EXPECT_EQ(c.scenes, 3);
  EXPECT_EQ(c.epochs, ExperimentConfig().epochs);
  EXPECT_EQ(ExperimentConfig::from_json(c.to_json()).to_json(), c.to_json());
  EXPECT_THROW(ExperimentConfig::from_json(nlohmann::json::parse(R"({"sceens": 3})")), Error);
  EXPECT_THROW(ExperimentConfig::from_json(nlohmann::json::parse(R"({"methods": ["maml"]})")), Error);
  EXPECT_THROW(ExperimentConfig::from_json(nlohmann::json::parse(R"({"scenes": "many"})")), Error);
  EXPECT_THROW(ExperimentConfig::from_json(nlohmann::json::parse(R"({"scenario": "S3"})")), Error);
  EXPECT_THROW(ExperimentConfig::builtin("nope"), Error);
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
  auto c = ExperimentConfig::from_json(nlohmann::json::parse(R"({"name": "tiny", "pretrain_demos": 2, "demo_counts": [2],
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
  }
  EXPECT_NE(first.table.find("OMLA FWT"), std::string::npos);
  // the base was evaluated on its five pretraining tasks, and the report says how to read the table
  auto base_eval = nlohmann::json::parse(read_text_file(dir.string() + "/base_A0_eval.json"));
  EXPECT_EQ(base_eval["tasks"].size(), 5u);
  EXPECT_NE(first.verdict.find("pretraining tasks"), std::string::npos);
  EXPECT_NE(read_text_file(first.report_md).find("The base policy on its pretraining tasks"), std::string::npos);
  auto second = run_experiment(c);
  ASSERT_EQ(second.stage_seconds.size(), first.stage_seconds.size());
  for (size_t i = 0; i < second.stage_seconds.size(); ++i) {
    // reused, and reported with the time it took when it ran
    EXPECT_EQ(second.stage_seconds[i].first, first.stage_seconds[i].first + " (reused)");
    EXPECT_DOUBLE_EQ(second.stage_seconds[i].second, first.stage_seconds[i].second);
  }
}

}  // namespace omla::pipeline
