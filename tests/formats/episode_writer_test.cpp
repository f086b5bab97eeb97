#include "formats/episode_writer.h"

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <thread>

#include "core/check.h"
#include "core/file_io.h"
#include "formats/episode_store.h"
#include "tests/formats/test_util.h"

namespace omla::formats {

using testing::append_episode;
using testing::make_episode;
using testing::ScratchDir;
using testing::small_spec;

namespace {

// Checks every committed episode of the store against make_episode's contents.
void expect_store_contents(const EpisodeStore& store, const std::vector<int64_t>& lengths) {
  ASSERT_EQ(store.num_episodes(), int64_t(lengths.size()));
  for (int64_t e = 0; e < store.num_episodes(); ++e) {
    int64_t T = store.episode_length(e);
    ASSERT_EQ(T, lengths[size_t(e)]) << e;
    auto want = make_episode(e, T);
    std::vector<uint8_t> image(size_t(T * 192));
    std::vector<float> state(size_t(T * 3)), action(size_t(T * 2));
    store.array("observation.images.cam").read_rows(store.episode_start(e), T, image.data());
    store.array("observation.state").read_rows(store.episode_start(e), T, state.data());
    store.array("action").copy_rows(store.episode_start(e), T, reinterpret_cast<uint8_t*>(action.data()));
    ASSERT_EQ(image, want.image) << "episode " << e;
    ASSERT_EQ(state, want.state) << "episode " << e;
    ASSERT_EQ(action, want.action) << "episode " << e;
    std::vector<int64_t> index(static_cast<size_t>(T)), frame(static_cast<size_t>(T));
    store.array("episode_index").read_rows(store.episode_start(e), T, index.data());
    store.array("frame_index").read_rows(store.episode_start(e), T, frame.data());
    for (int64_t t = 0; t < T; ++t) {
      ASSERT_EQ(index[size_t(t)], e);
      ASSERT_EQ(frame[size_t(t)], t);
    }
  }
}

}  // namespace

TEST(EpisodeWriter, EpisodesBecomeVisibleOnlyAtCommit) {
  ScratchDir dir("writer_commit");
  std::string path = dir.path("s.zarr");
  auto w = EpisodeWriter::create(path, small_spec());
  int64_t task = w->add_task("pick up the red cube");
  append_episode(*w, 0, 13, task);
  w->commit();
  append_episode(*w, 1, 9, task);
  auto reader = EpisodeStore::open(path);
  EXPECT_EQ(reader->num_episodes(), 1);  // the pending episode is invisible
  w->commit();
  EXPECT_EQ(reader->num_episodes(), 1);  // a reader sees a new commit after refresh
  reader->refresh();
  expect_store_contents(*reader, {13, 9});
  EXPECT_EQ(reader->tasks(), std::vector<std::string>({"pick up the red cube"}));
  EXPECT_EQ(reader->row(1, 4), 17);
  EXPECT_THROW(reader->row(1, 9), Error);
  EXPECT_THROW(reader->row(2, 0), Error);
}

TEST(EpisodeWriter, RollbackForgetsEpisodesTasksAndSources) {
  ScratchDir dir("writer_rollback");
  std::string path = dir.path("s.zarr");
  auto w = EpisodeWriter::create(path, small_spec());
  int64_t t0 = w->add_task("task a");
  append_episode(*w, 0, 10, t0);
  w->commit();
  int64_t t1 = w->add_task("task b");
  int64_t src = w->add_source({{"path", "b.hdf5"}, {"sha256", "abc"}});
  auto b = make_episode(1, 30);
  EpisodeData ep(30);
  ep.task = t1;
  ep.source = src;
  ep.set("observation.images.cam", b.image);
  ep.set("observation.state", b.state);
  ep.set("action", b.action);
  w->append(ep);
  EXPECT_TRUE(w->find_source("abc").has_value());
  w->rollback();
  EXPECT_FALSE(w->find_source("abc").has_value());
  EXPECT_EQ(w->tasks().size(), 1u);
  append_episode(*w, 1, 7, t0);
  w->commit();
  auto r = EpisodeStore::open(path);
  expect_store_contents(*r, {10, 7});
}

TEST(EpisodeWriter, ReopenAppendsAndKeepsSources) {
  ScratchDir dir("writer_reopen");
  std::string path = dir.path("s.zarr");
  {
    auto w = EpisodeWriter::create(path, small_spec("zstd"));
    int64_t task = w->add_task("task a");
    int64_t src = w->add_source({{"path", "a.hdf5"}, {"sha256", "h1"}});
    for (int e = 0; e < 3; ++e) {
      auto b = make_episode(e, 5 + e);
      EpisodeData ep(5 + e);
      ep.task = task;
      ep.source = src;
      ep.set("observation.images.cam", b.image);
      ep.set("observation.state", b.state);
      ep.set("action", b.action);
      w->append(ep);
    }
    w->add_to_episode_set("train", 0);
    w->add_to_episode_set("valid", 2);
    w->set_metadata("ingest", {{"note", "kept"}});
    w->commit();
  }
  {
    auto w = EpisodeWriter::open_or_create(path, small_spec("zstd"));
    EXPECT_EQ(w->committed_episodes(), 3);
    EXPECT_EQ(*w->find_source("h1"), 0);
    EXPECT_EQ(w->metadata("ingest")["note"], "kept");
    append_episode(*w, 3, 40, w->add_task("task b"));
    w->commit();
  }
  auto r = EpisodeStore::open(path);
  expect_store_contents(*r, {5, 6, 7, 40});
  EXPECT_EQ(r->episode_set("train"), std::vector<int64_t>({0}));
  EXPECT_EQ(r->episode_set("valid"), std::vector<int64_t>({2}));
  EXPECT_EQ(r->episodes_of_task(1), std::vector<int64_t>({3}));
  EXPECT_EQ(r->episode_source(1), 0);
  EXPECT_EQ(r->episode_source(3), -1);
  auto sources = r->attrs()["sources"];
  ASSERT_EQ(sources.size(), 1u);
  EXPECT_EQ(sources[0]["episodes"], nlohmann::json({0, 3}));
}

TEST(EpisodeWriter, BadEpisodesAreRejectedBeforeAnythingIsWritten) {
  ScratchDir dir("writer_bad");
  std::string path = dir.path("s.zarr");
  auto w = EpisodeWriter::create(path, small_spec());
  int64_t task = w->add_task("t");
  auto b = make_episode(0, 10);
  auto expect_subject = [&](EpisodeData& ep, const std::string& subject) {
    try {
      w->append(ep);
      ADD_FAILURE() << "expected an error about " << subject;
    } catch (const Error& e) {
      EXPECT_EQ(e.subject(), subject) << e.message();
    }
  };
  EpisodeData missing(10);
  missing.task = task;
  missing.set("observation.images.cam", b.image);
  missing.set("observation.state", b.state);
  expect_subject(missing, "action");
  EpisodeData short_state(10);
  short_state.task = task;
  short_state.set("observation.images.cam", b.image);
  short_state.set("observation.state", b.state.data(), 9 * 3 * 4);
  short_state.set("action", b.action);
  expect_subject(short_state, "observation.state");
  EpisodeData unknown(10);
  unknown.task = task;
  unknown.set("observation.images.cam", b.image);
  unknown.set("observation.state", b.state);
  unknown.set("action", b.action);
  unknown.set("reward", b.action);
  expect_subject(unknown, "reward");
  EpisodeData no_task(10);
  no_task.set("observation.images.cam", b.image);
  no_task.set("observation.state", b.state);
  no_task.set("action", b.action);
  EXPECT_THROW(w->append(no_task), Error);
  EXPECT_THROW(w->append(EpisodeData(0)), Error);
  EXPECT_EQ(w->pending_episodes(), 0);
  // a second writer is kept out
  EXPECT_THROW(EpisodeWriter::open(path), Error);
  // an existing store is not replaced by accident, nor is another folder
  EXPECT_THROW(EpisodeWriter::create(path, small_spec()), Error);
  make_dirs(dir.path("other"));
  write_file_atomic(dir.path("other/file.txt"), std::string("x"));
  EXPECT_THROW(EpisodeWriter::create(dir.path("other"), small_spec(), true), Error);
  StoreSpec dup = small_spec();
  dup.features.push_back(dup.features[0]);
  EXPECT_THROW(EpisodeWriter::create(dir.path("dup"), dup), Error);
  StoreSpec reserved = small_spec();
  reserved.features.push_back({"frame_index", dtype_i64(), {}, {}});
  EXPECT_THROW(EpisodeWriter::create(dir.path("reserved"), reserved), Error);
}

TEST(EpisodeWriter, MismatchedSpecOnReopenIsAnError) {
  ScratchDir dir("writer_spec");
  std::string path = dir.path("s.zarr");
  { EpisodeWriter::create(path, small_spec()); }
  StoreSpec other = small_spec();
  other.features[1].shape = {4};
  try {
    EpisodeWriter::open_or_create(path, other);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(e.message().find("observation.state"), std::string::npos);
  }
}

TEST(EpisodeWriter, RaggedColumnsStoreVariableRowsPerStep) {
  ScratchDir dir("writer_ragged");
  std::string path = dir.path("s.zarr");
  StoreSpec spec;
  spec.features.push_back({"observation.points", dtype_f32(), {3}, {"x", "y", "z"}, Compressor::zstd(), 8, true});
  auto w = EpisodeWriter::create(path, spec);
  int64_t task = w->add_task("t");
  std::vector<int64_t> counts = {2, 0, 5};
  std::vector<float> points(7 * 3);
  for (size_t i = 0; i < points.size(); ++i) points[i] = float(i);
  EpisodeData ep(3);
  ep.task = task;
  ep.set_ragged("observation.points", points.data(), points.size() * 4, counts);
  w->append(ep);
  w->commit();
  auto r = EpisodeStore::open(path);
  EXPECT_EQ(r->ragged_values("observation.points").rows(), 7);
  auto ends = r->ragged_ends("observation.points").read_all_as<int64_t>();
  EXPECT_EQ(ends, std::vector<int64_t>({2, 2, 7}));
  EXPECT_EQ(r->ragged_values("observation.points").read_all_as<float>(), points);
}

// kill -9 at random moments while a child appends; every reopen finds exactly the committed episodes
TEST(EpisodeWriter, KillNineLeavesTheLastCommitIntact) {
  ScratchDir dir("writer_kill");
  for (int attempt = 0; attempt < 6; ++attempt) {
    std::string path = dir.path("s" + std::to_string(attempt) + ".zarr");
    std::string progress = dir.path("committed" + std::to_string(attempt));
    pid_t pid = fork();
    ASSERT_GE(pid, 0);
    if (pid == 0) {
      try {
        auto w = EpisodeWriter::create(path, small_spec());
        int64_t task = w->add_task("t");
        for (int64_t e = 0;; ++e) {
          append_episode(*w, e, 20 + (e * 13) % 50, task);
          w->commit();
          write_file_atomic(progress, std::to_string(e + 1), false);
        }
      } catch (...) {
        _exit(3);
      }
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5 + 90 * attempt));
    kill(pid, SIGKILL);
    int status = 0;
    waitpid(pid, &status, 0);
    ASSERT_TRUE(WIFSIGNALED(status)) << "child ended on its own";
    std::vector<uint8_t> text;
    int64_t at_least = read_file_if_exists(progress, text) ? std::stoll(std::string(text.begin(), text.end())) : 0;
    // killed while creating: no store at all, never half of one
    if (!path_exists(path)) {
      EXPECT_EQ(at_least, 0);
      continue;
    }
    // the store opens, holds every commit the child reported (maybe one more), and all data matches
    auto r = EpisodeStore::open(path);
    ASSERT_GE(r->num_episodes(), at_least);
    ASSERT_LE(r->num_episodes(), at_least + 1);
    std::vector<int64_t> lengths;
    for (int64_t e = 0; e < r->num_episodes(); ++e) lengths.push_back(20 + (e * 13) % 50);
    expect_store_contents(*r, lengths);
    // a new writer repairs what the killed one left and appends after the last commit
    auto w = EpisodeWriter::open(path);
    int64_t e = w->committed_episodes();
    append_episode(*w, e, 20 + (e * 13) % 50, w->add_task("t"));  // the task is new if killed before the first commit
    w->commit();
    lengths.push_back(20 + (e * 13) % 50);
    auto r2 = EpisodeStore::open(path);
    expect_store_contents(*r2, lengths);
    EXPECT_EQ(r2->array("action").meta().shape[0], r2->num_steps());
  }
}

// a reader refreshing while a writer appends always sees a consistent prefix of the episodes
TEST(EpisodeWriter, ConcurrentReaderSeesConsistentStore) {
  ScratchDir dir("writer_concurrent");
  std::string path = dir.path("s.zarr");
  auto w = EpisodeWriter::create(path, small_spec());
  int64_t task = w->add_task("t");
  append_episode(*w, 0, 11, task);
  w->commit();
  std::atomic<bool> done{false};
  std::atomic<int> checks{0};
  std::thread reader([&] {
    auto r = EpisodeStore::open(path);
    while (!done) {
      r->refresh();
      std::vector<int64_t> lengths;
      for (int64_t e = 0; e < r->num_episodes(); ++e) lengths.push_back(11 + (e * 5) % 17);
      expect_store_contents(*r, lengths);
      checks++;
    }
  });
  for (int64_t e = 1; e < 40; ++e) {
    append_episode(*w, e, 11 + (e * 5) % 17, task);
    w->commit();
  }
  done = true;
  reader.join();
  EXPECT_GT(checks.load(), 0);
}

}  // namespace omla::formats

namespace omla::formats {

namespace {
// names in `dir` that a store being built or replaced leaves beside it
std::vector<std::string> staging_left(const std::string& dir) {
  std::vector<std::string> out;
  for (auto& e : std::filesystem::directory_iterator(dir)) {
    auto n = e.path().filename().string();
    if (n.rfind(".omla-", 0) == 0 || n.find(".creating.") != std::string::npos) out.push_back(n);
  }
  return out;
}
}  // namespace

// two runs creating the same new store at once: both sets end up in it, or one run fails loudly
// (issue 15, defect 2: one writer's episodes were lost)
TEST(EpisodeWriter, TwoWritersCreatingOneStoreLoseNothing) {
  ScratchDir dir("writer_race");
  for (int attempt = 0; attempt < 6; ++attempt) {
    std::string path = dir.path("s" + std::to_string(attempt) + ".zarr");
    std::atomic<int> ok{0}, locked_out{0};
    auto writer = [&](int64_t first) {
      try {
        auto w = EpisodeWriter::open_or_create(path, small_spec());
        int64_t task = w->add_task("task " + std::to_string(first));
        for (int64_t e = first; e < first + 3; ++e) append_episode(*w, e, 5, task);
        w->commit();
        ++ok;
      } catch (const Error& e) {
        EXPECT_NE(e.message().find("another process is writing to this store"), std::string::npos) << e.message();
        ++locked_out;
      }
    };
    std::thread a(writer, 0), b(writer, 3);
    a.join();
    b.join();
    ASSERT_GE(ok.load(), 1);
    auto r = EpisodeStore::open(path);
    EXPECT_EQ(r->num_episodes(), 3 * ok.load()) << "attempt " << attempt << ": " << ok << " writers reported success";
    EXPECT_EQ(ok + locked_out, 2);
  }
  EXPECT_TRUE(staging_left(dir.path()).empty());
}

// a staged store is invisible until finish(); a failed or killed one leaves the old store (defect 9)
TEST(EpisodeWriter, AStagedStoreReplacesTheOldOneOnlyWhenFinished) {
  ScratchDir dir("writer_staged");
  std::string path = dir.path("s.zarr");
  {
    auto w = EpisodeWriter::create(path, small_spec());
    append_episode(*w, 0, 4, w->add_task("old"));
    w->commit();
  }
  {
    auto w = EpisodeWriter::create_staged(path, small_spec(), true);
    int64_t task = w->add_task("new");
    append_episode(*w, 0, 6, task);
    w->commit();
    EXPECT_EQ(EpisodeStore::open(path)->tasks(), std::vector<std::string>{"old"});  // not yet replaced
    // destroyed unfinished (a failed run): the old store stays, nothing is left aside
  }
  EXPECT_EQ(EpisodeStore::open(path)->num_steps(), 4);
  EXPECT_TRUE(staging_left(dir.path()).empty());
  {
    auto w = EpisodeWriter::create_staged(path, small_spec(), true);
    append_episode(*w, 0, 6, w->add_task("new"));
    w->commit();
    w->finish();
    append_episode(*w, 1, 7, w->add_task("new"));  // a normal writer of the store from here on
    w->commit();
  }
  auto r = EpisodeStore::open(path);
  EXPECT_EQ(r->tasks(), std::vector<std::string>{"new"});
  expect_store_contents(*r, {6, 7});
  EXPECT_TRUE(staging_left(dir.path()).empty());
  // killed with -9 while building: the old store is intact and the next create removes what was left
  pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    try {
      auto w = EpisodeWriter::create_staged(path, small_spec(), true);
      int64_t task = w->add_task("killed");
      for (int64_t e = 0;; ++e) {
        append_episode(*w, e, 20, task);
        w->commit();
      }
    } catch (...) {
    }
    _exit(3);
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(150));
  kill(pid, SIGKILL);
  int status = 0;
  waitpid(pid, &status, 0);
  EXPECT_TRUE(WIFSIGNALED(status));
  expect_store_contents(*EpisodeStore::open(path), {6, 7});
  EXPECT_EQ(staging_left(dir.path()).size(), 1u);
  { EpisodeWriter::create(dir.path("other.zarr"), small_spec()); }
  EXPECT_TRUE(staging_left(dir.path()).empty());
}

// a path that cannot be a store is an error naming the user's path and why, leaving nothing behind
// (defects 10 and 14)
TEST(EpisodeWriter, AnUncreatablePathIsNamedAndLeavesNothing) {
  ScratchDir dir("writer_paths");
  auto expect_create_error = [&](const std::string& path, const std::string& what) {
    try {
      EpisodeWriter::create(path, small_spec());
      ADD_FAILURE() << "created " << path;
    } catch (const Error& e) {
      EXPECT_EQ(e.subject(), path);
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
      EXPECT_EQ(std::string(e.what()).find(".omla-new"), std::string::npos) << e.what();
    }
  };
  expect_create_error("", "the path is empty");
  expect_create_error(dir.path(std::string(300, 'x')),
                      "cannot create the store: a name in the path has 300 characters");
  write_file_atomic(dir.path("file"), std::string("x"));
  expect_create_error(dir.path("file/s.zarr"),
                      "cannot create the store: " + dir.path("file") + " is a file, not a folder");
  expect_create_error(dir.path("file/deeper/s.zarr"), "is a file, not a folder");
  // a name just below the limit still works: what is built aside has a short name of its own
  std::string longest = dir.path(std::string(250, 'y'));
  { EpisodeWriter::create(longest, small_spec()); }
  EXPECT_TRUE(path_exists(longest + "/.zgroup"));
  EXPECT_TRUE(staging_left(dir.path()).empty());
}

}  // namespace omla::formats
