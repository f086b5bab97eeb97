#include "eval/metrics.h"

#include <gtest/gtest.h>

#include "core/check.h"

namespace omla::eval {

TEST(Metrics, PaperAndLiberoDefinitions) {
  SuccessRecord r;
  r.tasks = {5, 6, 7};
  r.epochs = {{5, 10, 15}, {5, 10}, {5, 10, 15}};
  r.curve = {{0.2, 0.6, 0.4}, {0.5, 0.3}, {0.1, 0.1, 0.9}};
  // kept[t][k]: the model kept after task t on task k
  r.kept = {{0.6}, {0.4, 0.5}, {0.3, 0.5, 0.9}};
  auto m = compute_metrics(r);
  EXPECT_DOUBLE_EQ(m.fwt[0], 0.6);
  EXPECT_DOUBLE_EQ(m.fwt[1], 0.5);
  EXPECT_DOUBLE_EQ(m.fwt[2], 0.9);
  EXPECT_NEAR(m.fwt_mean, 2.0 / 3.0, 1e-12);
  EXPECT_DOUBLE_EQ(m.bwt[0], 0.0);
  EXPECT_NEAR(m.bwt[1], 0.4 - 0.6, 1e-12);
  EXPECT_NEAR(m.bwt[2], ((0.3 - 0.6) + (0.5 - 0.5)) / 2, 1e-12);
  EXPECT_NEAR(m.bwt_mean, (-0.2 - 0.15) / 2, 1e-12);
  // LIBERO FWT holds the best after the best checkpoint: (0.2 + 0.6 + 0.6) / 3
  EXPECT_NEAR(m.libero_fwt[0], 1.4 / 3, 1e-12);
  EXPECT_NEAR(m.libero_fwt[1], 0.5, 1e-12);
  EXPECT_NEAR(m.libero_fwt[2], (0.1 + 0.1 + 0.9) / 3, 1e-12);
  // NBT_k = mean over later t of kept[k][k] - kept[t][k]
  EXPECT_NEAR(m.nbt[0], ((0.6 - 0.4) + (0.6 - 0.3)) / 2, 1e-12);
  EXPECT_NEAR(m.nbt[1], 0.5 - 0.5, 1e-12);
  EXPECT_DOUBLE_EQ(m.nbt[2], 0.0);
  // AUC_k = (FWT_k + sum of later kept) / (K - k)
  EXPECT_NEAR(m.auc[0], (1.4 / 3 + 0.4 + 0.3) / 3, 1e-12);
  EXPECT_NEAR(m.auc[2], (1.1 / 3) / 1, 1e-12);
  auto back = SuccessRecord::from_json(r.to_json());
  EXPECT_EQ(back.kept, r.kept);
}

TEST(Metrics, AdaptersThatNeverForgetHaveZeroBackwardTransfer) {
  SuccessRecord r;
  r.tasks = {5, 6};
  r.epochs = {{1}, {1}};
  r.curve = {{0.7}, {0.4}};
  r.kept = {{0.7}, {0.7, 0.4}};
  auto m = compute_metrics(r);
  EXPECT_DOUBLE_EQ(m.bwt[1], 0.0);
  EXPECT_DOUBLE_EQ(m.nbt[0], 0.0);
}

// two seeds whose best checkpoints differ: the mean of their metrics keeps an adapter's BWT at 0 and FWT at the
// mean of the bests, where the metrics of the mean curves would give FWT 0.5 and BWT 0.1
TEST(Metrics, SeedsAverageTheirMetricsNotTheirCurves) {
  SuccessRecord a, b;
  a.tasks = b.tasks = {5, 6};
  a.epochs = b.epochs = {{1, 2}, {1, 2}};
  a.curve = {{0.6, 0.2}, {0.3, 0.3}};
  a.kept = {{0.6}, {0.6, 0.3}};
  b.curve = {{0.2, 0.6}, {0.3, 0.3}};
  b.kept = {{0.6}, {0.6, 0.3}};
  auto m = mean_metrics({compute_metrics(a), compute_metrics(b)});
  EXPECT_DOUBLE_EQ(m.fwt[0], 0.6);
  EXPECT_DOUBLE_EQ(m.bwt[1], 0.0);
  EXPECT_DOUBLE_EQ(m.bwt_mean, 0.0);
  EXPECT_DOUBLE_EQ(m.fwt_mean, 0.45);
  EXPECT_THROW(mean_metrics({}), Error);
  SuccessRecord one_task;
  one_task.tasks = {5};
  one_task.epochs = {{1}};
  one_task.curve = {{0.5}};
  one_task.kept = {{0.5}};
  EXPECT_THROW(mean_metrics({compute_metrics(a), compute_metrics(one_task)}), Error);
}

TEST(Metrics, MalformedRecordsAreErrors) {
  SuccessRecord r;
  r.tasks = {5, 6};
  r.epochs = {{1}, {}};
  r.curve = {{0.7}, {}};
  r.kept = {{0.7}, {0.7, 0.4}};
  EXPECT_THROW(compute_metrics(r), Error);
  r.curve = {{0.7}, {0.2}};
  r.epochs = {{1}, {1}};
  r.kept = {{0.7}, {0.7}};
  EXPECT_THROW(compute_metrics(r), Error);
}

}  // namespace omla::eval
