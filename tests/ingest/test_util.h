// Shared helpers of the ingest tests: temporary folders, the fixture path, error matching.
#pragma once

#include <gtest/gtest.h>

#include <filesystem>
#include <functional>
#include <string>

#include "core/check.h"
#include "core/progress.h"
#include "tests/expect_error.h"

namespace omla::ingest::test {

inline std::string fixture_bag() {
  return std::string(OMLA_SOURCE_DIR) + "/../shared/fixtures/realsense/single_depth_color_640x480.bag";
}

// Skips the test with a message when the RealSense fixture is absent (a clone without ../shared beside it).
#define OMLA_SKIP_WITHOUT_FIXTURE_BAG()                                               \
  do {                                                                                \
    if (!std::filesystem::exists(::omla::ingest::test::fixture_bag()))                \
      GTEST_SKIP() << "the RealSense fixture " << ::omla::ingest::test::fixture_bag() \
                   << " is absent (this checkout has no ../shared beside it)";        \
  } while (0)

// A fresh folder under the build tree, removed at destruction.
struct TempDir {
  std::string path;
  explicit TempDir(const std::string& name) {
    path = std::string(OMLA_BINARY_DIR) + "/tests/tmp-ingest-" + name + "-" +
           std::to_string(::testing::UnitTest::GetInstance()->random_seed());
    std::filesystem::remove_all(path);
    std::filesystem::create_directories(path);
    Progress::set_quiet(true);
  }
  ~TempDir() { std::filesystem::remove_all(path); }
  std::string operator/(const std::string& n) const { return path + "/" + n; }
};

using omla::test::expect_error;

}  // namespace omla::ingest::test
