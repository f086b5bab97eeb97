// The control step shared by closed-loop evaluation and the server (eval/policy_step.cpp): its history and,
// for a chunking policy, the temporal ensemble of the pending chunks.
#include "eval/policy_step.h"

#include <gtest/gtest.h>

#include <cmath>

#include "core/check.h"
#include "model/policy.h"
#include "tests/expect_error.h"

namespace omla::eval {
namespace {

using omla::test::expect_error;

// a chunk of `k` actions of 2 dimensions whose row i is (base + i, -(base + i))
torch::Tensor ramp_chunk(int k, double base) {
  auto c = torch::empty({k, 2}, torch::kFloat64);
  for (int i = 0; i < k; ++i) {
    c[i][0] = base + i;
    c[i][1] = -(base + i);
  }
  return c;
}

TEST(PolicyStep, TemporalEnsembleWeighsEachPendingChunksPredictionForNow) {
  // chunks made 2, 1 and 0 steps ago: their predictions for now are their rows 2, 1 and 0
  std::deque<torch::Tensor> chunks = {ramp_chunk(3, 0), ramp_chunk(3, 10), ramp_chunk(3, 20)};
  // rows: 0 + 2 = 2, 10 + 1 = 11, 20 + 0 = 20
  auto mean = temporal_ensemble(chunks, 0.0);
  EXPECT_NEAR(mean[0].item<double>(), (2 + 11 + 20) / 3.0, 1e-12);
  EXPECT_NEAR(mean[1].item<double>(), -(2 + 11 + 20) / 3.0, 1e-12);
  // ACT's weights exp(-m j), j = 0 the oldest
  const double m = 0.5, w0 = 1, w1 = std::exp(-m), w2 = std::exp(-2 * m);
  EXPECT_NEAR(temporal_ensemble(chunks, m)[0].item<double>(), (2 * w0 + 11 * w1 + 20 * w2) / (w0 + w1 + w2), 1e-12);
  // a large decay keeps the oldest prediction; one chunk gives its first row
  EXPECT_NEAR(temporal_ensemble(chunks, 50.0)[0].item<double>(), 2.0, 1e-9);
  EXPECT_NEAR(temporal_ensemble({ramp_chunk(3, 7)}, 0.01)[0].item<double>(), 7.0, 1e-12);
  // a binary dimension is snapped to its nearer value: -(2 + 11 + 20) / 3 < 0 -> the low value
  auto snapped = temporal_ensemble(chunks, 0.0, {1}, {0.f, -1.f}, {0.f, 1.f});
  EXPECT_EQ(snapped[1].item<double>(), -1.0);
  EXPECT_NEAR(snapped[0].item<double>(), 11.0, 1e-12);
  expect_error([] { temporal_ensemble({}, 0.0); }, "chunk", "no chunk");
  expect_error([] { temporal_ensemble({ramp_chunk(1, 0), ramp_chunk(1, 1)}, 0.0); }, "chunk", "2 pending chunks of 1");
}

model::PolicyConfig tiny_chunk_config(int chunk) {
  auto c = model::PolicyConfig::make("small", model::Encoder::A1);
  c.image_size = 16;
  c.text_dim = 8;
  c.embed = 8;
  c.history = 2;
  c.temporal_layers = 1;
  c.temporal_heads = 2;
  c.temporal_head_dim = 4;
  c.temporal_mlp = 16;
  c.proprio_hidden = 8;
  c.resnet_width = 4;
  c.head_hidden = 16;
  c.gmm_modes = 2;
  c.chunk = chunk;
  c.chunk_decay = 0.0;
  return c;
}

StepInputs random_inputs(const model::PolicyConfig& c, uint64_t seed) {
  auto g = torch::Generator(at::detail::createCPUGenerator(seed));
  StepInputs in;
  for (int i = 0; i < c.cameras; ++i)
    in.cameras.push_back(torch::randint(0, 256, {1, c.image_size, c.image_size, 3}, g, torch::kUInt8));
  in.proprio = torch::randn({1, c.proprio_dim}, g);
  return in;
}

TEST(PolicyStep, AChunkingPolicyActsTheEnsembleOfItsPendingChunks) {
  const int k = 3;
  auto c = tiny_chunk_config(k);
  model::Policy policy(c, torch::kCPU, torch::kFloat32, 5);
  policy.eval();
  torch::NoGradGuard no_grad;
  auto task = torch::randn({c.text_dim});
  std::vector<StepInputs> inputs;
  for (int t = 0; t < 5; ++t) inputs.push_back(random_inputs(c, 10 + t));
  // each step's chunk (the mode), computed the way the step computes it
  std::deque<torch::Tensor> history;
  std::vector<torch::Tensor> chunks;
  for (auto& in : inputs) {
    history.push_back(policy.encode_frames(in.cameras, in.proprio, task).tokens[0]);
    if (int(history.size()) > c.history) history.pop_front();
    auto tokens = torch::stack(std::vector<torch::Tensor>(history.begin(), history.end())).unsqueeze(0);
    chunks.push_back(model::gmm_mode(policy.forward_tokens(tokens, task).last_step())[0].view({k, c.action_dim}));
  }
  PolicyStep step;
  for (int t = 0; t < 5; ++t) {
    auto a = step.act(policy, inputs[size_t(t)], task, nullptr);
    ASSERT_EQ(a.sizes(), (std::vector<int64_t>{c.action_dim}));
    // the mean (decay 0) of the predictions for step t of the chunks made at t - k + 1 .. t
    auto want = torch::zeros({c.action_dim});
    int n = 0;
    for (int s = std::max(0, t - k + 1); s <= t; ++s, ++n) want += chunks[size_t(s)][t - s];
    EXPECT_TRUE(torch::allclose(a, want / n, 1e-5, 1e-6)) << "step " << t;
  }
  // a new episode forgets the pending chunks: its first action is its own chunk's first row
  step.reset();
  auto first = step.act(policy, inputs[0], task, nullptr);
  EXPECT_TRUE(torch::allclose(first, chunks[0][0], 1e-5, 1e-6));
}

TEST(PolicyStep, WithoutChunkingTheActionIsTheLastStepsMode) {
  auto c = tiny_chunk_config(1);
  model::Policy policy(c, torch::kCPU, torch::kFloat32, 6);
  policy.eval();
  torch::NoGradGuard no_grad;
  auto task = torch::randn({c.text_dim});
  auto in = random_inputs(c, 3);
  auto tokens = policy.encode_frames(in.cameras, in.proprio, task).tokens.unsqueeze(0);  // (1, 1, T, D)
  auto want = model::gmm_mode(policy.forward_tokens(tokens, task).last_step())[0];
  PolicyStep step;
  EXPECT_TRUE(torch::allclose(step.act(policy, in, task, nullptr), want));
  EXPECT_EQ(step.steps(), 1);
}

TEST(PolicyStep, EpisodesActingTogetherGetTheirOwnActions) {
  const int k = 3;
  auto c = tiny_chunk_config(k);
  model::Policy policy(c, torch::kCPU, torch::kFloat32, 7);
  policy.eval();
  torch::NoGradGuard no_grad;
  const int n = 3;
  std::vector<torch::Tensor> tasks;
  for (int i = 0; i < n; ++i) tasks.push_back(torch::randn({c.text_dim}));
  for (bool sample : {false, true}) {
    std::vector<PolicyStep> alone(n), together(n);
    std::vector<Rng> alone_rngs, together_rngs;
    for (int i = 0; i < n; ++i) {
      alone_rngs.emplace_back(5, uint64_t(i));
      together_rngs.emplace_back(5, uint64_t(i));
    }
    for (int t = 0; t < 4; ++t) {
      std::vector<StepInputs> inputs;
      std::vector<PolicyStep*> steps;
      std::vector<Rng*> rngs;
      for (int i = 0; i < n; ++i) {
        inputs.push_back(random_inputs(c, uint64_t(100 * t + i)));
        steps.push_back(&together[size_t(i)]);
        rngs.push_back(sample ? &together_rngs[size_t(i)] : nullptr);
      }
      auto actions = act_together(policy, steps, inputs, tasks, rngs);
      ASSERT_EQ(actions.size(), size_t(n));
      for (int i = 0; i < n; ++i) {
        auto want = alone[size_t(i)].act(policy, inputs[size_t(i)], tasks[size_t(i)],
                                         sample ? &alone_rngs[size_t(i)] : nullptr);
        // the same action as the episode's own step, up to the batch's float rounding
        EXPECT_TRUE(torch::allclose(actions[size_t(i)], want, 1e-4, 1e-5))
            << "episode " << i << " step " << t << (sample ? " sampling" : " mode");
      }
    }
    // episodes differ: their inputs and tasks do
    EXPECT_FALSE(torch::allclose(together[0].act(policy, random_inputs(c, 1), tasks[0], nullptr),
                                 together[1].act(policy, random_inputs(c, 2), tasks[1], nullptr)));
  }
  // one episode alone is exactly its own step
  PolicyStep a, b;
  auto in = random_inputs(c, 9);
  EXPECT_TRUE(
      torch::equal(act_together(policy, {&a}, {in}, {tasks[0]}, {nullptr})[0], b.act(policy, in, tasks[0], nullptr)));
  // episodes stepped together started together
  PolicyStep fresh;
  expect_error(
      [&] {
        act_together(policy, {&a, &fresh}, {in, in}, {tasks[0], tasks[1]}, {nullptr, nullptr});
      },
      "policy step", "equally long histories");
  expect_error(
      [&] {
        act_together(policy, {&a}, {in, in}, {tasks[0]}, {nullptr});
      },
      "policy step", "one input, task and sampler per episode");
}

}  // namespace
}  // namespace omla::eval
