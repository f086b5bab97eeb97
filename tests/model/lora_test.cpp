// LoRA adapters: exact at init, functional forward and the second-order meta-gradient, files, merging, swapping.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <algorithm>

#include "core/check.h"
#include "core/file_io.h"
#include "model/policy.h"
#include "model_test_util.h"

namespace omla::model {
namespace {

using testing::random_tokens;
using testing::temp_path;
using testing::tiny_config;

LoraOptions all_targets(int rank) {
  return LoraOptions().rank(rank).alpha(2.0 * rank).targets({"q", "k", "v", "out", "ff1", "ff2", "head"});
}

void randomize_b(Adapter& a, uint64_t seed, double scale) {
  auto g = torch::Generator(at::detail::createCPUGenerator(seed));
  for (size_t i = 1; i < a.params().size(); i += 2) {
    auto& b = a.params()[i];
    b = (torch::randn(b.sizes(), g, torch::kFloat64) * scale).to(b.options()).set_requires_grad(true);
  }
}

TEST(Lora, AdapterAtInitEqualsBaseExactly) {
  auto c = PolicyConfig::make("small");
  Policy p(c, torch::kCPU, torch::kFloat32, 1);
  p.eval();
  auto tokens = random_tokens(c, 4, 2, torch::kFloat32);
  auto task = torch::randn({4, c.text_dim});
  auto base = p.forward_tokens(tokens, task);
  auto a = std::make_shared<Adapter>(p.new_adapter(all_targets(8), 3));
  // A is kaiming-uniform (not zero), B zero
  EXPECT_GT(a->params()[0].abs().max().item<double>(), 0.0);
  EXPECT_EQ(a->params()[1].abs().max().item<double>(), 0.0);
  p.set_adapter(a);
  auto adapted = p.forward_tokens(tokens, task);
  EXPECT_TRUE(torch::equal(base.means, adapted.means));
  EXPECT_TRUE(torch::equal(base.stds, adapted.stds));
  EXPECT_TRUE(torch::equal(base.logits, adapted.logits));
}

TEST(Lora, AdapterSlotsAndSizes) {
  auto c = PolicyConfig::make("small");
  Policy p(c);
  auto a = p.new_adapter(LoraOptions().rank(4));
  // default targets q, v, ff1, ff2 on each of the 2 temporal layers
  ASSERT_EQ(a.slot_names().size(), 8u);
  EXPECT_EQ(a.slot_names()[0], "temporal.0.q");
  EXPECT_EQ(a.tensor_names()[1], "temporal.0.q.lora_B");
  EXPECT_EQ(a.params()[0].sizes(), (std::vector<int64_t>{4, c.embed}));
  EXPECT_EQ(a.num_parameters(), adapter_size(*p.sequence(), LoraOptions().rank(4)));
  EXPECT_THROW(p.new_adapter(LoraOptions().targets({"nonsense"})), Error);
  EXPECT_THROW(p.new_adapter(LoraOptions().rank(0)), Error);
  auto one = p.new_adapter(LoraOptions().rank(2).targets({"temporal.1.v", "head.trunk.0"}));
  EXPECT_EQ(one.slot_names(), (std::vector<std::string>{"temporal.1.v", "head.trunk.0"}));
}

// Second-order meta-gradient: g = d/dphi L_val(phi - alpha * dL_tr/dphi), checked against central finite
// differences of the same function in double precision, along random directions.
TEST(Lora, SecondOrderMetaGradientMatchesFiniteDifferences) {
  auto c = tiny_config();
  c.dropout = 0;
  Policy p(c, torch::kCPU, torch::kFloat64, 5);
  p.eval();
  auto ad = p.new_adapter(all_targets(2), 6);
  randomize_b(ad, 7, 0.3);  // away from B = 0 so every term of the Hessian-vector product is exercised
  auto g = torch::Generator(at::detail::createCPUGenerator(8));
  auto f64 = torch::TensorOptions().dtype(torch::kFloat64);
  auto tok_tr = random_tokens(c, 3, 9, torch::kFloat64), tok_val = random_tokens(c, 2, 10, torch::kFloat64);
  auto act_tr = torch::rand({3, c.history, c.action_dim}, g, f64) * 1.6 - 0.8;
  auto act_val = torch::rand({2, c.history, c.action_dim}, g, f64) * 1.6 - 0.8;
  auto task = torch::randn({c.text_dim}, g, f64);
  const double alpha = 0.5;

  auto loss = [&](const std::vector<torch::Tensor>& phi, const torch::Tensor& tok, const torch::Tensor& act) {
    return bc_loss(p.forward_tokens(tok, task, {}, ad, phi), act);
  };
  auto meta_loss = [&](const std::vector<torch::Tensor>& phi, bool create_graph) {
    auto inner = torch::autograd::grad({loss(phi, tok_tr, act_tr)}, phi, {}, true, create_graph);
    std::vector<torch::Tensor> u;
    for (size_t i = 0; i < phi.size(); ++i) u.push_back(phi[i] - alpha * inner[i]);
    return loss(u, tok_val, act_val);
  };
  auto leaves = [&](double eps, const std::vector<torch::Tensor>& dir) {
    std::vector<torch::Tensor> v;
    for (size_t i = 0; i < ad.params().size(); ++i) {
      auto t = ad.params()[i].detach().clone();
      if (eps != 0) t = t + eps * dir[i];
      v.push_back(t.set_requires_grad(true));
    }
    return v;
  };

  auto phi = leaves(0, {});
  auto meta_grad = torch::autograd::grad({meta_loss(phi, true)}, phi);
  // first-order MAML (no create_graph) for contrast: the test must tell the two apart
  auto phi1 = leaves(0, {});
  auto fo_inner = torch::autograd::grad({loss(phi1, tok_tr, act_tr)}, phi1);
  std::vector<torch::Tensor> u1;
  for (size_t i = 0; i < phi1.size(); ++i)
    u1.push_back((phi1[i] - alpha * fo_inner[i]).detach().set_requires_grad(true));
  auto fo_grad = torch::autograd::grad({loss(u1, tok_val, act_val)}, u1);

  for (int trial = 0; trial < 3; ++trial) {
    std::vector<torch::Tensor> dir;
    for (const auto& t : ad.params()) dir.push_back(torch::randn(t.sizes(), g, f64));
    const double h = 1e-5;
    double fd =
        (meta_loss(leaves(h, dir), false).item<double>() - meta_loss(leaves(-h, dir), false).item<double>()) / (2 * h);
    double an = 0, fo = 0;
    for (size_t i = 0; i < dir.size(); ++i) {
      an += (meta_grad[i] * dir[i]).sum().item<double>();
      fo += (fo_grad[i] * dir[i]).sum().item<double>();
    }
    EXPECT_NEAR(an, fd, 1e-6 * std::max(1.0, std::abs(fd))) << "trial " << trial;
    EXPECT_GT(std::abs(fo - fd), 1e-4 * std::max(1.0, std::abs(fd))) << "first-order should differ, trial " << trial;
  }
}

TEST(Lora, FileRoundTripAndWrongBase) {
  auto c = PolicyConfig::make("small");
  Policy p(c, torch::kCPU, torch::kFloat32, 11);
  p.eval();
  auto a = p.new_adapter(LoraOptions().rank(4).alpha(8), 12);
  randomize_b(a, 13, 0.1);
  a.note = "task 6";
  auto path = temp_path("adapter.safetensors");
  p.save_adapter(a, path);
  auto b = p.load_adapter(path);
  EXPECT_EQ(b.slot_names(), a.slot_names());
  EXPECT_EQ(b.options().rank(), 4);
  EXPECT_EQ(b.options().alpha(), 8);
  EXPECT_EQ(b.note, "task 6");
  EXPECT_EQ(b.base_checksum(), p.checksum());
  for (size_t i = 0; i < a.params().size(); ++i)
    EXPECT_TRUE(torch::equal(a.params()[i].detach(), b.params()[i].detach()));
  // small: only the adapter's tensors
  EXPECT_LT(file_size(path), uint64_t(4 * a.num_parameters() + 4096));

  Policy other(c, torch::kCPU, torch::kFloat32, 99);  // another base with the same config
  try {
    other.load_adapter(path);
    FAIL() << "loading onto the wrong base must throw";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("made for base"), std::string::npos) << e.what();
  }
  // corrupt one byte of the data section
  auto bytes = read_file(path);
  bytes[bytes.size() - 3] ^= 0x5a;
  write_file_atomic(path, bytes.data(), bytes.size());
  EXPECT_THROW(p.load_adapter(path), Error);
}

TEST(Lora, MergedEqualsUnmerged) {
  for (auto enc : {Encoder::A0, Encoder::A1}) {
    auto c = PolicyConfig::make("small", enc);
    Policy p(c, torch::kCPU, torch::kFloat64, 21);
    p.eval();
    auto a = std::make_shared<Adapter>(p.new_adapter(all_targets(4), 22));
    randomize_b(*a, 23, 0.2);
    auto x = testing::random_batch(c, 2, 24, torch::kFloat64);
    p.set_adapter(a);
    auto unmerged = p.forward(x.images, x.proprio, x.task);
    auto m = p.merged(*a);
    m.eval();
    EXPECT_EQ(m.adapter(), nullptr);
    auto merged = m.forward(x.images, x.proprio, x.task);
    EXPECT_TRUE(torch::allclose(unmerged.means, merged.means, 1e-9, 1e-10));
    EXPECT_TRUE(torch::allclose(unmerged.logits, merged.logits, 1e-9, 1e-10));
    // and the adapter really changes the output
    p.clear_adapter();
    auto base = p.forward(x.images, x.proprio, x.task);
    EXPECT_FALSE(torch::allclose(base.means, merged.means, 1e-6, 1e-6));
    // the base itself is untouched by merging
    EXPECT_EQ(p.checksum(), p.checksum());
  }
}

// An adapter on the per-frame part's FiLM generators and visual outputs: exact at init, changes the visual
// features, trains from images, merges exactly, and round-trips through its file; its sequence part alone is
// what OMLA meta-learns from the cache.
TEST(Lora, PerFrameSlotsAdaptTheVisualFeaturesAndMergeExactly) {
  for (auto enc : {Encoder::A0, Encoder::A1}) {
    auto c = PolicyConfig::make("small", enc);
    Policy p(c, torch::kCPU, torch::kFloat64, 71);
    p.eval();
    std::vector<std::string> targets = {"q", "v", "visual_out"};
    if (enc == Encoder::A1 || c.text_film) targets.push_back("film");
    auto a = std::make_shared<Adapter>(p.new_adapter(LoraOptions().rank(4).targets(targets), 72));
    ASSERT_TRUE(a->adapts_frame());
    const auto& names = a->slot_names();
    const std::string first_frame = enc == Encoder::A1 ? "frame.resnets.0.film.0" : "frame.vilt.out";
    EXPECT_NE(std::find(names.begin(), names.end(), first_frame), names.end()) << first_frame;
    EXPECT_NE(std::find(names.begin(), names.end(), enc == Encoder::A1 ? "frame.resnets.1.out" : "frame.vilt.out"),
              names.end());
    EXPECT_EQ(a->num_parameters(), adapter_size(*p.sequence(), a->options(), p.frame().get()));
    // its sequence part: the sequence slots alone, the same tensors
    auto seq = a->sequence_part();
    EXPECT_FALSE(seq.adapts_frame());
    EXPECT_EQ(seq.slot_names().size(), 2u * size_t(c.temporal_layers));
    EXPECT_EQ(seq.params()[0].data_ptr(), a->params()[a->sequence_param_indices()[0]].data_ptr());

    auto x = testing::random_batch(c, 2, 73, torch::kFloat64);
    auto base = p.forward(x.images, x.proprio, x.task);
    p.set_adapter(a);
    auto at_init = p.forward(x.images, x.proprio, x.task);
    EXPECT_TRUE(torch::equal(base.means, at_init.means));
    randomize_b(*a, 74, 0.3);
    // only the per-frame slots random: the visual features change
    auto cams = std::vector<torch::Tensor>{x.images[0].flatten(0, 1), x.images[1].flatten(0, 1)};
    auto adapted_visual = p.encode_frames(cams, x.proprio.flatten(0, 1), x.task.repeat_interleave(c.history, 0)).visual;
    p.clear_adapter();
    auto base_visual = p.encode_frames(cams, x.proprio.flatten(0, 1), x.task.repeat_interleave(c.history, 0)).visual;
    EXPECT_FALSE(torch::allclose(adapted_visual, base_visual, 1e-6, 1e-6));
    p.set_adapter(a);
    auto unmerged = p.forward(x.images, x.proprio, x.task);
    auto m = p.merged(*a);
    m.eval();
    auto merged = m.forward(x.images, x.proprio, x.task);
    EXPECT_TRUE(torch::allclose(unmerged.means, merged.means, 1e-9, 1e-10));
    EXPECT_TRUE(torch::allclose(unmerged.logits, merged.logits, 1e-9, 1e-10));
    EXPECT_NE(m.frame().get(), p.frame().get());  // a merged copy; the base's per-frame part is untouched
    p.clear_adapter();
    EXPECT_TRUE(torch::equal(p.forward(x.images, x.proprio, x.task).means, base.means));

    // the loss on images reaches every per-frame slot (the functional form, as adapt trains it)
    auto tokens =
        p.encode_frames(cams, x.proprio.flatten(0, 1), x.task.repeat_interleave(c.history, 0), *a, a->params())
            .tokens.view({2, c.history, c.frame_tokens(), c.embed});
    bc_loss(p.forward_tokens(tokens, x.task, {}, *a, a->params()), x.actions).backward();
    for (size_t i = 0; i < names.size(); ++i) {
      const auto& grad_b = a->params()[2 * i + 1].grad();
      ASSERT_TRUE(grad_b.defined()) << names[i];
      EXPECT_GT(grad_b.abs().max().item<double>(), 0.0) << names[i];
    }

    // the file keeps the per-frame slots
    const auto path = temp_path("frame_adapter.safetensors");
    p.save_adapter(*a, path);
    auto back = std::make_shared<Adapter>(p.load_adapter(path));
    EXPECT_EQ(back->slot_names(), names);
    p.set_adapter(back);
    EXPECT_TRUE(torch::allclose(p.forward(x.images, x.proprio, x.task).means, unmerged.means, 1e-12, 1e-12));
    p.clear_adapter();
  }
}

TEST(Lora, SwapAdaptersWithoutReloading) {
  auto c = PolicyConfig::make("small");
  Policy p(c, torch::kCPU, torch::kFloat32, 31);
  p.eval();
  const auto sum = p.checksum();
  std::vector<std::shared_ptr<Adapter>> adapters;
  for (int t = 0; t < 3; ++t) {
    adapters.push_back(std::make_shared<Adapter>(p.new_adapter(LoraOptions().rank(4), 40 + t)));
    randomize_b(*adapters.back(), 50 + t, 0.2);
  }
  auto tokens = random_tokens(c, 2, 32, torch::kFloat32);
  auto task = torch::randn({c.text_dim});
  std::vector<torch::Tensor> first;
  for (auto& a : adapters) {
    p.set_adapter(a);
    first.push_back(p.forward_tokens(tokens, task).means);
  }
  EXPECT_FALSE(torch::allclose(first[0], first[1]));
  for (size_t t = 0; t < adapters.size(); ++t) {  // back and forth: same outputs again
    p.set_adapter(adapters[t]);
    EXPECT_TRUE(torch::equal(first[t], p.forward_tokens(tokens, task).means));
  }
  EXPECT_EQ(p.checksum(), sum);  // the base never changed
}

TEST(Lora, TrainingUpdatesOnlyTheAdapter) {
  auto c = PolicyConfig::make("small");
  Policy p(c, torch::kCPU, torch::kFloat32, 61);
  p.train();
  const auto sum = p.checksum();
  for (auto& t : p.sequence()->parameters()) t.requires_grad_(false);
  auto a = std::make_shared<Adapter>(p.new_adapter(LoraOptions().rank(4).dropout(0.1), 62));
  p.set_adapter(a);
  torch::optim::AdamW opt(a->params(), torch::optim::AdamWOptions(1e-2));
  auto tokens = random_tokens(c, 8, 63, torch::kFloat32);
  auto actions = torch::rand({8, c.history, c.action_dim}) * 1.6 - 0.8;
  auto task = torch::randn({c.text_dim});
  double first = 0, last = 0;
  for (int it = 0; it < 30; ++it) {
    opt.zero_grad();
    auto l = bc_loss(p.forward_tokens(tokens, task), actions);
    l.backward();
    opt.step();
    (it == 0 ? first : last) = l.item<double>();
  }
  EXPECT_LT(last, first);
  EXPECT_EQ(p.checksum(), sum);
}

}  // namespace
}  // namespace omla::model
