#include "index/global_index.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "core/progress.h"
#include "formats/episode_store.h"
#include "index/exact_search.h"
#include "tests/index/index_test_util.h"

namespace omla::index {

using namespace testing;

namespace {
GlobalIndexOptions with_factory(const std::string& factory) {
  GlobalIndexOptions o;
  o.factory = factory;
  return o;
}

struct StoreFixture {
  ScratchDir dir;
  std::vector<int64_t> lengths, tasks;
  std::string path;
  std::shared_ptr<formats::EpisodeStore> store;
  FeatureMatrix f;
  StoreFixture(const std::string& name, int64_t d, int episodes = 12) : dir(name) {
    Progress::set_quiet(true);
    for (int e = 0; e < episodes; ++e) lengths.push_back(150 + (e * 37) % 151), tasks.push_back(e % 3);
    path = make_store(dir.path("s.zarr"), lengths, tasks);
    int64_t n = 0;
    for (auto l : lengths) n += l;
    write_features(path, "enc", random_walk(lengths, tasks, d, 4), n, d, true);
    store = formats::EpisodeStore::open(path);
    f = load_features(*store, "enc");
  }
};

double recall_at_1(const GlobalIndex& index, const FeatureMatrix& f, const std::vector<int64_t>& rows) {
  int64_t hit = 0;
  for (int64_t r : rows) {
    // queries are perturbed store rows, so the nearest is not trivially the row itself
    std::vector<float> q(f.row(r), f.row(r) + f.d);
    for (auto& v : q) v += 0.01f;
    int64_t want, got;
    float dist;
    nearest_exact(q.data(), 1, f.data.data(), f.n, f.d, &want);
    index.search(q.data(), 1, 1, &dist, &got);
    hit += got == want;
  }
  return double(hit) / double(rows.size());
}
}  // namespace

TEST(GlobalIndex, PersistedAndReloadedGivesTheSameResults) {
  StoreFixture fx("index_global_reload", 16);
  GlobalIndexOptions opt;
  opt.factory = "Flat";
  auto built = GlobalIndex::build(*fx.store, "enc", fx.f, opt);
  EXPECT_EQ(built.info().name, "flat");
  EXPECT_EQ(built.info().ntotal, fx.f.n);
  EXPECT_TRUE(std::filesystem::exists(fx.path + "/index/enc/flat.faiss"));
  EXPECT_TRUE(std::filesystem::exists(fx.path + "/index/enc/.zgroup"));
  auto loaded = GlobalIndex::load(*fx.store, "enc");
  EXPECT_EQ(loaded.info().factory, "Flat");
  EXPECT_EQ(loaded.info().features_sha256, feature_checksum(fx.f));
  EXPECT_TRUE(loaded.check_fresh(*fx.store, &fx.f).fresh);
  for (int64_t r = 0; r < fx.f.n; r += 97) {
    auto a = built.query(fx.f.row(r), 1, 5)[0];
    auto b = loaded.query(fx.f.row(r), 1, 5)[0];
    ASSERT_EQ(a.size(), 5u);
    for (size_t i = 0; i < a.size(); ++i) {
      EXPECT_EQ(a[i].row, b[i].row);
      EXPECT_EQ(a[i].distance, b[i].distance);
    }
    EXPECT_EQ(a[0].row, r);  // the row itself, at distance 0
    EXPECT_EQ(a[0].episode, fx.store->row(a[0].episode, a[0].step) == r ? a[0].episode : -2);
    EXPECT_EQ(a[0].task, fx.store->episode_task(a[0].episode));
  }
  auto listed = list_indexes(fx.path);
  ASSERT_EQ(listed.size(), 1u);
  EXPECT_EQ(listed[0].d, 16);
  EXPECT_GT(listed[0].file_bytes, uint64_t(fx.f.n * 16 * 4));
}

TEST(GlobalIndex, HnswRecallAgainstExactIsHigh) {
  StoreFixture fx("index_global_hnsw", 32, 24);
  GlobalIndexOptions opt;
  opt.factory = "HNSW32";
  opt.threads = 2;
  auto index = GlobalIndex::build(*fx.store, "enc", fx.f, opt);
  auto flat = GlobalIndex::build(*fx.store, "enc", fx.f, with_factory("Flat"));
  std::vector<int64_t> rows;
  for (int64_t r = 0; r < fx.f.n; r += 53) rows.push_back(r);
  index.set_search_params("efSearch=64");
  EXPECT_GE(recall_at_1(index, fx.f, rows), 0.95);
  EXPECT_GE(recall_at_1(flat, fx.f, rows), 0.99);
  EXPECT_EQ(list_indexes(fx.path).size(), 2u);
  expect_error([&] { GlobalIndex::load(*fx.store, "enc"); }, "index/enc", "several indexes");
  EXPECT_EQ(GlobalIndex::load(*fx.store, "enc", "hnsw32").info().factory, "HNSW32");
}

TEST(GlobalIndex, TrainedIndexAndFilters) {
  StoreFixture fx("index_global_ivf", 16);
  GlobalIndexOptions opt;
  opt.factory = "IVF16,Flat";
  opt.train_rows = 1000;
  auto a = GlobalIndex::build(*fx.store, "enc", fx.f, opt);
  EXPECT_EQ(a.info().train_rows, 1000);
  EXPECT_EQ(a.info().name, "ivf16_flat");
  a.set_search_params("nprobe=16");  // all lists: exact
  const int64_t r = 400;
  int64_t e = int64_t(std::upper_bound(fx.store->episode_ends().begin(), fx.store->episode_ends().end(), r) -
                      fx.store->episode_ends().begin());
  int64_t task = fx.store->episode_task(e);
  HitFilter other;
  other.exclude_task = task;
  auto hits = a.query(fx.f.row(r), 1, 10, other)[0];
  ASSERT_EQ(hits.size(), 10u);
  for (auto& h : hits) EXPECT_NE(h.task, task);
  for (size_t i = 1; i < hits.size(); ++i) EXPECT_LE(hits[i - 1].distance, hits[i].distance);
  HitFilter same;
  same.only_task = task;
  same.exclude_episode = e;
  auto same_hits = a.query(fx.f.row(r), 1, 10, same)[0];
  EXPECT_EQ(same_hits.size(), 10u);
  for (auto& h : same_hits) EXPECT_TRUE(h.task == task && h.episode != e);
  // the same seed trains the same index: identical results
  auto b = GlobalIndex::build(*fx.store, "enc", fx.f, opt);
  b.set_search_params("nprobe=2");
  auto c = GlobalIndex::load(*fx.store, "enc", "ivf16_flat");
  c.set_search_params("nprobe=2");
  for (int64_t q = 0; q < fx.f.n; q += 211) {
    auto x = b.query(fx.f.row(q), 1, 3)[0], y = c.query(fx.f.row(q), 1, 3)[0];
    for (size_t i = 0; i < x.size(); ++i) EXPECT_EQ(x[i].row, y[i].row);
  }
}

TEST(GlobalIndex, BadInputIsAnErrorNamingTheArray) {
  StoreFixture fx("index_global_bad", 16);
  expect_error([&] { GlobalIndex::build(*fx.store, "enc", fx.f, with_factory("NoSuchIndex")); }, "--factory");
  expect_error([&] { GlobalIndex::load(*fx.store, "enc"); }, "index/enc", "no index");
  GlobalIndex::build(*fx.store, "enc", fx.f, with_factory("Flat"));
  // same shape, new content: stale, found by the checksum
  write_features(fx.path, "enc", uniform(fx.f.n, 16, 77), fx.f.n, 16, true);
  auto store2 = formats::EpisodeStore::open(fx.path);
  auto fresh = GlobalIndex::load(*store2, "enc").check_fresh(*store2);
  EXPECT_FALSE(fresh.fresh);
  EXPECT_NE(fresh.reason.find("checksum"), std::string::npos) << fresh.reason;
  // the encoder's output size changed: dimension mismatch names the features array
  write_features(fx.path, "enc", uniform(fx.f.n, 24, 78), fx.f.n, 24, true);
  auto store3 = formats::EpisodeStore::open(fx.path);
  expect_error([&] { GlobalIndex::load(*store3, "enc"); }, "features/enc/f_ve", "dimension mismatch");
  // features removed
  std::filesystem::remove_all(fx.path + "/features/enc/f_ve");
  auto store4 = formats::EpisodeStore::open(fx.path);
  expect_error([&] { GlobalIndex::load(*store4, "enc"); }, "features/enc/f_ve");
  // NaN features refuse to build
  FeatureMatrix bad = fx.f;
  bad.data[5 * 16] = std::numeric_limits<float>::quiet_NaN();
  expect_error([&] { GlobalIndex::build(*fx.store, "enc", bad, with_factory("Flat")); }, "features/enc/f_ve", "row 5");
  // too few rows to train
  GlobalIndexOptions big;
  big.factory = "IVF100000,Flat";
  expect_error([&] { GlobalIndex::build(*fx.store, "enc", fx.f, big); }, "--factory");
}

}  // namespace omla::index
