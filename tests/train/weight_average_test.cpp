// The weights' moving average pretraining evaluates and saves (--ema): its arithmetic, the swap in and out, and
// its place in a resume state.
#include "train/weight_average.h"

#include <gtest/gtest.h>

#include "tests/expect_error.h"
#include "train/loop.h"

namespace omla::train {

namespace {
model::NamedTensors model_like() {
  return {{"w", torch::tensor({1.0f, 2.0f})}, {"b", torch::tensor({-1.0f})}, {"count", torch::tensor({7L})}};
}
}  // namespace

TEST(WeightAverage, FollowsTheLiveWeightsWithAWarmedUpDecay) {
  auto live = model_like();
  WeightAverage avg(live, 0.5);
  ASSERT_TRUE(avg.enabled());
  torch::Tensor expect = live[0].second.clone();
  for (int64_t step = 0; step < 5; ++step) {
    live[0].second.add_(1.0);  // an optimizer step
    live[2].second.add_(1);    // an integer counter: not averaged
    avg.update(step);
    const double d = std::min(0.5, double(1 + step) / double(10 + step));
    expect = d * expect + (1 - d) * live[0].second;
  }
  const torch::Tensor last = live[0].second.clone();
  {
    AveragedWeights averaged(avg);
    EXPECT_TRUE(torch::allclose(live[0].second, expect));
    EXPECT_TRUE(torch::equal(live[1].second, torch::tensor({-1.0f})));  // unchanged stays unchanged
    EXPECT_EQ(live[2].second.item<int64_t>(), 12);
  }
  EXPECT_TRUE(torch::equal(live[0].second, last));  // the live weights back
  avg.commit();
  EXPECT_TRUE(torch::allclose(live[0].second, expect));
}

TEST(WeightAverage, DecayZeroLeavesTheLiveWeights) {
  auto live = model_like();
  WeightAverage avg(live, 0);
  EXPECT_FALSE(avg.enabled());
  live[0].second.add_(3.0);
  avg.update(0);
  avg.commit();
  { AveragedWeights averaged(avg); }
  EXPECT_TRUE(torch::equal(live[0].second, torch::tensor({4.0f, 5.0f})));
  model::NamedTensors saved;
  avg.save_to(saved);
  EXPECT_TRUE(saved.empty());
  omla::test::expect_error([&] { WeightAverage(live, 1.0); }, "--ema", "below 1");
  omla::test::expect_error([&] { WeightAverage(live, -0.1); }, "--ema", "below 1");
}

TEST(WeightAverage, ResumesFromTheStateItWasSavedTo) {
  auto live = model_like();
  WeightAverage avg(live, 0.9);
  for (int64_t step = 0; step < 20; ++step) {
    live[0].second.mul_(1.1);
    avg.update(step);
  }
  ResumeState state;
  avg.save_to(state.tensors);
  ASSERT_EQ(state.tensors.size(), 2u);  // the floating tensors
  EXPECT_EQ(state.tensors[0].first, "average.w");
  auto other = model_like();
  WeightAverage resumed(other, 0.9);
  resumed.restore(state, "state.pt");
  other[0].second.copy_(live[0].second);
  {
    AveragedWeights a(avg), b(resumed);
    EXPECT_TRUE(torch::equal(live[0].second, other[0].second));
  }
  // a state without the average, or of another model, is named
  omla::test::expect_error([&] { resumed.restore(ResumeState{}, "state.pt"); }, "state.pt", "average.w");
  ResumeState wrong;
  wrong.tensors = {{"average.w", torch::zeros({3})}, {"average.b", torch::zeros({1})}};
  omla::test::expect_error([&] { resumed.restore(wrong, "state.pt"); }, "state.pt", "another shape");
}

}  // namespace omla::train
