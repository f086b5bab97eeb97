// The torch-free cache reader: this test links omla_cache_reader and GoogleTest only.
#include "features/cache_reader.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <limits>

#include "core/check.h"
#include "formats/episode_store.h"
#include "formats/zarr_group.h"
#include "tests/features/cache_test_util.h"
#include "tests/formats/test_util.h"

namespace omla::features {

using formats::testing::ScratchDir;
using testing::expect_error;
using testing::write_cache_array;
using testing::write_cache_header;

namespace {

constexpr int64_t kTokens = 2, kEmbed = 3, kF = 4;

// A store of episodes with the given lengths (tasks alternate), its first `cached` episodes' rows
// as cache "enc" (tokens float16, f_ve float32) with values that encode (row, column).
struct Fixture {
  ScratchDir dir;
  std::string path;
  std::vector<int64_t> lengths;
  int64_t rows = 0;
  std::vector<float> tokens, f_ve;  // (rows, kTokens * kEmbed), (rows, kF)

  explicit Fixture(const std::string& name, std::vector<int64_t> episode_lengths = {5, 7, 4})
      : dir(name), path(dir.path("s.zarr")), lengths(std::move(episode_lengths)) {
    write_store(lengths);
    for (auto l : lengths) rows += l;
    for (int64_t r = 0; r < rows; ++r) {
      for (int64_t c = 0; c < kTokens * kEmbed; ++c) tokens.push_back(float(r) + 0.125f * float(c));
      for (int64_t c = 0; c < kF; ++c) f_ve.push_back(float(r) * 0.01f - float(c));
    }
    write_cache("enc");
  }
  void write_store(const std::vector<int64_t>& episode_lengths) {
    auto w = formats::EpisodeWriter::create(path, formats::testing::small_spec(), true);
    w->add_task("task 0");
    w->add_task("task 1");
    for (size_t e = 0; e < episode_lengths.size(); ++e)
      formats::testing::append_episode(*w, int64_t(e), episode_lengths[e], int64_t(e % 2));
    w->commit();
  }
  void write_cache(const std::string& id, bool fve_f16 = false) {
    write_cache_header(path, id, kTokens, kEmbed, kF);
    write_cache_array(path, id, "tokens", tokens, rows, {kTokens, kEmbed}, true);
    write_cache_array(path, id, "f_ve", f_ve, rows, {kF}, fve_f16);
  }
  std::shared_ptr<formats::EpisodeStore> store() const { return formats::EpisodeStore::open(path); }
};

}  // namespace

TEST(CacheReader, ReadsFloat16AndFloat32) {
  Fixture f("cache_reader_read");
  f.write_cache("enc16", /*fve_f16=*/true);
  auto store = f.store();
  EXPECT_EQ(list_caches(*store), (std::vector<std::string>{"enc", "enc16"}));
  auto c = open_cache(*store, "enc");
  EXPECT_EQ(c.encoder_id, "enc");
  EXPECT_EQ(c.episodes_done, 3);
  EXPECT_EQ(c.frame_tokens, kTokens);
  EXPECT_EQ(c.embed, kEmbed);
  EXPECT_EQ(c.visual_dim, kF);
  EXPECT_EQ(c.attrs.value("format", std::string()), "omla.feature_cache");
  // the values are exact in float16 (multiples of 1/8 below 2048)
  EXPECT_EQ(read_cache_rows(*store, c, "tokens", 0, f.rows, 2), f.tokens);
  EXPECT_EQ(read_cache_rows(*store, c, "f_ve", 0, f.rows), f.f_ve);
  auto c16 = open_cache(*store, "enc16");
  auto half = read_cache_rows(*store, c16, "f_ve", 0, f.rows);
  ASSERT_EQ(half.size(), f.f_ve.size());
  for (size_t i = 0; i < half.size(); ++i) EXPECT_NEAR(half[i], f.f_ve[i], 2e-3 * (1 + std::abs(f.f_ve[i])));
}

TEST(CacheReader, RowRanges) {
  Fixture f("cache_reader_range");
  auto store = f.store();
  auto c = open_cache(*store, "");
  const int64_t w = kTokens * kEmbed;
  auto mid = read_cache_rows(*store, c, "tokens", 6, 5);
  EXPECT_EQ(mid, std::vector<float>(f.tokens.begin() + 6 * w, f.tokens.begin() + 11 * w));
  auto last = read_cache_rows(*store, c, "f_ve", f.rows - 1, 1);
  EXPECT_EQ(last, std::vector<float>(f.f_ve.end() - kF, f.f_ve.end()));
  EXPECT_TRUE(read_cache_rows(*store, c, "f_ve", 3, 0).empty());
  expect_error([&] { read_cache_rows(*store, c, "f_ve", f.rows - 2, 3); }, "features/enc/f_ve",
               "outside the store's 16 steps");
  expect_error([&] { read_cache_rows(*store, c, "f_ve", -1, 2); }, "features/enc/f_ve", "outside");
  expect_error([&] { read_cache_rows(*store, c, "actions", 0, 1); }, "features/enc/actions", "tokens and f_ve only");
}

TEST(CacheReader, NaNIsAnErrorNamingTheArrayEpisodeAndStep) {
  Fixture f("cache_reader_nan");
  f.tokens[size_t(13 * kTokens * kEmbed + 4)] = std::numeric_limits<float>::quiet_NaN();
  f.f_ve[size_t(6 * kF + 1)] = std::numeric_limits<float>::infinity();
  f.write_cache("enc");
  auto store = f.store();
  auto c = open_cache(*store, "enc");
  // rows 0-4 episode 0, 5-11 episode 1, 12-15 episode 2
  expect_error([&] { read_cache_rows(*store, c, "tokens", 0, f.rows); }, "features/enc/tokens",
               "row 13 (episode 2, step 1) column 4 is nan");
  expect_error([&] { read_cache_rows(*store, c, "f_ve", 2, 10); }, "features/enc/f_ve",
               "row 6 (episode 1, step 1) column 1 is inf");
  EXPECT_NO_THROW(read_cache_rows(*store, c, "f_ve", 0, 6));
}

TEST(CacheReader, MissingCacheIsAnErrorNamingTheFolder) {
  Fixture f("cache_reader_missing");
  std::filesystem::remove_all(f.path + "/features");
  auto store = f.store();
  EXPECT_TRUE(list_caches(*store).empty());
  expect_error([&] { resolve_cache(*store, ""); }, "s.zarr/features", "no feature cache; run `omla features");
  f.write_cache("enc");
  auto again = f.store();
  expect_error([&] { open_cache(*again, "dino"); }, "features/dino", "no feature cache 'dino' (caches present: enc)");
  expect_error([&] { read_cache_header(*again, "dino"); }, "features/dino", "caches present: enc");
  // a header without its arrays
  std::filesystem::remove_all(f.path + "/features/enc/tokens");
  auto c = open_cache(*again, "enc");
  expect_error([&] { read_cache_rows(*again, c, "tokens", 0, 1); }, "features/enc/tokens", "no array 'tokens'");
}

TEST(CacheReader, SeveralCachesNeedAChoice) {
  Fixture f("cache_reader_several");
  f.write_cache("other");
  auto store = f.store();
  expect_error([&] { resolve_cache(*store, ""); }, "s.zarr/features",
               "2 feature caches (enc, other); choose one with --features-id");
  EXPECT_EQ(resolve_cache(*store, "other"), "other");
  EXPECT_EQ(open_cache(*store, "other").encoder_id, "other");
}

TEST(CacheReader, ACacheIsFoundByTheBaseThatMadeIt) {
  Fixture f("cache_reader_by_base");
  f.write_cache("other");
  // the writer records the base's content checksum in the cache's attributes
  for (auto [id, checksum] : {std::pair{"enc", "base-a"}, {"other", "base-b"}}) {
    auto attrs = formats::read_attrs(f.path + "/" + cache_path(id));
    attrs["checkpoint_checksum"] = checksum;
    formats::write_attrs(f.path + "/" + cache_path(id), attrs);
  }
  auto store = f.store();
  EXPECT_EQ(resolve_cache_for_base(*store, "", "base-a", "a.safetensors"), "enc");
  EXPECT_EQ(resolve_cache_for_base(*store, "", "base-b", "b.safetensors"), "other");
  EXPECT_EQ(resolve_cache_for_base(*store, "enc", "base-b", "b.safetensors"), "enc");  // a named cache wins
  EXPECT_EQ(resolve_cache_for_base(*store, "", "base-c", "c.safetensors", false), "");
  expect_error([&] { resolve_cache_for_base(*store, "", "base-c", "c.safetensors"); }, "s.zarr/features",
               "no feature cache made by this base; run `omla features --store " + f.path + " --base c.safetensors`");
  expect_error([&] { resolve_cache_for_base(*store, "dino", "base-a", "a.safetensors"); }, "features/dino",
               "caches present: enc, other");
}

TEST(CacheReader, StaleOrIncompleteCacheIsAnError) {
  Fixture f("cache_reader_stale");
  // fewer episodes done than the store has: incomplete, but its rows are still the store's
  write_cache_header(f.path, "enc", kTokens, kEmbed, kF, 2);
  auto store = f.store();
  auto c = read_cache_header(*store, "enc");
  EXPECT_TRUE(cache_prefix_matches(*store, c));
  expect_error([&] { check_cache_current(*store, c); }, "features/enc", "covers 2 of the store's 3 episodes");
  expect_error([&] { open_cache(*store, ""); }, "features/enc", "run `omla features --store");
  // another fingerprint: the store's episodes changed under the cache
  auto attrs = formats::read_attrs(f.path + "/features/enc");
  attrs["episodes_done"] = 3;
  attrs["store_fingerprint"] = "something else";
  formats::write_attrs(f.path + "/features/enc", attrs);
  c = read_cache_header(*store, "enc");
  EXPECT_FALSE(cache_prefix_matches(*store, c));
  expect_error([&] { check_cache_current(*store, c); }, "features/enc", "episodes changed");
  // a cache made for a store written anew with other episodes (the rewrite drops features/: kept aside)
  f.write_cache("enc");
  std::filesystem::copy(f.path + "/features", f.dir.path("kept"), std::filesystem::copy_options::recursive);
  f.write_store({5, 6, 4});
  std::filesystem::copy(f.dir.path("kept"), f.path + "/features", std::filesystem::copy_options::recursive);
  auto rewritten = f.store();
  EXPECT_FALSE(cache_prefix_matches(*rewritten, read_cache_header(*rewritten, "enc")));
  expect_error([&] { open_cache(*rewritten, "enc"); }, "features/enc", "episodes changed");
  // a cache of another format version
  f.write_store(f.lengths);
  f.write_cache("enc");
  attrs = formats::read_attrs(f.path + "/features/enc");
  attrs["format_version"] = kCacheFormatVersion + 1;
  formats::write_attrs(f.path + "/features/enc", attrs);
  auto store3 = f.store();
  EXPECT_FALSE(cache_prefix_matches(*store3, read_cache_header(*store3, "enc")));
  expect_error([&] { open_cache(*store3, "enc"); }, "features/enc/.zattrs", "format version");
}

TEST(CacheReader, HeaderSizesMustMatchTheArrays) {
  Fixture f("cache_reader_shape");
  write_cache_header(f.path, "enc", kTokens, kEmbed, kF + 1);
  auto store = f.store();
  auto c = open_cache(*store, "enc");
  expect_error([&] { read_cache_rows(*store, c, "f_ve", 0, 1); }, "features/enc/f_ve",
               "does not match the cache's attributes");
  // fewer rows than the store's steps: a truncated cache
  write_cache_header(f.path, "enc", kTokens, kEmbed, kF);
  write_cache_array(f.path, "enc", "f_ve", std::vector<float>(f.f_ve.begin(), f.f_ve.end() - kF), f.rows - 1, {kF});
  auto store2 = f.store();
  auto c2 = open_cache(*store2, "enc");
  expect_error([&] { read_cache_rows(*store2, c2, "f_ve", 0, f.rows); }, "features/enc/f_ve", "has 15 rows");
}

TEST(CacheReader, StoreWithoutEpisodes) {
  Fixture f("cache_reader_empty", {});
  auto store = f.store();
  EXPECT_EQ(store->num_episodes(), 0);
  auto c = open_cache(*store, "enc");
  EXPECT_EQ(c.episodes_done, 0);
  EXPECT_TRUE(read_cache_rows(*store, c, "tokens", 0, 0).empty());
  expect_error([&] { read_cache_rows(*store, c, "f_ve", 0, 1); }, "features/enc/f_ve", "outside the store's 0 steps");
  // a cache claiming an episode the store does not have
  write_cache_header(f.path, "enc", kTokens, kEmbed, kF, 0);
  auto attrs = formats::read_attrs(f.path + "/features/enc");
  attrs["episodes_done"] = 1;
  formats::write_attrs(f.path + "/features/enc", attrs);
  auto c1 = read_cache_header(*store, "enc");
  EXPECT_FALSE(cache_prefix_matches(*store, c1));
  expect_error([&] { check_cache_current(*store, c1); }, "features/enc", "covers 1 episodes, the store has 0");
}

}  // namespace omla::features
