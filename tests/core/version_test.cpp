#include "core/version.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <string>

namespace omla {

namespace {
// the first line git prints for `args` in the source checkout, "" when git or the checkout is missing
std::string git_line(const std::string& args) {
  std::string cmd = "git -C '" + std::string(OMLA_SOURCE_DIR) + "' " + args + " 2>/dev/null";
  std::string out;
  if (FILE* p = popen(cmd.c_str(), "r")) {
    char buf[256];
    if (fgets(buf, sizeof buf, p)) out = buf;
    pclose(p);
  }
  while (!out.empty() && (out.back() == '\n' || out.back() == '\r')) out.pop_back();
  return out;
}
}  // namespace

TEST(Version, NamesTheCommitTheBuildWasMadeFrom) {
  // every run records git_version() beside its outputs: after a commit and a rebuild it must name the new
  // commit, not the one cmake was configured at
  std::string head = git_line("describe --always --abbrev=12");
  if (head.empty()) GTEST_SKIP() << "no git checkout at " << OMLA_SOURCE_DIR << ": the version is \"unknown\"";
  std::string v = git_version();
  EXPECT_EQ(v.substr(0, head.size()), head) << "built as " << v << ", the checkout is at " << head
                                            << " (rebuild: the version is taken at build time)";
  EXPECT_TRUE(v.size() == head.size() || v.substr(head.size()) == "-dirty") << v;
}

}  // namespace omla
