// The policy: split == whole, masks, GMM, checkpoints, parameter counts, bad inputs.
#include "model/policy.h"

#include <gtest/gtest.h>
#include <torch/script.h>
#include <torch/torch.h>

#include <iostream>

#include "core/check.h"
#include "core/file_io.h"
#include "model/info.h"
#include "model_test_util.h"
#include "tests/expect_error.h"

namespace omla::model {
namespace {

using omla::test::expect_error;
using testing::random_batch;
using testing::random_tokens;
using testing::temp_path;
using testing::tiny_config;

// The per-frame part on each frame, then the sequence part on the cached tokens, equals the whole model
// on images, for actions (params, mode) and loss.
TEST(Policy, SplitOnCachedTokensEqualsWholeModel) {
  for (auto enc : {Encoder::A0, Encoder::A1}) {
    auto c = PolicyConfig::make("small", enc);
    Policy p(c, torch::kCPU, torch::kFloat32, 3);
    p.eval();
    const int64_t b = 3;
    auto x = random_batch(c, b, 4);
    auto pad = torch::ones({b, c.history}, torch::kBool);
    pad.index_put_({0, torch::indexing::Slice(0, 4)}, false);  // a window at an episode start
    torch::NoGradGuard ng;
    auto whole = p.forward(x.images, x.proprio, x.task, pad);
    auto whole_loss = p.loss(x.images, x.proprio, x.task, x.actions, pad);

    // cache frame by frame (as features/ would: one frame at a time, in any batch size)
    std::vector<torch::Tensor> cached;
    for (int64_t i = 0; i < b; ++i)
      for (int64_t t = 0; t < c.history; ++t) {
        std::vector<torch::Tensor> imgs;
        for (auto& im : x.images) imgs.push_back(im[i][t].unsqueeze(0));
        auto f = p.encode_frames(imgs, x.proprio[i][t].unsqueeze(0), x.task[i]);
        ASSERT_EQ(f.tokens.sizes(), (std::vector<int64_t>{1, c.frame_tokens(), c.embed}));
        ASSERT_EQ(f.visual.sizes(), (std::vector<int64_t>{1, c.visual_dim()}));
        cached.push_back(f.tokens[0]);
      }
    auto tokens = torch::stack(cached).view({b, c.history, c.frame_tokens(), c.embed});
    auto split = p.forward_tokens(tokens, x.task, pad);
    auto split_loss = bc_loss(split, x.actions, pad);
    EXPECT_TRUE(torch::allclose(whole.means, split.means, 1e-5, 1e-5)) << encoder_name(enc);
    EXPECT_TRUE(torch::allclose(whole.logits, split.logits, 1e-5, 1e-5)) << encoder_name(enc);
    EXPECT_TRUE(torch::allclose(gmm_mode(whole.last_step()), gmm_mode(split.last_step()), 1e-5, 1e-5));
    EXPECT_NEAR(whole_loss.item<double>(), split_loss.item<double>(), 1e-5 * std::abs(whole_loss.item<double>()));
  }
}

TEST(Policy, BlockCausalAndPadMask) {
  auto c = PolicyConfig::make("small");
  Policy p(c, torch::kCPU, torch::kFloat64, 5);
  p.eval();
  auto tokens = random_tokens(c, 2, 6, torch::kFloat64);
  auto task = torch::randn({c.text_dim}, torch::kFloat64);
  auto pad = torch::ones({2, c.history}, torch::kBool);
  pad.index_put_({torch::indexing::Slice(), torch::indexing::Slice(0, 3)}, false);
  auto out = p.forward_tokens(tokens, task, pad);
  // future steps do not change earlier outputs
  auto t2 = tokens.clone();
  t2.index_put_({torch::indexing::Slice(), torch::indexing::Slice(6)}, 5.0);
  auto o2 = p.forward_tokens(t2, task, pad);
  using torch::indexing::Slice;
  EXPECT_TRUE(torch::allclose(out.means.index({Slice(), Slice(0, 6)}), o2.means.index({Slice(), Slice(0, 6)})));
  EXPECT_FALSE(torch::allclose(out.means.index({Slice(), Slice(6)}), o2.means.index({Slice(), Slice(6)})));
  // padded steps do not change real steps' outputs
  auto t3 = tokens.clone();
  t3.index_put_({Slice(), Slice(0, 3)}, -7.0);
  auto o3 = p.forward_tokens(t3, task, pad);
  EXPECT_TRUE(torch::allclose(out.means.index({Slice(), Slice(3)}), o3.means.index({Slice(), Slice(3)})));
  EXPECT_TRUE(torch::isfinite(o3.means).all().item<bool>());
  // the loss ignores padded steps
  auto actions = torch::rand({2, c.history, c.action_dim}, torch::kFloat64) - 0.5;
  auto a2 = actions.clone();
  a2.index_put_({Slice(), Slice(0, 3)}, 0.9);
  EXPECT_DOUBLE_EQ(bc_loss(out, actions, pad).item<double>(), bc_loss(out, a2, pad).item<double>());
}

TEST(Gmm, LogProbSampleMode) {
  // one mode: the log-density of a diagonal Normal
  GmmParams g;
  g.means = torch::tensor({0.1, -0.2}, torch::kFloat64).view({1, 1, 1, 2});
  g.stds = torch::tensor({0.5, 2.0}, torch::kFloat64).view({1, 1, 1, 2});
  g.logits = torch::zeros({1, 1, 1}, torch::kFloat64);
  auto a = torch::tensor({0.3, 0.4}, torch::kFloat64).view({1, 1, 2});
  double want = 0;
  for (auto [x, m, s] : {std::tuple{0.3, 0.1, 0.5}, std::tuple{0.4, -0.2, 2.0}})
    want += -0.5 * std::pow((x - m) / s, 2) - std::log(s) - 0.5 * std::log(2 * M_PI);
  EXPECT_NEAR(gmm_log_prob(g, a).item<double>(), want, 1e-12);
  // two modes, one dominant: mode picks it, samples cluster around it
  GmmParams h;
  h.means = torch::tensor({-0.5, 0.5}, torch::kFloat64).view({1, 2, 1});
  h.stds = torch::full({1, 2, 1}, 0.01, torch::kFloat64);
  h.logits = torch::tensor({0.0, 5.0}, torch::kFloat64).view({1, 2});
  EXPECT_NEAR(gmm_mode(h).item<double>(), 0.5, 1e-12);
  Rng rng(1);
  int near = 0;
  for (int i = 0; i < 200; ++i) near += std::abs(gmm_sample(h, rng).item<double>() - 0.5) < 0.05;
  EXPECT_GT(near, 180);
  Rng r1(7), r2(7);
  EXPECT_TRUE(torch::equal(gmm_sample(h, r1), gmm_sample(h, r2)));
}

TEST(Policy, ControlStepShapes) {
  auto c = PolicyConfig::make("small", Encoder::A1);
  Policy p(c);
  p.eval();
  auto x = random_batch(c, 1, 7);
  torch::NoGradGuard ng;
  auto last = p.forward(x.images, x.proprio, x.task).last_step();
  EXPECT_EQ(last.means.sizes(), (std::vector<int64_t>{1, c.gmm_modes, c.action_dim}));
  Rng rng(3);
  auto a = gmm_sample(last, rng);
  EXPECT_EQ(a.sizes(), (std::vector<int64_t>{1, c.action_dim}));
  EXPECT_LE(gmm_mode(last).abs().max().item<double>(), 1.0);
  // float (N, 3, H, W) images in [0, 1] give the same as uint8 (N, H, W, 3)
  auto u8 = x.images[0][0];  // (C, H, W, 3)
  auto f = u8.permute({0, 3, 1, 2}).to(torch::kFloat32) / 255.0;
  auto opts = torch::TensorOptions().dtype(torch::kFloat32);
  EXPECT_TRUE(torch::allclose(prepare_images(u8, c.image_size, opts, "x"), prepare_images(f, c.image_size, opts, "x")));
}

TEST(Policy, AChunkingHeadPredictsTheNextActionsWithTheActionsSpecEach) {
  auto c = tiny_config();
  c.chunk = 3;
  Policy p(c, torch::kCPU, torch::kFloat32, 4);
  p.eval();
  ActionSpec spec = ActionSpec::uniform(c.action_dim);
  spec.kind[3] = ActionSpec::kFixed;
  spec.low[3] = spec.high[3] = 0.25f;
  p.set_action_spec(spec);
  EXPECT_EQ(p.action_spec().describe(), spec.describe());  // one action's spec, as given
  auto x = random_batch(c, 2, 5);
  auto g = p.forward(x.images, x.proprio, x.task);
  EXPECT_EQ(g.means.sizes(), (std::vector<int64_t>{2, c.history, c.gmm_modes, 3 * c.action_dim}));
  // every action of the chunk has dimension 3 fixed
  for (int j = 0; j < 3; ++j)
    EXPECT_TRUE(
        torch::allclose(g.means.select(-1, j * c.action_dim + 3), torch::full_like(g.means.select(-1, 0), 0.25)));
  auto actions = torch::rand({2, c.history, 3 * c.action_dim}) * 2 - 1;
  auto loss = bc_loss(g, actions);
  EXPECT_TRUE(std::isfinite(loss.item<double>()));
  expect_error([&] { bc_loss(g, actions.narrow(-1, 0, c.action_dim)); }, "actions", "actions must be (B=2, C=3, 21)");
  auto path = temp_path("chunk.safetensors");
  p.save(path);
  auto back = Policy::load(path);
  back.eval();
  EXPECT_EQ(back.config().chunk, 3);
  EXPECT_TRUE(torch::allclose(back.forward(x.images, x.proprio, x.task).means, g.means));
}

TEST(Policy, FixedActionDimensionsAreOutputAndNotLearned) {
  auto c = tiny_config();
  Policy p(c, torch::kCPU, torch::kFloat32, 4);
  auto x = random_batch(c, 3, 5);
  auto actions = torch::rand({3, c.history, c.action_dim}) * 2 - 1;
  actions.select(2, 3).fill_(0.25);
  ActionSpec spec = ActionSpec::uniform(c.action_dim);
  spec.kind[3] = ActionSpec::kFixed;
  spec.low[3] = spec.high[3] = 0.25f;
  p.set_action_spec(spec);
  EXPECT_EQ(p.fixed_action_dims(), (std::vector<int64_t>{3}));
  auto g = p.forward(x.images, x.proprio, x.task);
  EXPECT_TRUE(torch::allclose(g.means.select(-1, 3), torch::full_like(g.means.select(-1, 3), 0.25)));
  Rng rng(1);
  EXPECT_EQ(gmm_sample(g.last_step(), rng)[0][3].item<float>(), 0.25f);
  // the fixed dimension adds nothing to the likelihood
  auto unfixed = g;
  unfixed.fixed = torch::Tensor();
  auto other = actions.clone();
  other.select(2, 3).fill_(-0.5);
  EXPECT_TRUE(torch::allclose(gmm_log_prob(g, actions), gmm_log_prob(g, other)));
  EXPECT_FALSE(torch::allclose(gmm_log_prob(unfixed, actions), gmm_log_prob(unfixed, other)));
  // the fixed dimension gives no gradient to the head's mean and log-std rows of that dimension
  bc_loss(g, actions).backward();
  auto& head = *p.sequence()->head;
  for (int64_t k = 0; k < c.gmm_modes; ++k) {
    EXPECT_EQ(head.mean->weight.grad()[k * c.action_dim + 3].abs().max().item<double>(), 0.0);
    EXPECT_EQ(head.logstd->weight.grad()[k * c.action_dim + 3].abs().max().item<double>(), 0.0);
    EXPECT_GT(head.mean->weight.grad()[k * c.action_dim + 2].abs().max().item<double>(), 0.0);
  }
  // kept by the checkpoint (and part of its checksum)
  Policy free(c, torch::kCPU, torch::kFloat32, 4);
  EXPECT_NE(free.checksum(), p.checksum());
  auto path = temp_path("fixed.safetensors");
  p.save(path);
  EXPECT_EQ(Policy::load(path).fixed_action_dims(), (std::vector<int64_t>{3}));
  EXPECT_EQ(p.clone().fixed_action_dims(), (std::vector<int64_t>{3}));
  EXPECT_EQ(Policy::load(path).action_spec().describe(), spec.describe());
  ActionSpec wrong = spec;
  wrong.kind.pop_back();
  EXPECT_THROW(p.set_action_spec(wrong), Error);
  wrong = spec;
  wrong.low[0] = 2.f;
  EXPECT_THROW(p.set_action_spec(wrong), Error);
}

TEST(Policy, BinaryDimensionsAreBernoulliAndContinuousOnesScaledToTheirRange) {
  auto c = tiny_config();
  Policy p(c, torch::kCPU, torch::kFloat32, 6);
  ActionSpec spec = ActionSpec::uniform(c.action_dim);
  spec.kind[6] = ActionSpec::kBinary;
  spec.low[0] = -0.01f;  // a dimension a hundred times narrower than [-1, 1]
  spec.high[0] = 0.01f;
  p.set_action_spec(spec);
  auto x = random_batch(c, 4, 7);
  auto g = p.forward(x.images, x.proprio, x.task);
  // the narrow dimension's means and stds follow its range (the std floor is relative to it)
  EXPECT_LE(g.means.select(-1, 0).abs().max().item<double>(), 0.011 + 1e-6);
  EXPECT_LE(g.stds.select(-1, 0).max().item<double>(), 0.011 * 20);
  EXPECT_GE(g.stds.select(-1, 0).min().item<double>(), 0.011 * c.min_std - 1e-7);
  // the binary dimension's mode is one of its two values, its sample too
  auto mode = gmm_mode(g.last_step());
  Rng rng(3);
  auto sample = gmm_sample(g.last_step(), rng);
  for (int64_t b = 0; b < 4; ++b) {
    EXPECT_EQ(std::abs(mode[b][6].item<float>()), 1.f);
    EXPECT_EQ(std::abs(sample[b][6].item<float>()), 1.f);
  }
  // its likelihood is the Bernoulli of the sign: moving the target within one side changes nothing
  auto actions = torch::rand({4, c.history, c.action_dim}) * 2 - 1;
  actions.select(2, 6).fill_(1.0);
  actions.select(2, 0).mul_(0.01);  // inside the narrow range (else its term is ~-1e6 and float32 loses the rest)
  auto nearer = actions.clone();
  nearer.select(2, 6).fill_(0.3);
  auto other = actions.clone();
  other.select(2, 6).fill_(-1.0);
  EXPECT_TRUE(torch::allclose(gmm_log_prob(g, actions), gmm_log_prob(g, nearer)));
  auto l = g.binary_logits.select(-1, 6);
  EXPECT_TRUE(torch::allclose(gmm_log_prob(g, actions) - gmm_log_prob(g, other),
                              torch::log_sigmoid(l) - torch::log_sigmoid(-l), 1e-5, 1e-5));
  // the per-dimension split puts the Bernoulli term on dimension 6 only
  auto per_dim = gmm_log_prob_per_dim(g, actions);
  EXPECT_TRUE(torch::allclose(per_dim.select(-1, 6), torch::log_sigmoid(l), 1e-5, 1e-5));
  // training moves the log-odds towards the target, not the Gaussian rows of that dimension
  bc_loss(g, actions).backward();
  auto& head = *p.sequence()->head;
  EXPECT_GT(head.binary->weight.grad()[6].abs().max().item<double>(), 0.0);
  EXPECT_EQ(head.binary->weight.grad()[5].abs().max().item<double>(), 0.0);
  for (int64_t k = 0; k < c.gmm_modes; ++k)
    EXPECT_EQ(head.mean->weight.grad()[k * c.action_dim + 6].abs().max().item<double>(), 0.0);
}

TEST(Policy, CheckpointRoundTripCorruptAndMismatched) {
  auto c = PolicyConfig::make("small", Encoder::A1);
  Policy p(c, torch::kCPU, torch::kFloat32, 8);
  // give BatchNorm non-default statistics
  p.train();
  auto x = random_batch(c, 2, 9);
  {
    torch::NoGradGuard ng;
    p.forward(x.images, x.proprio, x.task);
  }
  p.eval();
  auto path = temp_path("base.safetensors");
  p.save(path);
  auto q = Policy::load(path);
  q.eval();
  EXPECT_EQ(q.checksum(), p.checksum());
  EXPECT_EQ(q.config().to_json(), c.to_json());
  torch::NoGradGuard ng;
  EXPECT_TRUE(torch::equal(p.forward(x.images, x.proprio, x.task).means, q.forward(x.images, x.proprio, x.task).means));
  // another seed: another checksum
  EXPECT_NE(Policy(c, torch::kCPU, torch::kFloat32, 9).checksum(), p.checksum());
  // a double copy has the same checksum (adapters stay valid)
  auto d = Policy::load(path, torch::kCPU, torch::kFloat64);
  EXPECT_EQ(d.checksum(), p.checksum());

  auto bytes = read_file(path);
  auto corrupt = bytes;
  corrupt[corrupt.size() / 2] ^= 0x01;
  write_file_atomic(temp_path("corrupt.safetensors"), corrupt.data(), corrupt.size());
  EXPECT_THROW(Policy::load(temp_path("corrupt.safetensors")), Error);
  auto cut = std::vector<uint8_t>(bytes.begin(), bytes.begin() + bytes.size() / 3);
  write_file_atomic(temp_path("cut.safetensors"), cut.data(), cut.size());
  EXPECT_THROW(Policy::load(temp_path("cut.safetensors")), Error);
  write_file_atomic(temp_path("junk.safetensors"), std::string("hello"));
  EXPECT_THROW(Policy::load(temp_path("junk.safetensors")), Error);
  EXPECT_THROW(Policy::load(temp_path("missing.safetensors")), Error);
  // an adapter file is not a policy checkpoint
  p.save_adapter(p.new_adapter(LoraOptions().rank(2)), temp_path("a.safetensors"));
  EXPECT_THROW(Policy::load(temp_path("a.safetensors")), Error);
  // describe (the CLI's) reads it back
  EXPECT_NE(describe_checkpoint(path).find(p.checksum()), std::string::npos);
}

TEST(Policy, PaperParameterCounts) {
  LoraOptions lora = LoraOptions().rank(32).alpha(32);
  for (auto enc : {Encoder::A0, Encoder::A1}) {
    auto c = PolicyConfig::make("paper", enc);
    auto n = count_policy_parameters(c, lora);
    auto with_head =
        count_policy_parameters(c, LoraOptions().rank(32).targets({"q", "v", "ff1", "ff2", "head.trunk.0"}));
    std::cout << "[ counts ] paper " << encoder_name(enc) << ": policy " << n.total
              << " (paper 16.5M), adapter rank 32 q,v,ff1,ff2 " << n.adapter << ", + head.trunk.0 " << with_head.adapter
              << " (paper 0.23M)\n";
    for (const auto& [part, k] : n.parts) std::cout << "[ counts ]   " << part << ": " << k << "\n";
    RecordProperty("params_" + encoder_name(enc), std::to_string(n.total));
    // the adapter of the paper: 4 layers x (q 14336 + v 14336 + ff1 10240 + ff2 10240) = 196608,
    // plus the head's first trunk linear (64 -> 1024: 34816) = 231424 = 0.23M
    EXPECT_EQ(n.adapter, 196608);
    EXPECT_EQ(with_head.adapter, 231424);
    // the architecture of reference.md gives fewer parameters than the paper's 16.5M (see docs/model.md)
    EXPECT_GT(n.total, 4'000'000);
    EXPECT_LT(n.total, 16'500'000);
  }
  auto small = count_policy_parameters(PolicyConfig::make("small"), LoraOptions().rank(8));
  EXPECT_LT(small.total, 300'000);
}

TEST(Policy, BadInputsThrowOmlaError) {
  auto c = PolicyConfig::make("small");
  Policy p(c);
  p.eval();
  auto x = random_batch(c, 2, 10);
  auto tokens = random_tokens(c, 2, 11, torch::kFloat32);
  EXPECT_THROW(p.forward_tokens(tokens.flatten(2), x.task), Error);                          // 3-d tokens
  EXPECT_THROW(p.forward_tokens(tokens.narrow(3, 0, 5), x.task), Error);                     // wrong D
  EXPECT_THROW(p.forward_tokens(tokens, torch::randn({2, 5})), Error);                       // wrong E
  EXPECT_THROW(p.forward_tokens(tokens, torch::randn({3, c.text_dim})), Error);              // wrong B
  EXPECT_THROW(p.forward_tokens(tokens, x.task, torch::ones({2, 4}, torch::kBool)), Error);  // wrong pad
  auto params = p.forward_tokens(tokens, x.task);
  EXPECT_THROW(bc_loss(params, torch::zeros({2, c.history, 6})), Error);
  EXPECT_THROW(bc_loss(params, torch::zeros({2, c.history})), Error);
  EXPECT_THROW(p.forward({x.images[0]}, x.proprio, x.task), Error);             // one camera
  EXPECT_THROW(p.forward(x.images, x.proprio.narrow(2, 0, 7), x.task), Error);  // proprio 7
  auto small_img = torch::zeros({2, c.history, 32, 32, 3}, torch::kUInt8);
  EXPECT_THROW(p.forward({small_img, small_img}, x.proprio, x.task), Error);  // 32x32 images
  EXPECT_THROW(p.encode_frames({x.images[0][0], x.images[1][0]}, x.proprio[0].narrow(0, 0, 4), x.task[0]), Error);
  auto a = p.new_adapter(LoraOptions().rank(2));
  std::vector<torch::Tensor> few(a.params().begin(), a.params().begin() + 2);
  EXPECT_THROW(p.forward_tokens(tokens, x.task, {}, a, few), Error);
  Policy other(PolicyConfig::make("small", Encoder::A1));
  auto wrong = std::make_shared<Adapter>(Policy(tiny_config()).new_adapter(LoraOptions().rank(2)));
  EXPECT_THROW(other.set_adapter(wrong), Error);  // shapes of another model
  EXPECT_THROW(parse_device("tpu"), Error);
  if (!torch::cuda::is_available()) {
    EXPECT_THROW(parse_device("cuda"), Error);
  }
}

TEST(Device, ModulesAndAdaptersFollowTheDevice) {
  // runs on CUDA where available; on the CPU it checks dtype handling the same way
  auto dev = torch::cuda::is_available() ? torch::Device(torch::kCUDA) : torch::Device(torch::kCPU);
  auto c = PolicyConfig::make("small");
  Policy p(c, dev, torch::kFloat32, 12);
  p.eval();
  Policy cpu(c, torch::kCPU, torch::kFloat32, 12);
  cpu.eval();
  EXPECT_EQ(p.checksum(), cpu.checksum());  // same seed, same weights on any device
  auto a = std::make_shared<Adapter>(p.new_adapter(LoraOptions().rank(4)));
  EXPECT_EQ(a->params()[0].device(), dev);
  p.set_adapter(a);
  auto x = random_batch(c, 2, 13);  // CPU inputs are moved to the device
  torch::NoGradGuard ng;
  auto out = p.forward(x.images, x.proprio, x.task);
  EXPECT_EQ(out.means.device(), dev);
  auto ref = cpu.forward(x.images, x.proprio, x.task);
  EXPECT_TRUE(torch::allclose(out.means.cpu(), ref.means, 1e-4, 1e-4));
}

}  // namespace
}  // namespace omla::model

namespace omla::model {

TEST(Policy, ProprioIsStandardisedWithTheDemosStatistics) {
  auto c = tiny_config();
  Policy p(c, torch::kCPU, torch::kFloat32, 9);
  p.eval();
  auto w = random_batch(c, 2, 3);
  struct {
    std::vector<torch::Tensor> images;
    torch::Tensor proprio, task;
  } x{{}, w.proprio.flatten(0, 1), w.task[0]};
  for (auto& im : w.images) x.images.push_back(im.flatten(0, 1));
  std::vector<float> mean(size_t(c.proprio_dim), 0.5f), sd(size_t(c.proprio_dim), 0.02f);
  sd[0] = 0.f;  // a constant input: floored, still finite
  auto plain = p.clone();
  plain.eval();
  p.set_proprio_stats(mean, sd);
  auto std_t = torch::tensor(sd).clamp_min(1e-3);
  auto standardised = (x.proprio - torch::tensor(mean)) / std_t;
  torch::NoGradGuard ng;
  auto a = p.encode_frames(x.images, x.proprio, x.task).tokens;
  auto b = plain.encode_frames(x.images, standardised, x.task).tokens;
  EXPECT_TRUE(torch::allclose(a, b, 1e-5, 1e-5));
  EXPECT_TRUE(torch::isfinite(a).all().item<bool>());
  auto path = temp_path("proprio.safetensors");
  p.save(path);
  auto q = Policy::load(path);
  q.eval();
  EXPECT_TRUE(torch::allclose(q.encode_frames(x.images, x.proprio, x.task).tokens, a, 1e-6, 1e-6));
  EXPECT_THROW(p.set_proprio_stats({1.f}, {1.f}), Error);
}

}  // namespace omla::model

namespace omla::model {

TEST(Policy, TaskEmbeddingsAreStandardisedWithThePretrainingTasks) {
  auto c = tiny_config();
  Policy p(c, torch::kCPU, torch::kFloat32, 4);
  p.eval();
  // three tasks sharing a large common part, as instructions that differ in one or two words do
  torch::manual_seed(1);
  auto common = torch::randn({c.text_dim}) * 5;
  auto tasks = common + torch::randn({3, c.text_dim});
  auto w = random_batch(c, 2, 3);
  auto plain = p.clone();
  plain.eval();
  p.set_task_stats(tasks);
  auto z = standardize_task(tasks, p.sequence()->task_mean, p.sequence()->task_scale);
  EXPECT_LT(z.mean(0).abs().max().item<double>(), 1e-5);          // the common part is gone
  EXPECT_NEAR(z.pow(2).mean().sqrt().item<double>(), 1.0, 1e-5);  // unit scale
  EXPECT_TRUE(torch::equal(p.frame()->task_mean, p.sequence()->task_mean));
  // the whole policy reads the task as the plain policy reads the standardised one, in both parts
  torch::NoGradGuard ng;
  auto a = p.forward(w.images, w.proprio, tasks[0]).means;
  auto b = plain.forward(w.images, w.proprio, z[0]).means;
  EXPECT_TRUE(torch::allclose(a, b, 1e-5, 1e-5));
  // kept in the checkpoint
  auto path = temp_path("task_stats.safetensors");
  p.save(path);
  auto q = Policy::load(path);
  q.eval();
  EXPECT_TRUE(torch::allclose(q.forward(w.images, w.proprio, tasks[0]).means, a, 1e-6, 1e-6));
  // one task (or identical ones) has nothing to standardise: the identity
  Policy one(c, torch::kCPU, torch::kFloat32, 4);
  one.set_task_stats(tasks.slice(0, 0, 1));
  EXPECT_TRUE(torch::equal(one.sequence()->task_mean, torch::zeros({c.text_dim})));
  EXPECT_EQ(one.sequence()->task_scale.item<float>(), 1.f);
  EXPECT_THROW(p.set_task_stats(torch::zeros({2, c.text_dim + 1})), Error);
}

TEST(Policy, TextFilmConditionsThePatchesAndStartsAsTheIdentity) {
  auto c = tiny_config();
  c.text_film = true;
  EXPECT_TRUE(PolicyConfig::from_json(c.to_json()).text_film);
  EXPECT_FALSE(PolicyConfig::from_json(tiny_config().to_json()).text_film);
  Policy p(c, torch::kCPU, torch::kFloat32, 5);
  p.train();
  auto& film = p.frame()->vilt->film;
  ASSERT_TRUE(film);
  EXPECT_EQ(film->weight.abs().sum().item<double>(), 0.0);
  auto w = random_batch(c, 2, 7);
  auto actions = torch::rand({2, c.history, c.action_dim}) * 2 - 1;
  p.loss(w.images, w.proprio, w.task, actions).backward();
  // learned: the task's gradient reaches the FiLM weights
  ASSERT_TRUE(film->weight.grad().defined());
  EXPECT_GT(film->weight.grad().abs().sum().item<double>(), 0.0);
}

// --no-resnet-film: the visual features are the same whatever the task (a new task's adapters re-select in
// the sequence part); the grasp-point head then takes the task beside them
TEST(Policy, TaskAgnosticResNetFeaturesIgnoreTheTaskAndItsGoalHeadDoesNot) {
  auto c = tiny_config(Encoder::A1);
  c.resnet_film = false;
  c.goal_head = true;
  Policy p(c, torch::kCPU, torch::kFloat32, 3);
  for (auto& item : p.state()) EXPECT_EQ(item.first.find("film"), std::string::npos) << item.first;
  p.eval();
  auto x = random_batch(c, 1, 11);
  std::vector<torch::Tensor> frames;
  for (auto& cam : x.images) frames.push_back(cam[0]);  // (C, H, W, 3)
  auto proprio = x.proprio[0];
  auto task_a = torch::randn({c.history, c.text_dim}), task_b = torch::randn({c.history, c.text_dim});
  torch::NoGradGuard ng;
  auto fa = p.encode_frames(frames, proprio, task_a), fb = p.encode_frames(frames, proprio, task_b);
  EXPECT_TRUE(torch::equal(fa.visual, fb.visual));
  auto ga = p.frame()->predict_goal(fa.visual, task_a), gb = p.frame()->predict_goal(fb.visual, task_b);
  EXPECT_EQ(ga.sizes(), (std::vector<int64_t>{c.history, 3}));
  EXPECT_GT((ga - gb).abs().max().item<double>(), 1e-6);
  // the FiLM'd encoder's features do depend on the task
  c.resnet_film = true;
  Policy film(c, torch::kCPU, torch::kFloat32, 3);
  film.eval();
  auto ha = film.encode_frames(frames, proprio, task_a), hb = film.encode_frames(frames, proprio, task_b);
  EXPECT_FALSE(torch::equal(ha.visual, hb.visual));
  // a config without the key (an older checkpoint) keeps FiLM
  auto j = c.to_json();
  j.erase("resnet_film");
  EXPECT_TRUE(PolicyConfig::from_json(j).resnet_film);
}

}  // namespace omla::model
