// OMLA's behaviour (train/method_omla.cpp) in `omla adapt` runs of one task on the tiny store: the meta phase
// before the task's fine-tuning, the meta_init file it writes and the lines it logs.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include "core/run_layout.h"
#include "tests/train/train_test_util.h"

namespace omla::train {

using namespace testing;

namespace {

// Whether every B of the adapter is zero: the fresh adapter, which leaves the base exactly as it is.
bool every_b_is_zero(const model::Adapter& a) {
  for (size_t i = 1; i < a.params().size(); i += 2)
    if (a.params()[i].abs().max().item<double>() != 0) return false;
  return true;
}

// The meta phase's metrics lines of `task`.
std::vector<nlohmann::json> meta_lines(const AdaptOptions& o, int64_t task) {
  std::ifstream f(RunLayout(o.out).metrics());
  std::vector<nlohmann::json> out;
  for (std::string line; std::getline(f, line);) {
    auto j = nlohmann::json::parse(line);
    if (j.value("phase", "") == "meta" && j.value("task", -1) == task) out.push_back(j);
  }
  return out;
}

}  // namespace

TEST(MethodOmla, TheMetaPhaseMovesTheAdapterInitAndWritesItAsMetaInitTheSameForASeed) {
  TinyRun run("method_omla");
  auto base = model::Policy::load(run.base);
  auto options = [&](const std::string& out, uint64_t seed, int64_t iterations) {
    auto o = run.options("omla", out);
    o.tasks = {2};
    o.epochs = 1;
    o.run.seed = seed;
    o.meta.iterations = iterations;
    adapt(o);
    return o;
  };
  auto a = options("a", 0, 6), again = options("again", 0, 6), other_seed = options("seed1", 1, 6);
  auto no_meta = options("no_meta", 0, 0);
  auto meta_init = [](const AdaptOptions& o) { return RunLayout(o.out).meta_init_file(2); };
  ASSERT_TRUE(path_exists(meta_init(a)));
  EXPECT_FALSE(every_b_is_zero(base.load_adapter(meta_init(a)))) << "the meta phase trained the init";
  EXPECT_TRUE(every_b_is_zero(base.load_adapter(meta_init(no_meta)))) << "no meta iterations: the fresh adapter";
  EXPECT_EQ(bytes(meta_init(a)), bytes(meta_init(again)));
  EXPECT_NE(bytes(meta_init(a)), bytes(meta_init(other_seed)));
  EXPECT_TRUE(meta_lines(no_meta, 2).empty());
}

TEST(MethodOmla, TheMetaPhaseLogsEveryLogEveryIterationsAndLearnsTheInnerRatesWhenAsked) {
  TinyRun run("method_omla_log");
  for (bool learn : {false, true}) {
    auto o = run.options("omla", learn ? "learned" : "fixed");
    o.tasks = {2};
    o.epochs = 1;
    o.meta.learn_inner_lr = learn;
    adapt(o);
    auto lines = meta_lines(o, 2);
    ASSERT_EQ(lines.size(), 3u) << "6 iterations, a line every 2";
    for (size_t k = 0; k < lines.size(); ++k) {
      EXPECT_EQ(lines[k]["step"], int64_t(2 * (k + 1)));
      EXPECT_TRUE(std::isfinite(lines[k]["meta_loss"].get<double>()));
      EXPECT_TRUE(std::isfinite(lines[k]["inner_loss"].get<double>()));
    }
    const double last_rate = lines.back()["inner_lr"];
    if (learn) {
      EXPECT_GT(std::abs(last_rate - o.meta.inner_lr), 1e-6) << "the inner rates were learned";
    } else {
      EXPECT_NEAR(last_rate, o.meta.inner_lr, 1e-7) << "fixed inner rates (float32 tensors)";
    }
  }
}

}  // namespace omla::train
