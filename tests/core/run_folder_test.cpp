// Run folders: one run at a time, and another run's settings are an error naming them (issue 15, defects 7, 8).
#include "core/run_folder.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>

#include "core/check.h"
#include "core/file_io.h"
#include "tests/expect_error.h"
#include "tests/scratch_dir.h"

namespace omla {

namespace fs = std::filesystem;
using omla::test::expect_error;

namespace {
struct Scratch {
  test::ScratchDir dir{"run_folder"};
  std::string operator/(const std::string& n) const { return dir.path(n); }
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

// a key one side lacks: a recorded setting this run does not have differs (a flag renamed or removed since);
// a setting only here (a flag added since) is fine at its default, and differs when the user set it
TEST(RunFolder, AKeyOnlyOneSideHasIsComparedToo) {
  const std::string there = "# omla adapt\nmethod=\"lora\"\nencoder=\"cache1\"\nthreads=1\n";
  EXPECT_EQ(differing_settings(there, "method=\"lora\"\nfeatures-id=\"cache1\"\n", kMayChange),
            std::vector<std::string>({"--encoder \"cache1\" there, not a setting here"}));
  EXPECT_TRUE(differing_settings(there, "method=\"lora\"\nencoder=\"cache1\"\nhistory=0\n", kMayChange).empty());
  EXPECT_EQ(differing_settings(there, "method=\"lora\"\nencoder=\"cache1\"\nhistory=3\n", kMayChange, {"history"}),
            std::vector<std::string>({"--history not a setting there, 3 here"}));
  // a key that may change may also be missing on either side
  EXPECT_TRUE(differing_settings(there, "method=\"lora\"\nencoder=\"cache1\"\n", kMayChange).empty());
  // through the folder: a recorded key the new settings lack is an error naming it
  Scratch s;
  { RunFolder f(s / "run", "config.toml", there, false, kMayChange); }
  write_file_atomic(s / "run/run.json", std::string("{}"));
  expect_error([&] { RunFolder f(s / "run", "config.toml", "method=\"lora\"\nthreads=1\n", false, kMayChange); },
               {"--encoder \"cache1\" there, not a setting here", "--overwrite"});
  RunFolder resumed(s / "run", "config.toml", std::string(there) + "history=0\n", false, kMayChange);
  EXPECT_TRUE(resumed.resumed());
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
  expect_error([&] { check_can_create(s / "file/out", "the store"); },
               {"cannot create the store", "is a file, not a folder", s / "file/out"});
  expect_error([&] { check_can_create(s / std::string(300, 'n'), "the store"); }, {"300 characters", "at most"});
  expect_error([&] { check_can_create("", "the store"); }, {"the path is empty"});
  check_can_create(s / "new/deeper/out", "the store");  // missing parents are created later: fine
}

}  // namespace omla
