// python/omla_store.py against the C++ reader and window sampler: the same windows (rows, values,
// pad mask) for the same indices, the same epoch orders, episodes and feature caches. The C++ side
// writes what it reads to a scratch folder; tests/formats/window_sampler_check.py (Debian's
// /usr/bin/python3 with numpy and zarr) compares it with what the module reads.
#include <gtest/gtest.h>

#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <set>

#include "core/file_io.h"
#include "formats/chunk_manifest.h"
#include "formats/episode_store.h"
#include "formats/episode_writer.h"
#include "formats/synthetic_store.h"
#include "formats/window_sampler.h"
#include "formats/zarr_array.h"
#include "tests/expect_error.h"
#include "tests/formats/test_util.h"
#ifdef OMLA_TEST_FEATURE_CACHE
#include "features/cache_reader.h"
#include "tests/features/cache_test_util.h"
#endif

namespace omla::formats {

using testing::ScratchDir;

namespace {

const std::string kCheck = std::string(OMLA_SOURCE_DIR) + "/tests/formats/window_sampler_check.py";

bool python_has_zarr() { return std::system("/usr/bin/python3 -c 'import numpy, zarr' >/dev/null 2>&1") == 0; }

// One comparison: windows of `keys` over `episodes` (empty = all) of the store at `store_rel`.
struct Case {
  std::string store_rel;
  std::vector<std::string> keys;
  WindowSpec spec;
  std::vector<int64_t> episodes;
};

// Writes the case's expected windows (their raw bytes per key, masks, orders) under `dir`; returns
// its manifest entry.
nlohmann::json write_case(const ScratchDir& dir, const Case& c, int index) {
  auto store = EpisodeStore::open(dir.path(c.store_rel));
  WindowSampler s(c.spec, store->episode_ends(), c.episodes);
  // every episode's first and last window (the padded ones), then some of a shuffled order
  std::vector<int64_t> indices;
  std::set<int64_t> seen;
  auto add = [&](int64_t i) {
    if (i >= 0 && i < s.num_windows() && seen.insert(i).second) indices.push_back(i);
  };
  int64_t acc = 0;
  for (auto e : s.episodes()) {
    int64_t T = store->episode_length(e);
    int64_t count = std::max<int64_t>(0, T - c.spec.length + 1 + c.spec.pad_before + c.spec.resolved_pad_after());
    if (count > 0) {
      add(acc);
      add(acc + 1);
      add(acc + count - 2);
      add(acc + count - 1);
    }
    acc += count;
  }
  EXPECT_EQ(acc, s.num_windows());
  auto order = s.epoch_order(11, 2);
  for (size_t i = 0; i < std::min<size_t>(order.size(), 8); ++i) add(order[i]);

  std::vector<Window> windows;
  nlohmann::json wj = nlohmann::json::array();
  for (auto i : indices) {
    windows.push_back(s.window(i));
    wj.push_back({windows.back().episode, windows.back().start});
  }
  const int64_t n = int64_t(windows.size());
  const int C = c.spec.length;
  std::vector<uint8_t> mask(size_t(n * C));
  s.pad_mask(windows.data(), n, mask.data());
  nlohmann::json masks = nlohmann::json::array();
  for (int64_t i = 0; i < n; ++i) masks.push_back(std::vector<int>(mask.begin() + i * C, mask.begin() + (i + 1) * C));
  nlohmann::json raw = nlohmann::json::object(), dtypes = nlohmann::json::object();
  for (auto& key : c.keys) {
    const auto& a = store->array(key);
    std::vector<uint8_t> out(size_t(n * C) * a.row_bytes());
    s.gather(windows.data(), n, a, out.data());
    std::string file = "case" + std::to_string(index) + "." + key + ".raw";
    for (auto& ch : file)
      if (ch == '/') ch = '_';
    write_file_atomic(dir.path(file), out.data(), out.size(), false);
    raw[key] = file;
    dtypes[key] = a.meta().dtype.str();
  }
  nlohmann::json orders = nlohmann::json::array();
  for (auto [seed, epoch] : {std::pair<uint64_t, int64_t>{11, 2}, {0, 0}, {0xfeedfacecafebeefull, 7}})
    orders.push_back({{"seed", seed}, {"epoch", epoch}, {"order", s.epoch_order(seed, epoch)}});
  return {{"store", c.store_rel},
          {"keys", c.keys},
          {"spec", {c.spec.length, c.spec.pad_before, c.spec.pad_after}},
          {"episodes", c.episodes.empty() ? nlohmann::json(nullptr) : nlohmann::json(c.episodes)},
          {"num_windows", s.num_windows()},
          {"indices", indices},
          {"windows", wj},
          {"mask", masks},
          {"raw", raw},
          {"dtype", dtypes},
          {"epoch_orders", orders}};
}

// What the C++ reader sees of a store: the episode table and every column of episode `e`.
nlohmann::json write_store_facts(const ScratchDir& dir, const std::string& store_rel, int64_t e) {
  auto store = EpisodeStore::open(dir.path(store_rel));
  nlohmann::json by_task = nlohmann::json::array();
  for (size_t t = 0; t < store->tasks().size(); ++t) by_task.push_back(store->episodes_of_task(int64_t(t)));
  std::vector<int64_t> tasks;
  for (int64_t k = 0; k < store->num_episodes(); ++k) tasks.push_back(store->episode_task(k));
  nlohmann::json columns = nlohmann::json::object();
  for (auto& f : store->spec().features) {
    const auto& a = store->array(f.key);
    std::vector<uint8_t> rows(size_t(store->episode_length(e)) * a.row_bytes());
    a.read_rows(store->episode_start(e), store->episode_length(e), rows.data());
    std::string file = store_rel + ".episode" + std::to_string(e) + "." + f.key + ".raw";
    write_file_atomic(dir.path(file), rows.data(), rows.size(), false);
    columns[f.key] = file;
  }
  return {{"store", store_rel},
          {"tasks", store->tasks()},
          {"num_steps", store->num_steps()},
          {"episode_ends", store->episode_ends()},
          {"episode_task", tasks},
          {"episodes_of_task", by_task},
          {"episode", e},
          {"columns", columns}};
}

}  // namespace

TEST(WindowSamplerPy, PythonWindowsMatchTheSampler) {
  if (!python_has_zarr())
    GTEST_SKIP() << "/usr/bin/python3 with numpy and zarr is needed (apt-get install python3-zarr)";
  ScratchDir dir("window_sampler_py");

  // the synthetic store of `omla store synth`, small: two 8x8 cameras, joints, gripper, action
  SyntheticStoreOptions o;
  o.episodes = 5;
  o.steps = 30;  // 27..33 steps each
  o.tasks = 2;
  o.image_size = 8;
  o.seed = 3;
  write_synthetic_store(dir.path("synth.zarr"), o, false);

  // episodes shorter than a window, of one step, crossing chunk boundaries (images: 4 steps a chunk),
  // with a train set, then an interrupted append whose rows must never be read
  const std::vector<int64_t> lengths = {1, 3, 12, 25, 7, 10};
  {
    auto w = EpisodeWriter::create(dir.path("small.zarr"), testing::small_spec());
    w->add_task("task zero");
    w->add_task("task one");
    for (size_t e = 0; e < lengths.size(); ++e) {
      testing::append_episode(*w, int64_t(e), lengths[e], int64_t(e % 2));
      if (e != 1) w->add_to_episode_set("train", int64_t(e));
    }
    w->commit();
  }
  int64_t steps = 0;
  for (auto l : lengths) steps += l;
  {
    // rows written past the commit point, as a killed writer leaves them
    auto a = ZarrArray::open(dir.path("small.zarr/data/action"));
    ASSERT_EQ(a.meta().shape[0], steps);
    a.set_shape({steps + 20, 2}, false);
    std::vector<float> junk(size_t(a.meta().chunk_elements()), -1e9f);
    for (int64_t c = steps / 16; c < (steps + 20 + 15) / 16; ++c) {
      std::vector<uint8_t> chunk(a.meta().chunk_bytes());
      a.read_chunk({c, 0}, chunk.data());
      for (int64_t r = 0; r < 16; ++r)
        if (c * 16 + r >= steps) std::memcpy(chunk.data() + r * 8, junk.data(), 8);
      a.write_chunk({c, 0}, chunk.data(), false);
    }
    ASSERT_EQ(EpisodeStore::open(dir.path("small.zarr"))->num_steps(), steps);
  }

  nlohmann::json manifest;
  manifest["stores"] = {write_store_facts(dir, "synth.zarr", 2), write_store_facts(dir, "small.zarr", 3)};

  const std::vector<std::string> synth_keys = {"observation.images.agentview",
                                               "observation.images.eye_in_hand",
                                               "observation.state.joint",
                                               "observation.state.gripper",
                                               "action",
                                               "frame_index",
                                               "timestamp"};
  const std::vector<std::string> small_keys = {"observation.images.cam", "observation.state", "action",
                                               "episode_index"};
  std::vector<Case> cases = {
      {"synth.zarr", synth_keys, WindowSpec{10, 0, 9}, {}},  // training's windows (C = 10)
      {"synth.zarr", {"action", "observation.images.agentview"}, WindowSpec{4, 2, 1}, {3, 1}},
      {"small.zarr", small_keys, WindowSpec{10, 0, 9}, {}},
      {"small.zarr", small_keys, WindowSpec{10, 0, -1}, {0, 2, 3, 4, 5}},  // the train set; -1 = length - 1
      {"small.zarr", small_keys, WindowSpec{5, 4, 4}, {5, 0, 2}},          // an order other than the store's
      {"small.zarr", small_keys, WindowSpec{3, 2, 0}, {}},                 // short episodes have no windows
      {"small.zarr", {"action"}, WindowSpec{1, 0, 0}, {}},
  };

#ifdef OMLA_TEST_FEATURE_CACHE
  // a complete cache (tokens float16, f_ve float32) and one that covers only two episodes
  {
    constexpr int64_t kTokens = 2, kEmbed = 3, kF = 4;
    std::vector<float> tokens, f_ve;
    for (int64_t r = 0; r < steps; ++r) {
      for (int64_t c = 0; c < kTokens * kEmbed; ++c) tokens.push_back(float(r) + 0.125f * float(c));
      for (int64_t c = 0; c < kF; ++c) f_ve.push_back(float(r) * 0.01f - float(c));
    }
    const std::string small = dir.path("small.zarr");
    features::testing::write_cache_header(small, "enc", kTokens, kEmbed, kF);
    features::testing::write_cache_array(small, "enc", "tokens", tokens, steps, {kTokens, kEmbed}, true);
    features::testing::write_cache_array(small, "enc", "f_ve", f_ve, steps, {kF}, false);
    features::testing::write_cache_header(small, "partial", kTokens, kEmbed, kF, 2);
    features::testing::write_cache_array(small, "partial", "tokens", tokens, steps, {kTokens, kEmbed}, true);
    features::testing::write_cache_array(small, "partial", "f_ve", f_ve, steps, {kF}, false);
    auto store = EpisodeStore::open(small);
    auto c = features::open_cache(*store, "enc");
    EXPECT_THROW(features::open_cache(*store, "partial"), Error);
    EXPECT_THROW(features::open_cache(*store, ""), Error);  // two caches: one must be chosen
    auto t = features::read_cache_rows(*store, c, "tokens", 0, steps);
    auto v = features::read_cache_rows(*store, c, "f_ve", 0, steps);
    write_file_atomic(dir.path("enc.tokens.raw"), t.data(), t.size() * sizeof(float), false);
    write_file_atomic(dir.path("enc.f_ve.raw"), v.data(), v.size() * sizeof(float), false);
    manifest["feature_cache"] = {{"store", "small.zarr"},
                                 {"encoder_id", "enc"},
                                 {"stale", "partial"},
                                 {"frame_tokens", kTokens},
                                 {"embed", kEmbed},
                                 {"visual_dim", kF},
                                 {"episodes_done", c.episodes_done},
                                 {"tokens", "enc.tokens.raw"},
                                 {"f_ve", "enc.f_ve.raw"}};
    // the cache's rows window like the store's (training reads token windows)
    cases.push_back({"small.zarr", {"features/enc/tokens", "features/enc/f_ve", "action"}, WindowSpec{10, 0, 9}, {}});
  }
#endif

  manifest["cases"] = nlohmann::json::array();
  for (size_t k = 0; k < cases.size(); ++k) manifest["cases"].push_back(write_case(dir, cases[k], int(k)));
  write_file_atomic(dir.path("expected.json"), manifest.dump(1), false);

  std::string cmd = "/usr/bin/python3 " + kCheck + " " + dir.path() + " " + dir.path("expected.json");
  EXPECT_EQ(std::system(cmd.c_str()), 0) << "python/omla_store.py disagrees with the C++ reader (see its output above)";
}

}  // namespace omla::formats

namespace omla::formats {

// a chunk deleted or truncated after its commit is an error in Python as in C++, not fill values: both check
// the chunk manifest (.omla-chunks)
TEST(WindowSamplerPy, PythonRefusesADeletedOrTruncatedChunkLikeTheCppReader) {
  if (!python_has_zarr())
    GTEST_SKIP() << "/usr/bin/python3 with numpy and zarr is needed (apt-get install python3-zarr)";
  namespace fs = std::filesystem;
  ScratchDir dir("store_py_manifest");
  SyntheticStoreOptions o;
  o.episodes = 2;
  o.steps = 30;
  o.image_size = 64;  // 21 frames a chunk: the first image chunk is complete
  write_synthetic_store(dir.path("missing.zarr"), o, false);
  fs::copy(dir.path("missing.zarr"), dir.path("cut.zarr"), fs::copy_options::recursive);
  const std::string images = "data/observation.images.agentview";
  auto manifest = ChunkManifest::read(dir.path("cut.zarr/" + images));
  ASSERT_TRUE(manifest && manifest->complete() >= 1);
  fs::remove(dir.path("missing.zarr/data/action/0.0"));
  fs::resize_file(dir.path("cut.zarr/" + images + "/0.0.0.0"), 10);
  const std::vector<std::pair<std::string, std::vector<std::string>>> damaged = {
      {"missing.zarr", {"data/action/0.0", "chunk file is missing, but a commit wrote it"}},
      {"cut.zarr", {images + "/0.0.0.0", "chunk file has 10 bytes, but the commit wrote"}},
  };
  nlohmann::json expected;
  for (const auto& [store, needles] : damaged) {
    // the C++ reader's words, which the Python reader must give too
    auto s = EpisodeStore::open(dir.path(store));
    const std::string key = store == "missing.zarr" ? "action" : "observation.images.agentview";
    test::expect_error([&] { (void)s->array(key).chunk(0); }, {needles[0], needles[1]});
    expected["damaged"].push_back({{"store", store}, {"needles", needles}});
  }
  write_file_atomic(dir.path("expected.json"), expected.dump(1), false);
  std::string cmd = "/usr/bin/python3 " + kCheck + " " + dir.path() + " " + dir.path("expected.json");
  EXPECT_EQ(std::system(cmd.c_str()), 0) << "python/omla_store.py reads a damaged store (see its output above)";
}

}  // namespace omla::formats
