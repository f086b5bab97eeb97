// The sequence part (model/sequence.cpp): the block-causal mask, what each step's readout may see, and the
// behaviour-cloning loss over the real steps.
#include "model/sequence.h"

#include <gtest/gtest.h>

#include "model_test_util.h"
#include "tests/expect_error.h"

namespace omla::model {
namespace {

using omla::test::expect_error;
using testing::tiny_config;

// a tiny sequence part in eval mode and a generator of random inputs
class Sequence : public ::testing::Test {
 protected:
  void SetUp() override { seq->eval(); }
  PolicyConfig c = tiny_config();
  SequencePolicy seq{c};
  torch::Generator g = torch::Generator(at::detail::createCPUGenerator(3));
};

TEST_F(Sequence, TheMaskLetsATokenSeeItsOwnStepAndRealEarlierSteps) {
  // 3 steps of 2 tokens
  auto all = block_causal_mask(3, 2, {}, torch::kCPU);
  ASSERT_EQ(all.sizes(), (std::vector<int64_t>{1, 1, 6, 6}));
  for (int q = 0; q < 6; ++q)
    for (int k = 0; k < 6; ++k) EXPECT_EQ(all[0][0][q][k].item<bool>(), k / 2 <= q / 2) << q << " " << k;
  // step 0 padded: later steps do not see it, its own tokens still see each other (no empty attention row)
  auto pad = torch::tensor({false, true, true}).view({1, 3});
  auto masked = block_causal_mask(3, 2, pad, torch::kCPU);
  ASSERT_EQ(masked.sizes(), (std::vector<int64_t>{1, 1, 6, 6}));
  for (int q = 0; q < 6; ++q)
    for (int k = 0; k < 6; ++k) {
      const bool want = k / 2 <= q / 2 && (k / 2 != 0 || q / 2 == 0);
      EXPECT_EQ(masked[0][0][q][k].item<bool>(), want) << q << " " << k;
    }
}

TEST_F(Sequence, AStepsReadoutSeesNoLaterStepAndNoPaddedEarlierOne) {
  torch::NoGradGuard no_grad;
  auto tokens = torch::randn({1, c.history, c.frame_tokens(), c.embed}, g);
  auto task = torch::randn({c.text_dim}, g);
  auto base = seq->readout(tokens, task);
  ASSERT_EQ(base.sizes(), (std::vector<int64_t>{1, c.history, c.embed}));
  // a change of the last step changes only the last step's readout
  auto later = tokens.clone();
  later[0][c.history - 1] += torch::randn({c.frame_tokens(), c.embed}, g);  // not a constant: LayerNorm removes those
  auto r = seq->readout(later, task);
  EXPECT_TRUE(torch::allclose(r.narrow(1, 0, c.history - 1), base.narrow(1, 0, c.history - 1)));
  EXPECT_FALSE(torch::allclose(r.select(1, c.history - 1), base.select(1, c.history - 1)));
  // a padded first step: what it holds does not reach the real steps
  auto pad = torch::ones({1, c.history}, torch::kBool);
  pad[0][0] = false;
  auto padded = seq->readout(tokens, task, pad);
  auto changed = tokens.clone();
  changed[0][0] += 5.0 * torch::randn({c.frame_tokens(), c.embed}, g);
  auto r2 = seq->readout(changed, task, pad);
  EXPECT_TRUE(torch::allclose(r2.narrow(1, 1, c.history - 1), padded.narrow(1, 1, c.history - 1), 1e-5, 1e-6));
  // the task reaches every step
  EXPECT_FALSE(torch::allclose(seq->readout(tokens, task + torch::randn({c.text_dim}, g)), base));
  expect_error([&] { seq->readout(tokens.narrow(2, 0, 1), task); }, "tokens", "tokens must be (B, C,");
}

TEST_F(Sequence, WithoutItsTaskTokenNoTaskReachesTheReadout) {
  torch::NoGradGuard no_grad;
  auto blind = c;
  blind.task_token = false;
  blind.goal_head = true;  // the task must enter somewhere: goal_select's choice
  blind.object_head = 2;
  blind.goal_select = true;
  SequencePolicy without(blind);
  without->eval();
  auto tokens = torch::randn({2, c.history, c.frame_tokens(), c.embed}, g);
  auto task = torch::randn({2, c.text_dim}, g);
  auto base = without->readout(tokens, task);
  // any task, one seen in pretraining or a new one, gives the same readout: the token is the projection's bias
  EXPECT_TRUE(torch::allclose(without->readout(tokens, task + 3 * torch::randn({2, c.text_dim}, g)), base));
  EXPECT_TRUE(torch::allclose(without->readout(tokens, torch::zeros({c.text_dim})), base));
  // the bias is still learned: it is part of the token
  without->task_proj->bias.add_(torch::randn({c.embed}, g));  // not a constant: LayerNorm removes those
  EXPECT_FALSE(torch::allclose(without->readout(tokens, task), base));
  // the token goes only where the task has another way in
  auto none = blind;
  none.goal_select = false;
  expect_error([&] { none.validate(); }, "task_token", "without its task token");
  none.text_film = true;
  none.validate();
}

TEST_F(Sequence, TheLossIsTheMeanNegativeLogLikelihoodOfTheRealSteps) {
  torch::NoGradGuard no_grad;
  auto tokens = torch::randn({2, c.history, c.frame_tokens(), c.embed}, g);
  auto task = torch::randn({2, c.text_dim}, g);
  auto actions = torch::rand({2, c.history, c.action_dim}, g) * 1.6 - 0.8;
  auto p = seq->forward(tokens, task);
  auto logp = gmm_log_prob(p, actions);  // (2, C)
  EXPECT_NEAR(bc_loss(p, actions).item<double>(), -logp.mean().item<double>(), 1e-5);
  // padded steps count for nothing: their actions may be anything
  auto pad = torch::ones({2, c.history}, torch::kBool);
  pad[1][0] = false;
  auto other = actions.clone();
  other[1][0] += 0.5;
  const double real = -(logp.sum().item<double>() - logp[1][0].item<double>()) / double(2 * c.history - 1);
  EXPECT_NEAR(bc_loss(p, actions, pad).item<double>(), real, 1e-5);
  EXPECT_NEAR(bc_loss(p, other, pad).item<double>(), real, 1e-5);
  expect_error([&] { bc_loss(p, actions.narrow(1, 0, 1)); }, "actions", "actions must be (B=2");
}

}  // namespace
}  // namespace omla::model
