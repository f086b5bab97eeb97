#include "ingest/libero_ingest.h"

#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <thread>

#include "core/file_io.h"
#include "core/sha256.h"
#include "formats/episode_store.h"
#include "record/libero_synth.h"
#include "test_util.h"

namespace omla::ingest {
namespace {

using test::expect_error;
using test::TempDir;

record::SynthLiberoOptions small(const std::string& instruction, uint64_t seed = 1) {
  record::SynthLiberoOptions o;
  o.demos = 3;
  o.steps = 20;
  o.image_size = 32;
  o.instruction = instruction;
  o.seed = seed;
  return o;
}

TEST(LiberoIngest, SuiteFolderBecomesEpisodesTasksAndMetadata) {
  TempDir dir("libero");
  std::filesystem::create_directories(dir / "suite");
  record::write_synthetic_libero_file(dir / "suite/b_task_demo.hdf5", small("put the bowl on the plate"));
  record::write_synthetic_libero_file(dir / "suite/a_task_demo.hdf5", small("open the drawer", 2));
  LiberoOptions o;
  o.order = {"b_task"};  // a user-given order: b first, then the rest by name
  IngestReport r = ingest_libero({dir / "suite"}, dir / "store", o);
  EXPECT_EQ(r.episodes, 6);
  EXPECT_EQ(r.steps, 120);
  auto s = formats::EpisodeStore::open(dir / "store");
  ASSERT_EQ(s->num_episodes(), 6);
  ASSERT_EQ(s->tasks().size(), 2u);
  EXPECT_EQ(s->tasks()[0], "put the bowl on the plate");
  EXPECT_EQ(s->tasks()[1], "open the drawer");
  EXPECT_EQ(s->episode_task(4), 1);
  for (const char* k :
       {"observation.images.agentview", "observation.images.eye_in_hand", "observation.state.joint",
        "observation.state.gripper", "observation.state.ee", "observation.state.ee_pos", "action", "reward", "done"})
    EXPECT_NE(s->spec().find(k), nullptr) << k;
  EXPECT_EQ(s->spec().find("sim_state"), nullptr);
  EXPECT_EQ(s->spec().find("observation.images.agentview")->shape, (std::vector<int64_t>{32, 32, 3}));
  // flipped upright: the marker of the scene's top-left corner is in the first rows
  auto img = s->array("observation.images.agentview").read_all_as<uint8_t>();
  EXPECT_EQ(img[0], 255);
  EXPECT_NE(img[size_t(31 * 32 * 3)], 255);  // last row, first pixel
  auto done = s->array("done").read_all_as<uint8_t>();
  EXPECT_EQ(done[19], 1);
  EXPECT_EQ(done[18], 0);
  auto joint = s->array("observation.state.joint").read_all_as<float>();
  EXPECT_EQ(joint.size(), 120u * 7);
  auto& meta = s->attrs()["metadata"];
  EXPECT_EQ(meta["images"]["flipped_on_ingest"], true);
  EXPECT_EQ(meta["images"]["convention"], "upright");
  EXPECT_EQ(meta["images"]["source_convention"], "opengl");
  ASSERT_EQ(meta["libero"]["files"].size(), 2u);
  auto& src = s->attrs()["sources"];
  ASSERT_EQ(src.size(), 2u);
  EXPECT_EQ(src[0]["converter"], "omla ingest libero");
  EXPECT_EQ(src[0]["attrs"]["problem_info"]["language_instruction"], "put the bowl on the plate");
  EXPECT_EQ(src[0]["attrs"]["env_args"]["env_kwargs"]["control_freq"], 20);
  EXPECT_NE(src[0]["attrs"]["bddl_file_content"].get<std::string>().find("define"), std::string::npos);
  EXPECT_EQ(src[0]["sha256"].get<std::string>().size(), 64u);
}

TEST(LiberoIngest, RerunAddsNothingAndANewFileAppendsOnlyItsEpisodes) {
  TempDir dir("libero-rerun");
  record::write_synthetic_libero_file(dir / "t1_demo.hdf5", small("task one"));
  LiberoOptions o;
  ingest_libero({dir / "t1_demo.hdf5"}, dir / "store", o);
  IngestReport again = ingest_libero({dir / "t1_demo.hdf5"}, dir / "store", o);
  EXPECT_EQ(again.episodes, 0);
  ASSERT_EQ(again.files.size(), 1u);
  EXPECT_TRUE(again.files[0].skipped);
  record::write_synthetic_libero_file(dir / "t2_demo.hdf5", small("task two", 5));
  IngestReport more = ingest_libero({dir / "t1_demo.hdf5", dir / "t2_demo.hdf5"}, dir / "store", o);
  EXPECT_EQ(more.episodes, 3);
  auto s = formats::EpisodeStore::open(dir / "store");
  EXPECT_EQ(s->num_episodes(), 6);
  EXPECT_EQ(s->tasks().size(), 2u);
}

// a suite's files often share one size: each source keeps the hash of its first MiB, which tells such files apart
// before their whole hash is known; a re-run is still found, in a store written before that field too
TEST(LiberoIngest, FilesOfOneSizeAreToldApartAndReRunsStillSkip) {
  TempDir dir("libero-same-size");
  const std::string a = dir / "a_demo.hdf5", b = dir / "b_demo.hdf5", c = dir / "c_demo.hdf5";
  record::write_synthetic_libero_file(a, small("task a", 1));
  record::write_synthetic_libero_file(b, small("task b", 2));
  record::write_synthetic_libero_file(c, small("task c", 3));
  ASSERT_EQ(file_size(a), file_size(b));
  ASSERT_EQ(file_size(a), file_size(c));
  EXPECT_EQ(ingest_libero({a, b}, dir / "store", {}).episodes, 6);
  auto attrs_of = [&] { return nlohmann::json::parse(read_text_file(dir / "store/.zattrs")); };
  auto sources = attrs_of()["omla"]["sources"];
  ASSERT_EQ(sources.size(), 2u);
  EXPECT_EQ(sources[0]["sha256_head"], sha256_file(a, 1 << 20));
  EXPECT_EQ(sources[1]["sha256_head"], sha256_file(b, 1 << 20));
  EXPECT_NE(sources[0]["sha256_head"], sources[1]["sha256_head"]);
  IngestReport again = ingest_libero({b, a}, dir / "store", {});
  EXPECT_EQ(again.episodes, 0);
  ASSERT_EQ(again.files.size(), 2u);
  EXPECT_TRUE(again.files[0].skipped && again.files[1].skipped);
  // a store of an older omla: sources without the field; the size alone sends the file to the whole hash
  auto attrs = attrs_of();
  for (auto& src : attrs["omla"]["sources"]) src.erase("sha256_head");
  write_file_atomic(dir / "store/.zattrs", attrs.dump());
  IngestReport old = ingest_libero({a, c}, dir / "store", {});
  ASSERT_EQ(old.files.size(), 2u);
  EXPECT_TRUE(old.files[0].skipped);
  EXPECT_FALSE(old.files[1].skipped);
  EXPECT_EQ(old.episodes, 3);
  EXPECT_EQ(formats::EpisodeStore::open(dir / "store")->num_episodes(), 9);
}

TEST(LiberoIngest, KeepConventionResizeSelectAndFallbackInstruction) {
  TempDir dir("libero-opts");
  auto so = small("");
  so.depth = true;
  record::write_synthetic_libero_file(dir / "KITCHEN_SCENE3_turn_on_the_stove_demo.hdf5", so);
  LiberoOptions o;
  o.keep_convention = true;
  o.image_size = 16;
  o.demos = "0,2";
  o.keys = {"observation.images.agentview", "observation.depth.agentview", "action"};
  ingest_libero({dir / "KITCHEN_SCENE3_turn_on_the_stove_demo.hdf5"}, dir / "store", o);
  auto s = formats::EpisodeStore::open(dir / "store");
  EXPECT_EQ(s->num_episodes(), 2);
  EXPECT_EQ(s->tasks()[0], "turn on the stove");
  EXPECT_EQ(s->spec().features.size(), 3u);
  EXPECT_EQ(s->spec().find("observation.images.agentview")->shape, (std::vector<int64_t>{16, 16, 3}));
  EXPECT_EQ(s->spec().find("observation.depth.agentview")->shape, (std::vector<int64_t>{16, 16, 1}));
  auto img = s->array("observation.images.agentview").read_all_as<uint8_t>();
  EXPECT_NE(img[0], 255);                    // kept upside down: the marker is at the bottom
  EXPECT_EQ(img[size_t(15 * 16 * 3)], 255);  // area-resized 4x4 white block stays white
  EXPECT_EQ(s->attrs()["metadata"]["images"]["flipped_on_ingest"], false);
  EXPECT_EQ(s->attrs()["sources"][0]["demos"], (nlohmann::json{"demo_0", "demo_2"}));
}

TEST(LiberoIngest, RobomimicMasksBecomeEpisodeSets) {
  TempDir dir("libero-mask");
  auto so = small("lift the cube");
  so.demos = 10;
  so.steps = 5;
  so.robomimic_masks = true;
  record::write_synthetic_libero_file(dir / "lift.hdf5", so);
  ingest_libero({dir / "lift.hdf5"}, dir / "store", {});
  auto s = formats::EpisodeStore::open(dir / "store");
  EXPECT_EQ(s->episode_set("train").size(), 8u);
  EXPECT_EQ(s->episode_set("valid"), (std::vector<int64_t>{4, 9}));
}

TEST(LiberoIngest, BadFilesLeaveTheStoreAsItWas) {
  TempDir dir("libero-bad");
  record::write_synthetic_libero_file(dir / "good_demo.hdf5", small("good"));
  ingest_libero({dir / "good_demo.hdf5"}, dir / "store", {});
  auto so = small("bad");
  so.short_actions_demo = 1;
  record::write_synthetic_libero_file(dir / "libero_task_demo.hdf5", so);
  expect_error([&] { ingest_libero({dir / "libero_task_demo.hdf5"}, dir / "store", {}); },
               {"dataset data/demo_1/actions has 19 rows but obs has 20", "libero_task_demo.hdf5"});
  // truncated and junk files
  auto bytes = read_file(dir / "good_demo.hdf5");
  record::write_synthetic_libero_file(dir / "other_demo.hdf5", small("other", 9));
  auto other = read_file(dir / "other_demo.hdf5");
  write_file_atomic(dir / "cut_demo.hdf5", other.data(), other.size() / 2);
  expect_error([&] { ingest_libero({dir / "cut_demo.hdf5"}, dir / "store", {}); }, {"cut_demo.hdf5"});
  write_file_atomic(dir / "junk_demo.hdf5", std::string(4096, 'x'));
  expect_error([&] { ingest_libero({dir / "junk_demo.hdf5"}, dir / "store", {}); }, {"junk_demo.hdf5", "HDF5"});
  LiberoOptions o;
  o.keys = {"observation.images.frontview"};
  expect_error([&] { ingest_libero({dir / "other_demo.hdf5"}, dir / "store", o); },
               {"other_demo.hdf5", "observation.images.frontview"});
  auto s = formats::EpisodeStore::open(dir / "store");
  EXPECT_EQ(s->num_episodes(), 3);
  EXPECT_EQ(s->tasks().size(), 1u);
  EXPECT_EQ(s->attrs()["sources"].size(), 1u);
  // and the store still accepts good files afterwards
  EXPECT_EQ(ingest_libero({dir / "other_demo.hdf5"}, dir / "store", {}).episodes, 3);
  // a bad first file into a new store leaves no store behind
  expect_error([&] { ingest_libero({dir / "libero_task_demo.hdf5"}, dir / "fresh", {}); }, {"libero_task_demo.hdf5"});
  EXPECT_FALSE(std::filesystem::exists(dir / "fresh"));
}

}  // namespace
}  // namespace omla::ingest

namespace omla::ingest {
namespace {

// issue 15, defect 3: a column the first demo lacks is an error, not dropped for every demo
TEST(LiberoIngest, EveryDemoNeedsTheSameColumns) {
  TempDir dir("libero-columns");
  auto so = small("no actions first");
  so.no_actions_demo = 0;
  record::write_synthetic_libero_file(dir / "first_demo.hdf5", so);
  expect_error([&] { ingest_libero({dir / "first_demo.hdf5"}, dir / "store", {}); },
               {"first_demo.hdf5", "data/demo_0 has no actions but data/demo_1 has"});
  EXPECT_FALSE(std::filesystem::exists(dir / "store"));
  so.no_actions_demo = 2;  // a later demo: the same rule
  record::write_synthetic_libero_file(dir / "later_demo.hdf5", so);
  expect_error([&] { ingest_libero({dir / "later_demo.hdf5"}, dir / "store", {}); },
               {"later_demo.hdf5", "data/demo_2/actions is missing"});
}

// defect 4: NaN/Inf or garbage in low-dim data is an error naming file, demo, column and step, or with
// --skip-bad-demos a demo left out and reported
TEST(LiberoIngest, NonFiniteOrAbsurdValuesAreNamedOrSkipped) {
  TempDir dir("libero-nan");
  auto so = small("nan actions");
  so.bad_action_demo = 1;
  so.bad_action = std::nan("");
  record::write_synthetic_libero_file(dir / "nan_demo.hdf5", so);
  expect_error([&] { ingest_libero({dir / "nan_demo.hdf5"}, dir / "store", {}); },
               {"nan_demo.hdf5", "data/demo_1/actions step 2 element 3 is nan", "--skip-bad-demos"});
  so.bad_action = 3.5e37;
  record::write_synthetic_libero_file(dir / "huge_demo.hdf5", so);
  expect_error([&] { ingest_libero({dir / "huge_demo.hdf5"}, dir / "store", {}); },
               {"huge_demo.hdf5", "data/demo_1/actions step 2 element 3 is 3.5e+37, beyond --max-abs 1e+06"});
  EXPECT_FALSE(std::filesystem::exists(dir / "store"));
  LiberoOptions skip;
  skip.skip_bad_demos = true;
  auto r = ingest_libero({dir / "nan_demo.hdf5"}, dir / "store", skip);
  EXPECT_EQ(r.episodes, 2);
  ASSERT_EQ(r.files.size(), 1u);
  ASSERT_EQ(r.files[0].bad_demos.size(), 1u);
  EXPECT_NE(r.files[0].bad_demos[0].find("data/demo_1/actions step 2"), std::string::npos);
  auto action = formats::EpisodeStore::open(dir / "store")->array("action").read_all_as<float>();
  for (float v : action) ASSERT_TRUE(std::isfinite(v));
  LiberoOptions unlimited;
  unlimited.max_abs = 0;  // no magnitude limit: the large value is data
  EXPECT_EQ(ingest_libero({dir / "huge_demo.hdf5"}, dir / "store2", unlimited).episodes, 3);
}

// defect 11: a file name that JSON cannot hold is named, not a library message
TEST(LiberoIngest, AFileNameThatIsNotUtf8IsNamed) {
  TempDir dir("libero-utf8");
  const std::string bad = dir / std::string("caf\xe9_demo.hdf5");
  record::write_synthetic_libero_file(bad, small("cafe"));
  expect_error([&] { ingest_libero({bad}, dir / "store", {}); }, {"not valid UTF-8", "rename it"});
}

// defect 2: two runs creating the same new store at once: both files end up in it, or one run fails loudly
TEST(LiberoIngest, TwoRunsCreatingOneStoreLoseNothing) {
  TempDir dir("libero-race");
  record::write_synthetic_libero_file(dir / "a_demo.hdf5", small("task a", 1));
  record::write_synthetic_libero_file(dir / "b_demo.hdf5", small("task b", 2));
  for (int attempt = 0; attempt < 4; ++attempt) {
    const std::string out = dir / ("store" + std::to_string(attempt));
    std::atomic<int> ok{0};
    auto run = [&](const std::string& file) {
      try {
        ingest_libero({file}, out, {});
        ++ok;
      } catch (const Error& e) {
        EXPECT_NE(e.message().find("another process is writing to this store"), std::string::npos) << e.message();
      }
    };
    std::thread a(run, dir / "a_demo.hdf5"), b(run, dir / "b_demo.hdf5");
    a.join();
    b.join();
    ASSERT_GE(ok.load(), 1);
    EXPECT_EQ(formats::EpisodeStore::open(out)->num_episodes(), 3 * ok.load()) << "attempt " << attempt;
  }
}

// Every file of a store under `root`, by path relative to it.
std::map<std::string, std::vector<uint8_t>> store_files(const std::string& root) {
  std::map<std::string, std::vector<uint8_t>> files;
  for (auto& e : std::filesystem::recursive_directory_iterator(root))
    if (e.is_regular_file()) files[std::filesystem::relative(e.path(), root).string()] = read_file(e.path().string());
  return files;
}

TEST(LiberoIngest, OneAndTwoThreadsWriteByteIdenticalStores) {
  TempDir dir("threads");
  // 200 steps of 32x32 images: whole chunks straight from a demo, chunks spanning two demos and a partly filled tail
  for (int task = 0; task < 2; ++task) {
    record::SynthLiberoOptions so = small("task " + std::to_string(task), uint64_t(task + 3));
    so.steps = 200;
    record::write_synthetic_libero_file(dir / ("t" + std::to_string(task) + "_demo.hdf5"), so);
  }
  std::map<std::string, std::vector<uint8_t>> stores[2];
  for (int threads : {1, 2}) {
    LiberoOptions o;
    o.threads = threads;
    const std::string out = dir / ("store-" + std::to_string(threads));
    ingest_libero({dir / "t0_demo.hdf5", dir / "t1_demo.hdf5"}, out, o);
    stores[threads - 1] = store_files(out);
  }
  ASSERT_EQ(stores[0].size(), stores[1].size());
  size_t chunks = 0;
  for (auto& [path, bytes] : stores[0]) {
    ASSERT_TRUE(stores[1].count(path)) << path;
    if (path == ".zattrs") continue;  // the creation time differs; compared below without it
    EXPECT_TRUE(bytes == stores[1][path]) << path << " differs between 1 and 2 threads";
    chunks += path.rfind("data/", 0) == 0;
  }
  EXPECT_GT(chunks, 20u);
  auto attrs = [&](int i) {
    auto j = nlohmann::json::parse(std::string(stores[i][".zattrs"].begin(), stores[i][".zattrs"].end()));
    j["omla"].erase("created");
    return j;
  };
  EXPECT_EQ(attrs(0), attrs(1));
}

}  // namespace
}  // namespace omla::ingest
