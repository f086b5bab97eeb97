// Run folders: one run at a time, and another run's settings are an error naming them (issue 15, defects 7, 8).
#include "core/run_folder.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>

#include "core/check.h"
#include "core/file_io.h"
#include "tests/expect_error.h"

namespace omla {

namespace fs = std::filesystem;
using omla::test::expect_error;

namespace {
struct Scratch {
  fs::path dir = fs::temp_directory_path() / ("omla_run_folder_" + std::to_string(::getpid()));
  Scratch() {
    fs::remove_all(dir);
    fs::create_directories(dir);
  }
  ~Scratch() { fs::remove_all(dir); }
  std::string operator/(const std::string& n) const { return (dir / n).string(); }
};
const std::vector<std::string> kMayChange = {"threads"};
}  // namespace

TEST(RunFolder, AnotherRunsSettingsAreAnErrorNamingThem) {
  Scratch s;
  const std::string run = s / "base.run";
  { RunFolder f(run, "config.toml", "# omla pretrain\nsteps=20\nlr=0.001\nthreads=1\n", false, kMayChange); }
  write_file_atomic(run + "/state.pt", std::string("state"));  // the run wrote something: its settings bind
  // the same settings resume; a setting that may change does not matter
  {
    RunFolder f(run, "config.toml", "# omla pretrain\nsteps=20\nlr=0.001\nthreads=4\n", false, kMayChange);
    EXPECT_TRUE(f.resumed());
  }
  expect_error([&] { RunFolder f(run, "config.toml", "steps=30\nlr=0.01\nthreads=1\n", false, kMayChange); },
               {run, "--steps 20 there, 30 here", "--lr 0.001 there, 0.01 here", "--overwrite"});
  // the folder still describes its run
  EXPECT_NE(read_text_file(run + "/config.toml").find("steps=20"), std::string::npos);
  // --overwrite starts afresh, with the outputs named beside the folder
  write_file_atomic(s / "base.safetensors", std::string("old base"));
  {
    RunFolder f(run, "config.toml", "steps=30\nlr=0.01\n", true, kMayChange, {s / "base.safetensors"});
    EXPECT_FALSE(f.resumed());
  }
  EXPECT_FALSE(path_exists(run + "/state.pt"));
  EXPECT_FALSE(path_exists(s / "base.safetensors"));
  EXPECT_NE(read_text_file(run + "/config.toml").find("steps=30"), std::string::npos);
}

TEST(RunFolder, ARunThatWroteNothingBindsNothing) {
  Scratch s;
  { RunFolder f(s / "run", "config.toml", "shift=100000\n", false, kMayChange); }  // failed on its flags
  RunFolder again(s / "run", "config.toml", "shift=4\n", false, kMayChange);
  EXPECT_FALSE(again.resumed());
  EXPECT_EQ(read_text_file(s / "run/config.toml"), "shift=4\n");
}

TEST(RunFolder, OneRunAtATime) {
  Scratch s;
  RunFolder first(s / "run", "config.toml", "steps=1\n", false, kMayChange);
  expect_error([&] { RunFolder second(s / "run", "config.toml", "steps=1\n", false, kMayChange); },
               {"another run is writing to this run folder", s / "run"});
  write_file_atomic(s / "file", std::string("x"));
  expect_error([&] { RunFolder f(s / "file", "config.toml", "steps=1\n", false, kMayChange); }, {"is a file"});
}

TEST(CheckCanCreate, NamesThePathAndWhy) {
  Scratch s;
  write_file_atomic(s / "file", std::string("x"));
  expect_error([&] { check_can_create(s / "file/out", "the store"); }, {"cannot create the store", "is a file, not a folder", s / "file/out"});
  expect_error([&] { check_can_create(s / std::string(300, 'n'), "the store"); }, {"300 characters", "at most"});
  expect_error([&] { check_can_create("", "the store"); }, {"the path is empty"});
  check_can_create(s / "new/deeper/out", "the store");  // missing parents are created later: fine
}

}  // namespace omla
