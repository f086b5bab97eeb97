#include "ingest/hdf5_file.h"

#include <gtest/gtest.h>
#include <signal.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <future>
#include <sstream>
#include <thread>

#include "record/libero_synth.h"
#include "test_util.h"

namespace omla::ingest {
namespace {

using test::TempDir;

// Kills this process's children (forked readers stuck in libhdf5 would hold the test's output pipe open).
void kill_children() {
  for (const auto& entry : std::filesystem::directory_iterator("/proc")) {
    std::ifstream stat(entry.path() / "stat");
    std::string line;
    if (!std::getline(stat, line)) continue;
    // the fields after the parenthesised command: state, then the parent's pid
    std::istringstream rest(line.substr(line.rfind(')') + 1));
    char state = 0;
    pid_t parent = 0;
    if (rest >> state >> parent && parent == ::getpid())
      ::kill(pid_t(std::atoi(entry.path().filename().c_str())), SIGKILL);
  }
}

TEST(H5File, ReadsTheAttributesAndDatasetsOfALiberoFile) {
  TempDir dir("h5file");
  record::SynthLiberoOptions o;
  o.instruction = "pick up the red cube";
  record::write_synthetic_libero_file(dir / "f.hdf5", o);
  H5File f(dir / "f.hdf5");
  EXPECT_TRUE(f.is_group("data"));
  EXPECT_EQ(f.children("data").size(), 3u);
  EXPECT_EQ(f.shape("data/demo_0/actions"), (std::vector<int64_t>{20, 7}));
  EXPECT_EQ(f.read<float>("data/demo_0/actions").size(), 140u);
  auto info = f.string_attr("data", "problem_info");
  ASSERT_TRUE(info.has_value());
  EXPECT_NE(info->find("pick up the red cube"), std::string::npos) << *info;
  EXPECT_FALSE(f.string_attr("data", "no_such_attribute").has_value());
}

// attrs_json forks a child to read attributes; a fork while another thread is inside libhdf5 (serial in
// Debian) left the child waiting forever (CI: LiberoIngest.TwoRunsCreatingOneStoreLoseNothing hung). Two
// threads, one forking and one reading, must finish; a hang fails the test instead of stalling ctest.
TEST(H5File, AThreadReadingBesideAForkingOneNeverHangs) {
  TempDir dir("h5file-fork");
  record::write_synthetic_libero_file(dir / "a.hdf5", record::SynthLiberoOptions{});
  record::write_synthetic_libero_file(dir / "b.hdf5", record::SynthLiberoOptions{});
  auto work = std::async(std::launch::async, [&] {
    H5File a(dir / "a.hdf5"), b(dir / "b.hdf5");
    std::thread reader([&] {
      for (int i = 0; i < 400; ++i) {
        EXPECT_EQ(b.read<float>("data/demo_1/actions").size(), 140u);
        EXPECT_TRUE(b.exists("data/demo_2/obs/agentview_rgb"));
      }
    });
    for (int i = 0; i < 100; ++i) EXPECT_NE(a.attrs_json("data").find("problem_info"), std::string::npos);
    reader.join();
  });
  if (work.wait_for(std::chrono::seconds(120)) != std::future_status::ready) {
    std::fprintf(stderr, "attrs_json beside a reading thread hung for 120 s (a fork inside libhdf5)\n");
    kill_children();
    std::_Exit(1);  // the hung threads cannot be joined
  }
  work.get();
}

}  // namespace
}  // namespace omla::ingest
