// The one training loop (its schedule, log lines, hooks, divergence check), the named random streams and the
// metrics log every loop writes: whole JSON lines only, also after a kill (issue 15, defect 8).
#include "train/loop.h"

#include <gtest/gtest.h>

#include <sstream>

#include "core/file_io.h"
#include "core/progress.h"
#include "core/random.h"
#include "tests/expect_error.h"
#include "tests/formats/test_util.h"

namespace omla::train {

// the named streams seed exactly what the numbered ids did: the same seed still gives the same run
TEST(StreamId, NamedStreamsKeepTheIdsRunsWereSeededWith) {
  auto numbered = [](std::initializer_list<uint64_t> parts) {  // stream_id before the streams had names
    uint64_t h = 0x1234567;
    for (auto p : parts) h = mix64(h ^ mix64(p));
    return h;
  };
  EXPECT_EQ(stream_id(Stream::kPretrainTorch, {1}), numbered({1, 1}));
  EXPECT_EQ(stream_id(Stream::kPretrainAugment, {12, 1}), numbered({2, 12, 1}));
  EXPECT_EQ(stream_id(Stream::kSequenceOrder), numbered({3}));
  EXPECT_EQ(stream_id(Stream::kSequenceTorch), numbered({4}));
  EXPECT_EQ(stream_id(Stream::kReplayDraw, {5, 9}), numbered({3, 5, 9}));
  EXPECT_EQ(stream_id(Stream::kMetaDraw, {5, 9}), numbered({4, 5, 9}));
  EXPECT_EQ(stream_id(Stream::kMetaTorch, {5, 0}), numbered({5, 5, 0}));
  EXPECT_EQ(stream_id(Stream::kFinetuneTorch, {5, 0}), numbered({6, 5, 0}));
  EXPECT_EQ(stream_id(Stream::kFinetuneAugment, {5, 9, 0}), numbered({7, 5, 9, 0}));
  // within one run the streams are apart
  EXPECT_NE(stream_id(Stream::kMetaDraw, {5, 9}), stream_id(Stream::kReplayDraw, {5, 9}));
  EXPECT_NE(stream_id(Stream::kMetaTorch, {5, 0}), stream_id(Stream::kFinetuneTorch, {5, 0}));
}

TEST(MetricsLog, EveryLineIsWholeJsonAlsoAfterAKill) {
  formats::testing::ScratchDir dir("metrics_log");
  const std::string path = dir.path("metrics.jsonl");
  int64_t kept = 0;
  {
    MetricsLog log(path, true, 0);
    log.write({{"step", 1}, {"loss", 0.5}});
    log.write({{"step", 2}, {"loss", 0.25}});
    kept = log.bytes();
  }
  // a run killed while writing its third line, and a resume state that counts past it
  write_file_atomic(path, read_text_file(path) + "{\"step\": 3, \"lo");
  {
    MetricsLog log(path, true, kept + 5);
    log.write({{"step", 3}, {"loss", 0.125}});
  }
  std::istringstream in(read_text_file(path));
  int lines = 0;
  for (std::string line; std::getline(in, line); ++lines) {
    ASSERT_FALSE(line.empty()) << "an empty line at " << lines;
    auto j = nlohmann::json::parse(line);  // throws on a partial line
    EXPECT_EQ(j["step"], lines + 1);
  }
  EXPECT_EQ(lines, 3);
  EXPECT_EQ(read_text_file(path).back(), '\n');
}

namespace {

// a one-parameter regression toward 3 under run_loop: the phase's lines and the steps its hooks saw
struct TinyPhase {
  torch::Tensor w = torch::zeros({1}, torch::requires_grad());
  torch::optim::AdamW opt{std::vector<torch::Tensor>{w}, torch::optim::AdamWOptions(0.1).weight_decay(0)};
  std::vector<int64_t> losses_at, after_at;
  std::vector<nlohmann::json> lines;

  LoopSpec spec(int64_t start, int64_t total) const {
    OptimOptions optim;
    optim.lr = 0.1;
    optim.lr_min = 0.01;
    RunOptions run;
    run.log_every = 3;
    return LoopSpec::of(optim, run, "tiny", "tiny step", start, total);
  }
  LoopHooks hooks(int64_t nan_at = -1) {
    LoopHooks h;
    h.loss = [this, nan_at](int64_t step) {
      losses_at.push_back(step);
      auto loss = (w - 3).pow(2).sum();
      if (step == nan_at) loss = loss * std::nan("");
      return StepLoss{loss, 4};
    };
    h.log = [this](int64_t step, double, nlohmann::json& line) { line["step"] = step + 1; };
    h.after = [this](int64_t step, const StepResult&) {
      after_at.push_back(step);
      return true;
    };
    return h;
  }
  bool run(const LoopSpec& s, const LoopHooks& h, const std::string& metrics_path) {
    MetricsLog log(metrics_path, true, 0);
    Progress progress("tiny", s.total - s.start);
    bool done = run_loop(s, opt, {w}, log, progress, h);
    std::istringstream in(read_text_file(metrics_path));
    for (std::string line; std::getline(in, line);) lines.push_back(nlohmann::json::parse(line));
    return done;
  }
};

}  // namespace

TEST(Loop, RunsItsStepsUnderTheScheduleAndLogsEveryLogEveryStepsAndTheLast) {
  formats::testing::ScratchDir dir("loop_run");
  Progress::set_quiet(true);
  TinyPhase p;
  ASSERT_TRUE(p.run(p.spec(0, 7), p.hooks(), dir.path("metrics.jsonl")));
  EXPECT_EQ(p.losses_at, (std::vector<int64_t>{0, 1, 2, 3, 4, 5, 6}));
  EXPECT_EQ(p.after_at, p.losses_at);
  ASSERT_EQ(p.lines.size(), 3u);  // after steps 3, 6 and the last, 7
  const int64_t logged[] = {3, 6, 7};
  double last_loss = 1e9;
  for (size_t i = 0; i < 3; ++i) {
    const auto& l = p.lines[i];
    EXPECT_EQ(l["step"], logged[i]);
    EXPECT_EQ(l["phase"], "tiny");
    // the rate of the step just taken, cosine from 0.1 at step 0 to 0.01 at step 6
    EXPECT_NEAR(l["lr"].get<double>(), cosine_lr(0.1, 0.01, logged[i] - 1, 7), 1e-12);
    EXPECT_LT(l["loss"].get<double>(), last_loss);  // the optimizer stepped toward 3
    EXPECT_GT(l["grad_norm"].get<double>(), 0);
    EXPECT_TRUE(l.contains("samples_per_s"));
    last_loss = l["loss"].get<double>();
  }
  EXPECT_NEAR(p.lines[2]["lr"].get<double>(), 0.01, 1e-12);
  EXPECT_GT(p.w.item<double>(), 0.3);
}

TEST(Loop, AResumedPhaseRunsOnlyItsRemainingStepsAtTheirRates) {
  formats::testing::ScratchDir dir("loop_resume");
  Progress::set_quiet(true);
  TinyPhase p;
  ASSERT_TRUE(p.run(p.spec(4, 7), p.hooks(), dir.path("metrics.jsonl")));
  EXPECT_EQ(p.losses_at, (std::vector<int64_t>{4, 5, 6}));
  ASSERT_EQ(p.lines.size(), 2u);  // after step 6 (6 % 3) and the last
  EXPECT_EQ(p.lines[0]["step"], 6);
  EXPECT_NEAR(p.lines[0]["lr"].get<double>(), cosine_lr(0.1, 0.01, 5, 7), 1e-12);
}

TEST(Loop, AHookStopsThePhaseBeforeAStepOrAfterOne) {
  formats::testing::ScratchDir dir("loop_stop");
  Progress::set_quiet(true);
  TinyPhase before;
  LoopHooks h = before.hooks();
  h.before = [](int64_t step) { return step < 2; };
  EXPECT_FALSE(before.run(before.spec(0, 7), h, dir.path("a.jsonl")));
  EXPECT_EQ(before.losses_at, (std::vector<int64_t>{0, 1}));
  TinyPhase after;
  LoopHooks g = after.hooks();
  g.after = [&after](int64_t step, const StepResult&) {
    after.after_at.push_back(step);
    return step < 4;
  };
  EXPECT_FALSE(after.run(after.spec(0, 7), g, dir.path("b.jsonl")));
  EXPECT_EQ(after.after_at, (std::vector<int64_t>{0, 1, 2, 3, 4}));
}

TEST(Loop, ADivergedStepStopsTheRunNamingThePhaseAndStep) {
  formats::testing::ScratchDir dir("loop_nan");
  Progress::set_quiet(true);
  TinyPhase p;
  const double w_before = 0;
  test::expect_error([&] { p.run(p.spec(0, 7), p.hooks(/*nan_at*/ 2), dir.path("metrics.jsonl")); },
                     {"tiny step 2", "the loss is nan"});
  EXPECT_EQ(p.losses_at.size(), 3u);
  EXPECT_NE(p.w.item<double>(), w_before);  // steps 0 and 1 were taken, the diverged one not
}

}  // namespace omla::train
