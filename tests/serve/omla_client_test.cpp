// tools/omla_client.py (Python: websockets + msgpack + numpy, openpi's msgpack_numpy encoding) streams a
// recorded episode to the server and prints the actions and latency.
#include <gtest/gtest.h>

#include <cstdio>

#include "formats/synthetic_store.h"
#include "tests/serve/serve_test_util.h"

namespace omla::serve {

namespace {

const std::string kClient = std::string(OMLA_SOURCE_DIR) + "/tools/omla_client.py";

bool python_has_modules() {
  return std::system("/usr/bin/python3 -c 'import numpy, msgpack, websockets, zarr' >/dev/null 2>&1") == 0;
}

// runs a command, returns (exit status, stdout + stderr)
std::pair<int, std::string> run(const std::string& cmd) {
  std::string out;
  FILE* p = ::popen((cmd + " 2>&1").c_str(), "r");
  if (!p) return {-1, ""};
  char buf[4096];
  size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, p)) > 0) out.append(buf, n);
  int status = ::pclose(p);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, out};
}

struct Store {
  formats::testing::ScratchDir dir{"serve_client_store"};
  std::string path = dir.path("demo.zarr");
  Store() {
    formats::SyntheticStoreOptions o;
    o.episodes = 2;
    o.steps = 8;
    o.image_size = 40;
    formats::write_synthetic_store(path, o, true);
  }
};

}  // namespace

TEST(OmlaClient, StreamsAnEpisodeAndPrintsEveryActionAndTheLatency) {
  if (!python_has_modules())
    GTEST_SKIP() << "/usr/bin/python3 with numpy, msgpack, websockets and zarr is needed "
                    "(apt-get install python3-numpy python3-msgpack python3-websockets python3-zarr)";
  Store store;
  ServeOptions o;
  o.sample = false;
  testing::TestServer s(o);
  auto [status, out] =
      run("/usr/bin/python3 " + kClient + " --url " + s.url() + " --store " + store.path + " --episode 1 --steps 5");
  ASSERT_EQ(status, 0) << out;
  EXPECT_NE(out.find("server: omla serve"), std::string::npos) << out;
  EXPECT_NE(out.find("step    0  action ["), std::string::npos) << out;
  EXPECT_NE(out.find("step    4  action ["), std::string::npos) << out;
  EXPECT_EQ(out.find("step    5"), std::string::npos) << out;
  EXPECT_NE(out.find("adapter base"), std::string::npos) << out;
  EXPECT_NE(out.find("5 actions, latency p50"), std::string::npos) << out;
  EXPECT_EQ(s.server->stats().requests, 5);
  EXPECT_EQ(s.server->stats().errors, 0);
}

TEST(OmlaClient, ReportsTheServersErrorsAndRefusals) {
  if (!python_has_modules()) GTEST_SKIP() << "/usr/bin/python3 with numpy, msgpack, websockets and zarr is needed";
  Store store;
  ServeOptions o;
  o.api_key = "k1";
  testing::TestServer s(o);
  auto [refused, out] =
      run("/usr/bin/python3 " + kClient + " --url " + s.url() + " --store " + store.path + " --steps 2");
  EXPECT_EQ(refused, 1) << out;
  EXPECT_NE(out.find("401"), std::string::npos) << out;
  // a state the policy cannot read: the server's error frame is printed
  auto [bad, out2] = run("/usr/bin/python3 " + kClient + " --url " + s.url() + " --api-key k1 --store " + store.path +
                         " --steps 2 --state-keys observation.state.gripper");
  EXPECT_EQ(bad, 1) << out2;
  EXPECT_NE(out2.find("observation/state"), std::string::npos) << out2;
  EXPECT_NE(out2.find("wrong size 2"), std::string::npos) << out2;
}

}  // namespace omla::serve
