#include "train/meta.h"

#include <gtest/gtest.h>

#include "index/anchor_table.h"
#include "tests/train/train_test_util.h"

namespace omla::train {

using namespace testing;

namespace {

// The meta loss as a plain function of phi (double precision, eval mode): used for finite differences.
double meta_loss_at(model::Policy& p, const model::Adapter& a, const std::vector<torch::Tensor>& phi,
                    const std::vector<torch::Tensor>& lrs, const std::vector<MetaTask>& tasks, const MetaOptions& o) {
  std::vector<torch::Tensor> leaf;
  for (auto& t : phi) leaf.push_back(t.detach().clone().set_requires_grad(true));
  std::vector<torch::Tensor> fixed;
  for (auto& l : lrs) fixed.push_back(l.detach());
  return meta_gradient(p, a, leaf, fixed, tasks, o, 1.0 / double(tasks.size())).meta_loss;
}

Batch random_batch(int64_t B, const model::PolicyConfig& c, uint64_t seed) {
  torch::manual_seed(seed);
  Batch b;
  auto o = torch::TensorOptions().dtype(torch::kFloat64);
  b.tokens = torch::randn({B, c.history, c.frame_tokens(), c.embed}, o);
  b.task = torch::randn({B, c.text_dim}, o);
  b.actions = torch::rand({B, c.history, c.action_dim}, o) * 1.6 - 0.8;
  b.pad = torch::ones({B, c.history}, torch::kBool);
  b.pad.index_put_({0, torch::indexing::Slice(c.history - 1, torch::indexing::None)}, false);
  return b;
}

}  // namespace

TEST(Meta, SecondOrderGradientMatchesFiniteDifferences) {
  auto c = model::PolicyConfig::make("small");
  c.history = 3;
  c.temporal_layers = 1;
  c.head_hidden = 16;
  c.text_dim = 8;
  model::Policy p(c, torch::kCPU, torch::kFloat64, 3);
  p.eval();
  for (auto& t : p.sequence()->parameters()) t.set_requires_grad(false);
  auto a = p.new_adapter(model::LoraOptions().rank(2).alpha(2), 1);
  {
    torch::NoGradGuard g;
    torch::manual_seed(5);
    for (auto& t : a.params()) t.copy_(torch::randn_like(t) * 0.3);  // a generic point (B != 0)
  }
  std::vector<MetaTask> tasks = {{random_batch(3, c, 1), random_batch(1, c, 2)},
                                 {random_batch(2, c, 3), random_batch(1, c, 4)}};
  MetaOptions o;
  o.inner_lr = 0.5;
  std::vector<torch::Tensor> lrs;
  for (size_t i = 0; i < a.params().size(); ++i)
    lrs.push_back(torch::full({}, 0.5 + 0.1 * double(i), torch::kFloat64).set_requires_grad(true));
  auto mg = meta_gradient(p, a, a.params(), lrs, tasks, o, 0.5);
  o.first_order = true;
  auto fo = meta_gradient(p, a, a.params(), lrs, tasks, o, 0.5);
  o.first_order = false;
  EXPECT_NEAR(mg.meta_loss, fo.meta_loss, 1e-12);  // same forward
  // directional derivative along a random direction v: (f(phi + e v) - f(phi - e v)) / 2e
  torch::manual_seed(9);
  std::vector<torch::Tensor> v, plus, minus;
  double analytic = 0, first_order = 0;
  const double eps = 1e-5;
  for (size_t i = 0; i < a.params().size(); ++i) {
    v.push_back(torch::randn_like(a.params()[i]));
    plus.push_back(a.params()[i].detach() + eps * v[i]);
    minus.push_back(a.params()[i].detach() - eps * v[i]);
    analytic += (mg.d_params[i] * v[i]).sum().item<double>();
    first_order += (fo.d_params[i] * v[i]).sum().item<double>();
  }
  double fd = (meta_loss_at(p, a, plus, lrs, tasks, o) - meta_loss_at(p, a, minus, lrs, tasks, o)) / (2 * eps);
  EXPECT_NEAR(analytic, fd, 1e-6 * std::max(1.0, std::abs(fd))) << "second order " << analytic << " vs fd " << fd;
  EXPECT_GT(std::abs(first_order - fd), 1e-4 * std::max(1.0, std::abs(fd)))
      << "first order should differ: " << first_order;
  // the inner learning rates: d/d alpha_0 by finite differences
  ASSERT_EQ(mg.d_lrs.size(), lrs.size());
  auto lp = lrs, lm = lrs;
  lp[0] = lrs[0].detach() + eps;
  lm[0] = lrs[0].detach() - eps;
  double fd_lr =
      (meta_loss_at(p, a, a.params(), lp, tasks, o) - meta_loss_at(p, a, a.params(), lm, tasks, o)) / (2 * eps);
  EXPECT_NEAR(mg.d_lrs[0].item<double>(), fd_lr, 1e-6 * std::max(1.0, std::abs(fd_lr)));
  // parallel tasks give the same numbers bit for bit
  auto par = meta_gradient(p, a, a.params(), lrs, tasks, o, 0.5, 2);
  for (size_t i = 0; i < mg.d_params.size(); ++i) EXPECT_TRUE(torch::equal(par.d_params[i], mg.d_params[i]));
  // two inner steps also match finite differences
  o.inner_steps = 2;
  auto two = meta_gradient(p, a, a.params(), lrs, tasks, o, 0.5);
  double an2 = 0;
  for (size_t i = 0; i < v.size(); ++i) an2 += (two.d_params[i] * v[i]).sum().item<double>();
  double fd2 = (meta_loss_at(p, a, plus, lrs, tasks, o) - meta_loss_at(p, a, minus, lrs, tasks, o)) / (2 * eps);
  EXPECT_NEAR(an2, fd2, 1e-6 * std::max(1.0, std::abs(fd2)));
}

TEST(Meta, BatchedTasksEqualThePerTaskLoop) {
  // the default preset's shapes, tasks with different numbers of meta-train windows (the short ones get padded)
  for (auto dtype : {torch::kFloat64, torch::kFloat32}) {
    auto c = model::PolicyConfig::make("small");
    model::Policy p(c, torch::kCPU, dtype, 3);
    p.eval();
    for (auto& t : p.sequence()->parameters()) t.set_requires_grad(false);
    auto a = p.new_adapter(model::LoraOptions().rank(4).alpha(8), 1);
    {
      torch::NoGradGuard g;
      torch::manual_seed(5);
      for (auto& t : a.params()) t.copy_(torch::randn_like(t) * 0.3);
    }
    std::vector<MetaTask> tasks;
    for (int k = 0; k < 4; ++k) {
      auto tr = random_batch(5 - k % 2, c, uint64_t(10 + k)), va = random_batch(1, c, uint64_t(20 + k));
      for (auto* b : {&tr, &va})
        b->tokens = b->tokens.to(dtype), b->task = b->task.to(dtype), b->actions = b->actions.to(dtype);
      tasks.push_back({tr, va});
    }
    std::vector<torch::Tensor> lrs;
    for (size_t i = 0; i < a.params().size(); ++i)
      lrs.push_back(torch::full({}, 0.3 + 0.05 * double(i), dtype).set_requires_grad(true));
    for (int steps : {1, 2}) {
      MetaOptions o;
      o.inner_steps = steps;
      o.batch_tasks = true;
      auto batched = meta_gradient(p, a, a.params(), lrs, tasks, o, 0.25);
      o.batch_tasks = false;
      auto loop = meta_gradient(p, a, a.params(), lrs, tasks, o, 0.25);
      const std::string what =
          std::string(dtype == torch::kFloat64 ? "float64" : "float32") + ", inner steps " + std::to_string(steps);
      EXPECT_NEAR(batched.meta_loss, loop.meta_loss, 1e-5 * std::max(1.0, std::abs(loop.meta_loss))) << what;
      EXPECT_NEAR(batched.inner_loss, loop.inner_loss, 1e-5 * std::max(1.0, std::abs(loop.inner_loss))) << what;
      ASSERT_EQ(batched.d_params.size(), loop.d_params.size());
      ASSERT_EQ(batched.d_lrs.size(), loop.d_lrs.size());
      double gmax = 0;
      for (auto& g : loop.d_params) gmax = std::max(gmax, g.abs().max().item<double>());
      ASSERT_GT(gmax, 1e-3) << "a gradient to compare";
      for (size_t i = 0; i < loop.d_params.size(); ++i) {
        ASSERT_EQ(batched.d_params[i].sizes(), loop.d_params[i].sizes());
        EXPECT_LE((batched.d_params[i] - loop.d_params[i]).abs().max().item<double>(), 1e-5 * std::max(1.0, gmax))
            << what << ", tensor " << i;
      }
      for (size_t i = 0; i < loop.d_lrs.size(); ++i)
        EXPECT_NEAR(batched.d_lrs[i].item<double>(), loop.d_lrs[i].item<double>(),
                    1e-5 * std::max(1.0, std::abs(loop.d_lrs[i].item<double>())))
            << what << ", lr " << i;
    }
  }
}

TEST(Meta, AnchorsAreTheAnchorTablesAndWindowsLieAroundThem) {
  TinyRun run("anchors");
  auto store = formats::EpisodeStore::open(run.store);
  auto cache = features::load_feature_cache(*store);
  auto f = std::make_shared<index::FeatureMatrix>();
  f->n = store->num_steps();
  f->d = cache.visual_dim;
  f->data = cache.f_ve;
  MetaOptions o;
  o.support = 5;
  o.half_window = 3;
  MetaSampler sampler(*store, f, o);
  std::map<int64_t, std::vector<int64_t>> D = {{0, task_episodes(*store, 0, 0)}, {1, task_episodes(*store, 1, 0)}};
  sampler.set_tasks(D);
  std::map<int64_t, std::unique_ptr<index::AnchorTable>> tables;
  for (auto& [t, eps] : D) tables[t] = index::AnchorTable::for_task(*store, f, t);
  Rng rng(1, 2);
  std::set<int64_t> seen_tasks;
  for (int k = 0; k < 200; ++k) {
    auto d = sampler.draw(rng);
    seen_tasks.insert(d.task);
    ASSERT_EQ(store->episode_task(d.episode_train), d.task);
    ASSERT_EQ(store->episode_task(d.episode_val), d.task);
    EXPECT_NE(d.episode_train, d.episode_val);
    EXPECT_EQ(d.anchor, tables[d.task]->anchor(d.episode_val, d.query, d.episode_train));
    EXPECT_EQ(d.val.episode, d.episode_val);
    EXPECT_EQ(d.val.start, d.query);
    ASSERT_EQ(d.train.size(), 5u);
    for (auto& w : d.train) {
      EXPECT_EQ(w.episode, d.episode_train);
      EXPECT_GE(w.start, std::max<int64_t>(0, d.anchor - 3));
      EXPECT_LE(w.start, std::min<int64_t>(store->episode_length(d.episode_train) - 1, d.anchor + 3));
    }
  }
  EXPECT_EQ(seen_tasks.size(), 2u);
  // index-aligned anchors (the authors' code) and whole-trajectory meta-train data
  o.anchor = "index";
  o.train_data = "trajectory";
  MetaSampler idx(*store, f, o);
  idx.set_tasks(D);
  for (int k = 0; k < 50; ++k) {
    auto d = idx.draw(rng);
    EXPECT_EQ(d.anchor, std::min(d.query, store->episode_length(d.episode_train) - 1));
    EXPECT_EQ(int64_t(d.train.size()), store->episode_length(d.episode_train));
  }
}

TEST(Data, ReplayBufferIsTheFirstWindowsOfEachEarlierTask) {
  TinyRun run("replay");
  auto store = formats::EpisodeStore::open(run.store);
  std::map<int64_t, std::vector<int64_t>> D = {{0, task_episodes(*store, 0, 0)}, {1, task_episodes(*store, 1, 2)}};
  auto buf = replay_buffer(*store, D, 10, 20);
  ASSERT_EQ(buf.size(), 40u);
  // the first 20 windows of task 0 in (episode, start) order: the whole first episode (its starts 0..T-1), then the
  // next
  int64_t e0 = D[0][0], T0 = store->episode_length(e0);
  for (int64_t i = 0; i < 20; ++i) {
    int64_t e = i < T0 ? e0 : D[0][1], s = i < T0 ? i : i - T0;
    EXPECT_EQ(buf[size_t(i)].episode, e);
    EXPECT_EQ(buf[size_t(i)].start, s);
  }
  for (int64_t i = 20; i < 40; ++i) EXPECT_EQ(store->episode_task(buf[size_t(i)].episode), 1);
  // fewer windows than asked: all of them
  auto all = replay_buffer(*store, D, 10, 100000);
  int64_t total = 0;
  for (auto& [t, eps] : D)
    for (auto e : eps) total += store->episode_length(e);
  EXPECT_EQ(int64_t(all.size()), total);
}

}  // namespace omla::train
