#include "core/run_layout.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "tests/scratch_dir.h"

namespace omla {

TEST(RunLayout, EpochFilesAreTheNamesEpochFileWrites) {
  namespace fs = std::filesystem;
  test::ScratchDir scratch("run_layout");
  const std::string dir = scratch.path();
  RunLayout layout(dir);
  fs::create_directories(layout.task_dir(5));
  EXPECT_EQ(layout.task_dir(5), dir + "/task_6");  // store index 5 is task 6, as the user numbers it
  auto touch = [](const std::string& p) { std::ofstream(p) << "x"; };
  touch(layout.epoch_file(5, 3, true));
  touch(layout.epoch_file(5, 10, true));
  touch(layout.epoch_file(5, 4, false));  // another method's kind of file
  for (const char* stray : {"adapter_epoch_.safetensors", "adapter_epoch_03.safetensors",
                            "adapter_epoch_2.safetensors.tmp", "adapter_epoch_x1.safetensors", "final.safetensors"})
    touch(layout.task_dir(5) + "/" + stray);
  auto adapters = layout.epoch_files(5, true);
  ASSERT_EQ(adapters.size(), 2u);
  EXPECT_EQ(adapters.at(3), layout.epoch_file(5, 3, true));
  EXPECT_EQ(adapters.at(10), layout.epoch_file(5, 10, true));
  auto models = layout.epoch_files(5, false);
  ASSERT_EQ(models.size(), 1u);
  EXPECT_EQ(models.begin()->first, 4);
  EXPECT_TRUE(layout.epoch_files(6, true).empty());  // no folder: none
}

}  // namespace omla
