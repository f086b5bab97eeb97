// The omla binary: `omla serve` on a checkpoint, `omla eval --server` against it giving the in-process
// evaluation's results, and SIGTERM ending the server with exit status 0.
#include <gtest/gtest.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>

#include <chrono>
#include <fstream>
#include <regex>
#include <thread>

#include "core/file_io.h"
#include "tests/serve/serve_test_util.h"

extern char** environ;

namespace omla::serve {

namespace {

const std::string kOmla = std::string(OMLA_BINARY_DIR) + "/omla";

// starts `args` with stderr (and stdout) into `log`; returns the pid
pid_t spawn(const std::vector<std::string>& args, const std::string& log) {
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 1, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_adddup2(&fa, 1, 2);
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  pid_t pid = -1;
  int rc = posix_spawn(&pid, argv[0], &fa, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  return rc == 0 ? pid : -1;
}

int exit_status(pid_t pid) {
  int status = 0;
  ::waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

std::string slurp(const std::string& path) {
  std::ifstream f(path);
  return std::string(std::istreambuf_iterator<char>(f), {});
}

}  // namespace

TEST(VerbServe, EvalThroughTheServerGivesTheInProcessResultsAndSigtermExitsZero) {
  formats::testing::ScratchDir dir("serve_verb");
  const std::string base = dir.path("tiny.safetensors");
  testing::tiny_policy(3).save(base);
  const std::string log = dir.path("serve.log");
  pid_t server = spawn({kOmla, "-q", "serve", "--base", base, "--port", "0", "--mode", "--workers", "2"}, log);
  ASSERT_GT(server, 0);
  // the bound port, from the start-up line
  std::string url;
  for (int i = 0; i < 600 && url.empty(); ++i) {
    std::smatch m;
    std::string text = slurp(log);
    if (std::regex_search(text, m, std::regex("on (ws://127\\.0\\.0\\.1:[0-9]+)"))) url = m[1];
    else std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  ASSERT_FALSE(url.empty()) << slurp(log);

  const std::vector<std::string> common = {"--tasks",     "3",  "--scenes",         "2",  "--seeds",   "0",
                                           "--max-steps", "12", "--sim-image-size", "32", "--threads", "2",
                                           "--mode"};
  auto eval = [&](std::vector<std::string> args, const std::string& out) {
    args.insert(args.begin(), {kOmla, "-q", "eval"});
    args.insert(args.end(), common.begin(), common.end());
    args.insert(args.end(), {"--out", out});
    pid_t pid = spawn(args, out + ".log");
    return exit_status(pid);
  };
  ASSERT_EQ(eval({"--server", url}, dir.path("remote.json")), 0) << slurp(dir.path("remote.json.log"));
  // in process one episode at a time (--batch 1), as the server steps them: the same arithmetic
  ASSERT_EQ(eval({"--base", base, "--batch", "1"}, dir.path("local.json")), 0) << slurp(dir.path("local.json.log"));
  auto remote = nlohmann::json::parse(read_text_file(dir.path("remote.json")));
  auto local = nlohmann::json::parse(read_text_file(dir.path("local.json")));
  ASSERT_EQ(remote["tasks"].size(), 1u);
  for (const char* k : {"successes", "steps", "stages"}) EXPECT_EQ(remote["tasks"][0][k], local["tasks"][0][k]) << k;
  EXPECT_EQ(remote["tasks"][0]["server_adapters"], nlohmann::json({""}));
  EXPECT_NE(slurp(dir.path("remote.json.log")).find("server: base"), std::string::npos);
  // --server with --base is refused naming the flag
  EXPECT_EQ(eval({"--server", url, "--base", base}, dir.path("both.json")), 1);
  EXPECT_NE(slurp(dir.path("both.json.log")).find("--server"), std::string::npos);
  // and so is a batch: the server steps each episode on its own connection
  EXPECT_EQ(eval({"--server", url, "--batch", "4"}, dir.path("batch.json")), 1);
  EXPECT_NE(slurp(dir.path("batch.json.log")).find("omla: error: a policy server steps each episode on its own"),
            std::string::npos)
      << slurp(dir.path("batch.json.log"));

  ::kill(server, SIGTERM);
  EXPECT_EQ(exit_status(server), 0) << slurp(log);
  std::string text = slurp(log);
  EXPECT_NE(text.find("got SIGTERM"), std::string::npos) << text;
  EXPECT_NE(text.find("stopped after"), std::string::npos) << text;
  EXPECT_NE(text.find("connection 1 from 127.0.0.1"), std::string::npos) << text;
  EXPECT_NE(text.find("connection 1 closed"), std::string::npos) << text;
}

}  // namespace omla::serve
