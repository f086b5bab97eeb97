// Fuzz target for --config files (TOML or JSON): any bytes as the config of a verb with options of every
// kind the verbs use (numbers with checks, text, lists, flags). Any crash, sanitizer report or exception
// other than omla::Error or CLI11's parse errors (both printed as a message naming the file or flag) is a bug.
#include <unistd.h>

#include <algorithm>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "core/check.h"
#include "core/file_io.h"
#include "tests/fuzz_target.h"
#include "tools/cli.h"

using namespace omla;

namespace {

const std::string& scratch() { return test::fuzz_scratch_dir("config_fuzz"); }

std::vector<uint8_t> bytes(const std::string& text) { return std::vector<uint8_t>(text.begin(), text.end()); }

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string file = scratch() + "/config.toml";
  write_file_atomic(file, data, size, false);
  CLI::App app{"fuzz"};
  app.option_defaults()->always_capture_default();
  auto* verb = app.add_subcommand("store")->add_subcommand("synth");
  std::string out;
  int64_t episodes = 20;
  double lr = 1e-4;
  bool flag = false;
  std::vector<std::string> cameras = {"a", "b"};
  std::vector<int64_t> tasks = {0, 1};
  verb->add_option("--out", out)->required();
  verb->add_option("--episodes", episodes)->check(cli::AtLeast(1));
  verb->add_option("--lr", lr)->check(cli::Between(0, 1));
  verb->add_flag("--flag,!--no-flag", flag);
  verb->add_option("--cameras", cameras);
  verb->add_option("--tasks", tasks);
  cli::add_config_flag(verb);
  const char* argv[] = {"omla", "store", "synth", "--config", file.c_str()};
  try {
    auto args = cli::expand_config(app, 5, argv);
    std::reverse(args.begin(), args.end());
    app.parse(args);
    (void)cli::resolved_config(verb);
  } catch (const Error&) {
  } catch (const CLI::ParseError&) {
  }
  return 0;
}

std::vector<std::vector<uint8_t>> fuzz_seed_corpus() {
  return {bytes("# omla store synth: resolved settings\nout=\"s.zarr\"\nepisodes=2\nlr=0.001\nflag=true\n"
                "cameras=[\"x\", \"y\"]\ntasks=[1, 2]\n"),
          bytes("out = 's.zarr'\n[default]\nepisodes = 3\n"),
          bytes("{\"out\": \"s.zarr\", \"episodes\": 4, \"cameras\": [\"x\"], \"flag\": false, \"tasks\": []}"),
          bytes("{\"default\": {\"out\": \"s.zarr\", \"lr\": 1e-3}}")};
}
