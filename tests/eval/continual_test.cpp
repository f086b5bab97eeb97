// Evaluating a whole continual run: its results' JSON, suite tasks by instruction, and the run folders it
// refuses before loading any policy (eval/continual.cpp).
#include "eval/continual.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "core/file_io.h"
#include "core/run_layout.h"
#include "sim/suite.h"
#include "tests/expect_error.h"
#include "tests/scratch_dir.h"

namespace omla::eval {
namespace {

using omla::test::expect_error;

TEST(Continual, ResultsRoundTripThroughJsonAndRecomputeTheirMetrics) {
  MethodResults r;
  r.method = "lora";
  r.run_dir = "runs/lora";
  r.record.tasks = {5, 6};
  r.record.epochs = {{5, 10}, {5, 10}};
  r.record.curve = {{0.2, 0.6}, {0.4, 0.3}};
  r.record.kept = {{0.6}, {0.5, 0.4}};
  r.metrics = compute_metrics(r.record);
  r.evaluations.push_back({{"epoch", 5}});
  auto back = MethodResults::from_json(r.to_json());
  EXPECT_EQ(back.method, "lora");
  EXPECT_EQ(back.run_dir, "runs/lora");
  EXPECT_EQ(back.record.to_json(), r.record.to_json());
  EXPECT_EQ(back.evaluations, r.evaluations);
  // the paper's FWT: the best success reached while learning each task
  EXPECT_EQ(back.metrics.fwt, std::vector<double>({0.6, 0.4}));
  EXPECT_NEAR(back.metrics.bwt[1], 0.5 - 0.6, 1e-12);
  auto partial = nlohmann::json{{"method", "omla"}, {"record", r.record.to_json()}};  // older files: no run_dir
  EXPECT_EQ(MethodResults::from_json(partial).run_dir, "");
}

TEST(Continual, SuiteTasksAreMatchedByInstruction) {
  const auto& suite = sim::get_suite("tabletop-object");
  for (const auto& t : suite.tasks) EXPECT_EQ(suite_task_of(suite.name, t.instruction), t.index);
  expect_error([&] { suite_task_of(suite.name, "juggle three cubes"); }, "task",
               "is not a task of the tabletop-object suite");
}

TEST(Continual, ARunThatIsNotCompleteIsRefusedNamingItsRunJson) {
  test::ScratchDir dir("continual_runs");
  ContinualEvalOptions o;
  RunLayout none(dir.path("none"));
  expect_error([&] { evaluate_run(dir.path("none"), o); }, none.run_json(), "not a training run");
  auto write_run = [&](const std::string& name, const std::string& json) {
    RunLayout layout(dir.path(name));
    std::filesystem::create_directories(dir.path(name));
    write_file_atomic(layout.run_json(), json);
    return layout.run_json();
  };
  auto malformed = write_run("malformed", "{\"tasks\": [5]}");
  expect_error([&] { evaluate_run(dir.path("malformed"), o); }, malformed, "run.json is malformed");
  auto unfinished = write_run("unfinished", R"({"method": "lora", "tasks": [5, 6], "tasks_done": [5]})");
  expect_error([&] { evaluate_run(dir.path("unfinished"), o); }, unfinished,
               "the run finished 1 of its 2 tasks; run `omla adapt` again");
  auto unknown = write_run("unknown", R"({"method": "maml", "tasks": [5], "tasks_done": [5]})");
  expect_error([&] { evaluate_run(dir.path("unknown"), o); }, unknown, "unknown method 'maml'");
}

TEST(Continual, OptionsRecordEveryField) {
  ContinualEvalOptions o;
  o.epochs = {5, 10};
  o.device = "cuda:1";
  auto j = o.to_json();
  EXPECT_EQ(j.at("epochs"), nlohmann::json({5, 10}));
  EXPECT_EQ(j.at("device"), "cuda:1");
  EXPECT_EQ(j.at("rollout"), o.rollout.to_json());
}

}  // namespace
}  // namespace omla::eval
