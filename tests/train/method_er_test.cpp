// ER's behaviour (train/method_er.cpp) through its hooks, on a hand-built AdaptRun: a store of 4 tasks and a
// tiny base, no training.
#include <gtest/gtest.h>

#include <algorithm>
#include <set>

#include "tests/formats/small_synthetic_store.h"
#include "tests/model/model_test_util.h"
#include "tests/scratch_dir.h"
#include "train/adapt_run.h"
#include "train/data.h"

namespace omla::train {
namespace {

bool same(const formats::Window& a, const formats::Window& b) { return a.episode == b.episode && a.start == b.start; }

// The run state ER reads: the store, the base's history and the earlier tasks' episodes.
struct ErRun {
  test::ScratchDir dir{"method_er"};
  AdaptOptions options;
  std::shared_ptr<formats::EpisodeStore> store;
  std::unique_ptr<AdaptRun> run;

  ErRun() {
    store = formats::testing::small_synthetic_store(dir.path("s.zarr"), 8, 12, 4);
    options.method = "er";
    options.out = dir.path("er");
    options.replay_windows = 5;
    options.replay_batch = 6;
    options.run.seed = 3;
    run = std::make_unique<AdaptRun>(options);
    run->store_ = store;
    run->base_ = std::make_unique<model::Policy>(model::testing::tiny_config(), torch::kCPU, torch::kFloat32, 1);
  }
  void earlier_tasks(std::initializer_list<int64_t> tasks) {
    run->D_.clear();
    for (int64_t t : tasks) run->D_[t] = task_episodes(*store, t, 0);
  }
  // the windows ER adds at `step` of `task` to a batch of one new window
  std::vector<formats::Window> added(Method& er, int64_t task, int64_t step) {
    std::vector<formats::Window> batch = {formats::Window{store->episodes_of_task(task)[0], 0}};
    er.add_to_batch(*run, task, step, batch);
    EXPECT_TRUE(same(batch[0], formats::Window{store->episodes_of_task(task)[0], 0})) << "the new window stays first";
    return std::vector<formats::Window>(batch.begin() + 1, batch.end());
  }
};

TEST(MethodEr, EachStepAddsReplayBatchWindowsFromTheEarlierTasksBufferOnly) {
  ErRun r;
  r.earlier_tasks({0, 1});
  auto er = make_method("er");
  er->start_finetune(*r.run, 2);
  auto buffer = replay_buffer(*r.store, r.run->D_, r.run->base_->config().history, r.options.replay_windows);
  ASSERT_EQ(buffer.size(), 10u);  // the first 5 windows of each earlier task
  std::set<int64_t> tasks_replayed;
  for (int64_t step = 0; step < 20; ++step) {
    auto windows = r.added(*er, 2, step);
    ASSERT_EQ(windows.size(), 6u) << "step " << step;
    for (auto& w : windows) {
      EXPECT_TRUE(std::any_of(buffer.begin(), buffer.end(), [&](auto& b) { return same(b, w); }))
          << "episode " << w.episode << " start " << w.start << " is not in the replay buffer";
      tasks_replayed.insert(r.store->episode_task(w.episode));
    }
  }
  EXPECT_EQ(tasks_replayed, (std::set<int64_t>{0, 1})) << "both earlier tasks are replayed, never the current one";
}

TEST(MethodEr, TheDrawsRepeatForASeedTaskAndStepAndDifferAcrossSteps) {
  ErRun r;
  r.earlier_tasks({0, 1});
  auto er = make_method("er"), again = make_method("er");
  er->start_finetune(*r.run, 2);
  again->start_finetune(*r.run, 2);
  auto draws = [](const std::vector<formats::Window>& ws) {
    std::vector<std::pair<int64_t, int64_t>> out;
    for (auto& w : ws) out.emplace_back(w.episode, w.start);
    return out;
  };
  EXPECT_EQ(draws(r.added(*er, 2, 4)), draws(r.added(*again, 2, 4)));
  EXPECT_NE(draws(r.added(*er, 2, 4)), draws(r.added(*er, 2, 5)));
  EXPECT_NE(draws(r.added(*er, 2, 4)), draws(r.added(*er, 3, 4))) << "the task is part of the stream";
}

TEST(MethodEr, TheBufferIsRebuiltAtEachTaskAndEmptyBeforeTheFirstEarlierTask) {
  ErRun r;
  auto er = make_method("er");
  r.earlier_tasks({});
  er->start_finetune(*r.run, 0);
  EXPECT_TRUE(r.added(*er, 0, 0).empty()) << "nothing to replay for the first task";
  r.earlier_tasks({0});
  er->start_finetune(*r.run, 1);
  auto after_one = r.added(*er, 1, 0);
  EXPECT_EQ(after_one.size(), 6u);
  for (auto& w : after_one) EXPECT_EQ(r.store->episode_task(w.episode), 0);
  r.earlier_tasks({2});
  er->start_finetune(*r.run, 3);
  auto after_other = r.added(*er, 3, 0);
  EXPECT_EQ(after_other.size(), 6u);
  for (auto& w : after_other) EXPECT_EQ(r.store->episode_task(w.episode), 2) << "the old buffer is gone";
}

}  // namespace
}  // namespace omla::train
