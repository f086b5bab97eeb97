#include "features/cache_writer.h"

#include <gtest/gtest.h>

#include "core/check.h"
#include "core/progress.h"
#include "formats/episode_writer.h"
#include "formats/synthetic_store.h"
#include "formats/zarr_group.h"
#include "model/policy.h"
#include "tests/expect_error.h"
#include "tests/formats/test_util.h"

namespace omla::features {

using formats::testing::ScratchDir;

namespace {

// a small policy and a store of its image size, with the proprio columns the synthetic store has
struct Fixture {
  ScratchDir dir{"features"};
  std::string store = dir.path("s.zarr");
  std::string checkpoint = dir.path("base.safetensors");
  model::PolicyConfig config = model::PolicyConfig::make("small");
  FeatureCacheOptions options;

  Fixture() {
    Progress::set_quiet(true);
    config.proprio_dim = 9;
    model::Policy(config, torch::kCPU, torch::kFloat32, 7).save(checkpoint);
    write_store(3, false);
    options.checkpoint = checkpoint;
    options.batch = 16;
  }
  void write_store(int64_t episodes, bool overwrite, uint64_t seed = 0) {
    formats::SyntheticStoreOptions s;
    s.episodes = episodes;
    s.steps = 20;
    s.image_size = config.image_size;
    s.seed = seed;
    formats::write_synthetic_store(store, s, overwrite);
  }
};

}  // namespace

TEST(CacheWriter, CachedFeaturesEqualTheEncoderOnImages) {
  Fixture f;
  auto r = cache_features(f.store, f.options);
  EXPECT_EQ(r.episodes_cached, 3);
  auto store = formats::EpisodeStore::open(f.store);
  auto cache = load_feature_cache(*store);
  EXPECT_EQ(cache.encoder_id, r.encoder_id);
  EXPECT_EQ(int64_t(cache.tokens.size()), store->num_steps() * f.config.frame_tokens() * f.config.embed);
  EXPECT_EQ(int64_t(cache.f_ve.size()), store->num_steps() * f.config.visual_dim());
  // recompute episode 1 directly and compare (tokens are stored as float16)
  auto policy = model::Policy::load(f.checkpoint);
  policy.eval();
  torch::NoGradGuard no_grad;
  int64_t s0 = store->episode_start(1), T = store->episode_length(1), S = f.config.image_size;
  std::vector<uint8_t> a(size_t(T * S * S * 3)), b(a.size());
  store->array("observation.images.agentview").read_rows(s0, T, a.data());
  store->array("observation.images.eye_in_hand").read_rows(s0, T, b.data());
  std::vector<float> joint(size_t(T * 7)), grip(size_t(T * 2));
  store->array("observation.state.joint").read_rows(s0, T, joint.data());
  store->array("observation.state.gripper").read_rows(s0, T, grip.data());
  auto proprio = torch::cat({torch::from_blob(joint.data(), {T, 7}), torch::from_blob(grip.data(), {T, 2})}, 1);
  model::TextEncoderOptions text;
  text.dim = f.config.text_dim;
  model::TaskEmbeddings emb(model::make_text_encoder(text));
  auto out = policy.encode_frames({torch::from_blob(a.data(), {T, S, S, 3}, torch::kUInt8),
                                   torch::from_blob(b.data(), {T, S, S, 3}, torch::kUInt8)},
                                  proprio, emb.get(store->tasks()[size_t(store->episode_task(1))]));
  int64_t per = f.config.frame_tokens() * f.config.embed;
  auto cached = torch::from_blob(cache.tokens.data() + s0 * per, {T, f.config.frame_tokens(), f.config.embed});
  EXPECT_TRUE(torch::allclose(cached, out.tokens, 2e-3, 2e-3)) << (cached - out.tokens).abs().max().item<float>();
  auto cached_fve = torch::from_blob(cache.f_ve.data() + s0 * f.config.visual_dim(), {T, f.config.visual_dim()});
  EXPECT_TRUE(torch::allclose(cached_fve, out.visual, 1e-5, 1e-5));
}

TEST(CacheWriter, IncrementalResumedAndStale) {
  Fixture f;
  auto first = cache_features(f.store, f.options);
  auto store = formats::EpisodeStore::open(f.store);
  auto full = load_feature_cache(*store);
  // nothing to do the second time
  auto again = cache_features(f.store, f.options);
  EXPECT_EQ(again.episodes_cached, 0);
  EXPECT_EQ(again.episodes_reused, 3);
  // an interrupted run (only one episode committed) resumes with the same values
  auto attrs = formats::read_attrs(f.store + "/" + first.group);
  attrs["episodes_done"] = 1;
  attrs["store_fingerprint"] = store_fingerprint(*store, 1);
  formats::write_attrs(f.store + "/" + first.group, attrs);
  auto resumed = cache_features(f.store, f.options);
  EXPECT_EQ(resumed.episodes_cached, 2);
  EXPECT_EQ(resumed.episodes_reused, 1);
  auto store_again = formats::EpisodeStore::open(f.store);
  EXPECT_EQ(load_feature_cache(*store_again).tokens, full.tokens);
  // a cache whose fingerprint does not match the store is rebuilt and reported
  attrs["store_fingerprint"] = "something else";
  formats::write_attrs(f.store + "/" + first.group, attrs);
  auto rebuilt = cache_features(f.store, f.options);
  EXPECT_EQ(rebuilt.episodes_cached, 3);
  ASSERT_FALSE(rebuilt.notes.empty());
  EXPECT_NE(rebuilt.notes[0].find("stale"), std::string::npos);
  // appended episodes are the only ones computed
  {
    auto w = formats::EpisodeWriter::open(f.store);
    auto s = formats::EpisodeStore::open(f.store);
    int64_t T = 9, S = f.config.image_size;
    std::vector<uint8_t> img(size_t(T * S * S * 3), 100);
    std::vector<float> joint(size_t(T * 7), 0.5f), grip(size_t(T * 2), 0.02f), action(size_t(T * 7), 0.f);
    formats::EpisodeData ep(T);
    ep.task = 0;
    ep.set("observation.images.agentview", img);
    ep.set("observation.images.eye_in_hand", img);
    ep.set("observation.state.joint", joint);
    ep.set("observation.state.gripper", grip);
    ep.set("action", action);
    w->append(ep);
    w->commit();
  }
  auto inc = cache_features(f.store, f.options);
  EXPECT_EQ(inc.episodes_cached, 1);
  EXPECT_EQ(inc.episodes_reused, 3);
  auto s2 = formats::EpisodeStore::open(f.store);
  auto grown = load_feature_cache(*s2);
  ASSERT_EQ(grown.tokens.size(), full.tokens.size() + size_t(9 * f.config.frame_tokens() * f.config.embed));
  EXPECT_TRUE(std::equal(full.tokens.begin(), full.tokens.end(), grown.tokens.begin()));
  // a store written anew is detected as changed
  f.write_store(3, true, 5);
  auto after = cache_features(f.store, f.options);
  EXPECT_EQ(after.episodes_cached, 3);
}

TEST(CacheWriter, AnotherEncoderGetsItsOwnCache) {
  Fixture f;
  auto a = cache_features(f.store, f.options);
  std::string other = f.dir.path("other.safetensors");
  model::Policy(f.config, torch::kCPU, torch::kFloat32, 8).save(other);
  f.options.checkpoint = other;
  auto b = cache_features(f.store, f.options);
  EXPECT_NE(a.encoder_id, b.encoder_id);
  ASSERT_FALSE(b.notes.empty());
  auto store = formats::EpisodeStore::open(f.store);
  EXPECT_EQ(list_caches(*store).size(), 2u);
  EXPECT_THROW(load_feature_cache(*store), Error);  // two caches: the caller must name one
  EXPECT_EQ(load_feature_cache(*store, b.encoder_id).encoder_id, b.encoder_id);
}

TEST(CacheWriter, BadInputIsAClearError) {
  Fixture f;
  auto store = formats::EpisodeStore::open(f.store);
  omla::test::expect_error([&] { load_feature_cache(*store); }, {"no feature cache"});
  auto o = f.options;
  o.cameras = {"observation.images.agentview", "observation.images.nope"};
  omla::test::expect_error([&] { cache_features(f.store, o); }, {"observation.images.nope"});
  o = f.options;
  o.proprio = {"observation.state.joint"};
  omla::test::expect_error([&] { cache_features(f.store, o); }, {"--proprio"});
  // images of another size than the encoder's
  formats::SyntheticStoreOptions s;
  s.episodes = 1;
  s.steps = 5;
  s.image_size = 32;
  formats::write_synthetic_store(f.dir.path("small.zarr"), s, false);
  omla::test::expect_error([&] { cache_features(f.dir.path("small.zarr"), f.options); },
                           {"observation.images.agentview"});
  o = f.options;
  o.checkpoint = f.dir.path("missing.safetensors");
  EXPECT_THROW(cache_features(f.store, o), Error);
}

}  // namespace omla::features
