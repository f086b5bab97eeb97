// The adapters folder: files and run folders are found, verified and hot-swapped; a half-written,
// corrupt or wrong-base file is never used and is named in the log.
#include "serve/adapter_registry.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "core/check.h"
#include "core/file_io.h"
#include "tests/serve/serve_test_util.h"

namespace omla::serve {

namespace {

using formats::testing::ScratchDir;

void write_raw(const std::string& path, const std::vector<uint8_t>& bytes) {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  f.write(reinterpret_cast<const char*>(bytes.data()), std::streamsize(bytes.size()));
}

}  // namespace

TEST(AdapterRegistry, FindsAdapterFilesAndRunFoldersAndMatchesPrompts) {
  ScratchDir dir("serve_registry_find");
  auto base = testing::tiny_policy();
  base.save_adapter(testing::changed_adapter(base, 1, "Pick up the red cube"), dir.path("pick.safetensors"));
  make_dirs(dir.path("task_2"));
  base.save_adapter(testing::changed_adapter(base, 2, "open the drawer"), dir.path("task_2/final.safetensors"));
  base.save_adapter(testing::changed_adapter(base, 3, "an epoch file"), dir.path("task_2/adapter_epoch_1.safetensors"));
  testing::LogLines log;
  AdapterRegistry reg(base, dir.path(), "", log.logger());
  EXPECT_EQ(reg.names(), (std::vector<std::string>{"pick", "task_2"}));
  ASSERT_NE(reg.find("task_2"), nullptr);
  EXPECT_EQ(reg.find("task_2")->instruction, "open the drawer");
  EXPECT_EQ(reg.find("nope"), nullptr);
  // instructions compare case- and space-insensitively
  ASSERT_NE(reg.for_prompt("  pick up the RED cube"), nullptr);
  EXPECT_EQ(reg.for_prompt("  pick up the RED cube")->name, "pick");
  EXPECT_EQ(reg.for_prompt("pick up the blue cube"), nullptr);
  EXPECT_TRUE(log.contains("adapter pick loaded from " + dir.path("pick.safetensors")));
  EXPECT_EQ(reg.refresh(), 0);  // nothing changed
}

TEST(AdapterRegistry, AWrongBaseAdapterIsSkippedWithALogLineNamingTheFile) {
  ScratchDir dir("serve_registry_wrong_base");
  auto base = testing::tiny_policy(1), other = testing::tiny_policy(2);
  other.save_adapter(testing::changed_adapter(other, 1, "other base"), dir.path("foreign.safetensors"));
  base.save_adapter(testing::changed_adapter(base, 1, "ours"), dir.path("ours.safetensors"));
  testing::LogLines log;
  AdapterRegistry reg(base, dir.path(), "", log.logger());
  EXPECT_EQ(reg.names(), (std::vector<std::string>{"ours"}));
  EXPECT_TRUE(log.contains("adapter file " + dir.path("foreign.safetensors") + " skipped")) << log.all();
  EXPECT_TRUE(log.contains("made for base model")) << log.all();
  // logged once, not at every scan
  reg.refresh();
  int lines = 0;
  for (auto& l : log.lines) lines += l.find("foreign.safetensors") != std::string::npos;
  EXPECT_EQ(lines, 1);
  // --adapter naming a wrong-base file is an error naming it
  try {
    AdapterRegistry bad(base, "", dir.path("foreign.safetensors"), log.logger());
    FAIL() << "a wrong-base --adapter was accepted";
  } catch (const Error& e) {
    EXPECT_NE(e.message().find("foreign.safetensors"), std::string::npos) << e.message();
  }
}

TEST(AdapterRegistry, AHalfWrittenFileIsNeverLoadedAndIsPickedUpWhenComplete) {
  ScratchDir dir("serve_registry_half");
  auto base = testing::tiny_policy();
  base.save_adapter(testing::changed_adapter(base, 5, "late task"), dir.path("complete.bin"));
  auto bytes = read_file(dir.path("complete.bin"));
  testing::LogLines log;
  AdapterRegistry reg(base, dir.path(), "", log.logger());
  // a foreign writer copying in place: first half only
  write_raw(dir.path("late.safetensors"), std::vector<uint8_t>(bytes.begin(), bytes.begin() + long(bytes.size() / 2)));
  EXPECT_EQ(reg.refresh(), 0);
  EXPECT_EQ(reg.find("late"), nullptr);
  EXPECT_TRUE(log.contains("adapter file " + dir.path("late.safetensors") + " skipped")) << log.all();
  // the header complete but the tensors not yet: still not loaded
  auto almost = bytes;
  std::fill(almost.end() - 16, almost.end(), uint8_t(0));
  write_raw(dir.path("late.safetensors"), almost);
  std::filesystem::last_write_time(dir.path("late.safetensors"),
                                   std::filesystem::file_time_type::clock::now() + std::chrono::seconds(1));
  reg.refresh();
  EXPECT_EQ(reg.find("late"), nullptr) << log.all();
  // the whole file
  write_raw(dir.path("late.safetensors"), bytes);
  std::filesystem::last_write_time(dir.path("late.safetensors"),
                                   std::filesystem::file_time_type::clock::now() + std::chrono::seconds(2));
  EXPECT_EQ(reg.refresh(), 1);
  ASSERT_NE(reg.find("late"), nullptr);
  EXPECT_EQ(reg.find("late")->instruction, "late task");
}

TEST(AdapterRegistry, AChecksumMismatchIsSkipped) {
  ScratchDir dir("serve_registry_corrupt");
  auto base = testing::tiny_policy();
  base.save_adapter(testing::changed_adapter(base, 5, "t"), dir.path("x.bin"));
  auto bytes = read_file(dir.path("x.bin"));
  bytes[bytes.size() - 5] ^= 0x40;  // a flipped bit in the last tensor
  write_raw(dir.path("corrupt.safetensors"), bytes);
  testing::LogLines log;
  AdapterRegistry reg(base, dir.path(), "", log.logger());
  EXPECT_TRUE(reg.names().empty());
  EXPECT_TRUE(log.contains(dir.path("corrupt.safetensors") + " skipped")) << log.all();
}

TEST(AdapterRegistry, AnUpdatedFileIsReloadedAsANewVersionAndARemovedOneIsDropped) {
  ScratchDir dir("serve_registry_update");
  auto base = testing::tiny_policy();
  const std::string path = dir.path("task.safetensors");
  base.save_adapter(testing::changed_adapter(base, 1, "t"), path);
  testing::LogLines log;
  AdapterRegistry reg(base, dir.path(), "", log.logger());
  auto first = reg.find("task");
  ASSERT_NE(first, nullptr);
  EXPECT_EQ(first->version, 1);
  // the writers' way: a temporary name, then rename (the temporary is no .safetensors and is ignored)
  base.save_adapter(testing::changed_adapter(base, 2, "t"), path);
  EXPECT_EQ(reg.refresh(), 1);
  auto second = reg.find("task");
  EXPECT_EQ(second->version, 2);
  EXPECT_NE(second->checksum, first->checksum);
  EXPECT_FALSE(torch::equal(second->adapter->params()[1], first->adapter->params()[1]));
  // a connection holding the old one keeps it alive
  EXPECT_EQ(first->version, 1);
  std::filesystem::remove(path);
  EXPECT_EQ(reg.refresh(), 1);
  EXPECT_EQ(reg.find("task"), nullptr);
  EXPECT_TRUE(log.contains("adapter task removed"));
}

}  // namespace omla::serve
