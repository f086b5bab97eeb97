// A tiny store of 4 tasks x 3 episodes (64x64 images, the small preset), a random base and its feature cache.
#pragma once

#include <gtest/gtest.h>

#include <string>

#include "core/file_io.h"
#include "core/progress.h"
#include "features/cache_writer.h"
#include "formats/synthetic_store.h"
#include "model/policy.h"
#include "tests/formats/test_util.h"
#include "train/train.h"

namespace omla::train::testing {

using formats::testing::ScratchDir;

struct TinyRun {
  ScratchDir dir;
  std::string store = dir.path("s.zarr");
  std::string base = dir.path("base.safetensors");
  model::PolicyConfig config = model::PolicyConfig::make("small");

  explicit TinyRun(const std::string& name, double dropout = 0.1, uint64_t base_seed = 7) : dir("train_" + name) {
    Progress::set_quiet(true);
    formats::SyntheticStoreOptions s;
    s.episodes = 12;
    s.steps = 16;
    s.tasks = 4;
    s.image_size = config.image_size;
    formats::write_synthetic_store(store, s, false);
    add_base(base, dropout, base_seed);
  }
  // another base (and its cache) in the same store
  void add_base(const std::string& path, double dropout, uint64_t seed) {
    auto c = config;
    c.dropout = dropout;
    model::Policy(c, torch::kCPU, torch::kFloat32, seed).save(path);
    features::FeatureCacheOptions f;
    f.checkpoint = path;
    f.batch = 32;
    f.threads = 1;
    features::cache_features(store, f);
  }
  // settings of a quick run: tasks 0, 1 pretrain, 2, 3 adaptation; 2 demos; tiny meta phase
  AdaptOptions options(const std::string& method, const std::string& out) const {
    AdaptOptions o;
    o.method = method;
    o.store = store;
    o.base = base;
    o.out = dir.path(out);
    o.tasks = {2, 3};
    o.pretrain_tasks = {0, 1};
    o.demos = 2;
    o.epochs = 2;
    o.save_every = 1;
    o.optim.batch = 8;
    o.lora = model::LoraOptions().rank(4).alpha(4);
    o.meta.iterations = 6;
    o.meta.meta_batch = 2;
    o.meta.inner_lr = 0.05;
    o.meta.threads = 1;  // bit-exact determinism (dropout masks drawn in a fixed order)
    o.replay_windows = 10;
    o.replay_batch = 4;
    o.run.threads = 1;
    o.run.log_every = 2;
    o.run.checkpoint_every = 3;
    return o;
  }
};

inline std::vector<uint8_t> bytes(const std::string& path) { return read_file(path); }

}  // namespace omla::train::testing
