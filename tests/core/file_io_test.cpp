#include "core/file_io.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>

#include "core/check.h"

namespace omla {

namespace fs = std::filesystem;

class FileIoTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("omla_file_io_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
};

TEST_F(FileIoTest, AtomicWriteReplacesWholeFileAndLeavesNoTemporaries) {
  std::string path = (dir_ / "a.json").string();
  write_file_atomic(path, std::string("first"));
  write_file_atomic(path, std::string("second version"));
  EXPECT_EQ(read_text_file(path), "second version");
  int files = 0;
  for (auto& e : fs::directory_iterator(dir_)) {
    (void)e;
    ++files;
  }
  EXPECT_EQ(files, 1);
}

TEST_F(FileIoTest, MissingFileIsAnErrorNamingThePath) {
  std::string path = (dir_ / "nope.bin").string();
  try {
    read_file(path);
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_EQ(e.subject(), path);
    EXPECT_NE(e.message().find("not found"), std::string::npos);
  }
  std::vector<uint8_t> out;
  EXPECT_FALSE(read_file_if_exists(path, out));
  EXPECT_EQ(MappedFile::open(path), nullptr);
}

TEST_F(FileIoTest, MappedFileSeesContents) {
  std::string path = (dir_ / "m.bin").string();
  write_file_atomic(path, std::string("mapped bytes"));
  auto m = MappedFile::open(path);
  ASSERT_NE(m, nullptr);
  EXPECT_EQ(std::string(reinterpret_cast<const char*>(m->data()), m->size()), "mapped bytes");
}

TEST_F(FileIoTest, SecondLockFails) {
  std::string path = (dir_ / ".lock").string();
  FileLock first(path);
  EXPECT_THROW(FileLock second(path), Error);
}

TEST(Check, MessageNamesSubjectConditionAndLocation) {
  try {
    int n = 3;
    OMLA_CHECK(n == 4, "data/action/.zarray", "shape has " << n << " dims");
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.message(), "shape has 3 dims (data/action/.zarray)");
    EXPECT_EQ(e.condition(), "n == 4");
    EXPECT_NE(e.location().find("file_io_test.cpp"), std::string::npos);
  }
}

}  // namespace omla
