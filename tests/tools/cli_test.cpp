// --config FILE on every verb: settings read into flags, the command line winning, every bad file named.
#include "tools/cli.h"

#include <gtest/gtest.h>

#include <cstdlib>

#include "core/check.h"
#include "core/file_io.h"
#include "tests/formats/test_util.h"

namespace omla::cli {

namespace {

struct Verb {
  CLI::App app{"test"};
  CLI::App* synth = nullptr;
  int episodes = 20;
  std::string out;
  bool cosine = true;
  std::vector<int64_t> tasks = {0, 1};
  Verb() {
    app.add_flag("-q,--quiet", "quiet");
    auto* store = app.add_subcommand("store", "stores");
    synth = store->add_subcommand("synth", "synth");
    synth->add_option("--episodes", episodes);
    synth->add_option("--out", out);
    synth->add_flag("--cosine,!--no-cosine", cosine);
    synth->add_option("--tasks", tasks);
    add_config_flag(synth);
  }
  std::vector<std::string> expand(std::vector<std::string> args) {
    args.insert(args.begin(), "omla");
    std::vector<const char*> argv;
    for (auto& a : args) argv.push_back(a.c_str());
    return expand_config(app, int(argv.size()), argv.data());
  }
  void parse(std::vector<std::string> args) {
    auto a = expand(std::move(args));
    std::reverse(a.begin(), a.end());
    app.parse(a);
  }
};

std::string write(const formats::testing::ScratchDir& dir, const std::string& name, const std::string& text) {
  std::string p = dir.path(name);
  write_file_atomic(p, text);
  return p;
}

}  // namespace

TEST(Cli, ConfigSettingsBecomeFlagsAndTheCommandLineWins) {
  formats::testing::ScratchDir dir("cli_config");
  auto toml = write(dir, "ok.toml", "episodes = 2\nout = \"a.zarr\"\ncosine = false\ntasks = [3, 4]\n");
  Verb v;
  v.parse({"-q", "store", "synth", "--config", toml});
  EXPECT_EQ(v.episodes, 2);
  EXPECT_EQ(v.out, "a.zarr");
  EXPECT_FALSE(v.cosine);
  EXPECT_EQ(v.tasks, (std::vector<int64_t>{3, 4}));
  Verb w;
  w.parse({"store", "synth", "--episodes", "5", "--config=" + toml, "--cosine"});
  EXPECT_EQ(w.episodes, 5);
  EXPECT_TRUE(w.cosine);
  EXPECT_EQ(w.out, "a.zarr");
  // JSON too, and a resolved config written by a run reads back (its own `config` key is skipped)
  auto json = write(dir, "ok.json", R"({"episodes": 7, "tasks": [1]})");
  Verb j;
  j.parse({"store", "synth", "--config", json});
  EXPECT_EQ(j.episodes, 7);
  EXPECT_EQ(j.tasks, (std::vector<int64_t>{1}));
  auto saved = write(dir, "saved.toml", resolved_config(j.synth));
  Verb r;
  r.parse({"store", "synth", "--config", saved});
  EXPECT_EQ(r.episodes, 7);
  EXPECT_EQ(r.tasks, (std::vector<int64_t>{1}));
  // no --config: the arguments unchanged
  Verb n;
  EXPECT_EQ(n.expand({"store", "synth", "--episodes", "3"}), (std::vector<std::string>{"store", "synth", "--episodes", "3"}));
}

TEST(Cli, EveryBadConfigFileIsNamed) {
  formats::testing::ScratchDir dir("cli_bad");
  auto expect_error = [&](const std::string& name, const std::string& text, const std::string& what) {
    auto path = text.empty() ? dir.path(name) : write(dir, name, text);
    Verb v;
    try {
      v.expand({"store", "synth", "--config", path});
      ADD_FAILURE() << name << ": no error";
    } catch (const Error& e) {
      EXPECT_EQ(e.subject(), path) << name;
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << name << ": " << e.what();
    }
  };
  expect_error("missing.toml", "", "does not exist");
  expect_error("unknown.toml", "epsodes = 2\n", "key 'epsodes' is no flag of `omla store synth`");
  expect_error("twice.toml", "episodes = 2\nepisodes = 3\n", "takes one value");
  expect_error("bad.json", "{\"episodes\": 2", "not valid JSON");
  expect_error("section.toml", "[store]\nepisodes = 2\n", "section [store]");
  expect_error("binary.toml", std::string("\x7f" "ELF\0\0\1", 7), "not a text file");
}

TEST(Cli, EveryVerbFamilyReadsItsConfig) {
  formats::testing::ScratchDir dir("cli_verbs");
  const std::string omla = std::string(OMLA_BINARY_DIR) + "/omla -q";
  auto run = [&](const std::string& args) { return std::system((omla + " " + args + " >/dev/null 2>&1").c_str()); };
  // store: the config's episode count and output
  auto synth = write(dir, "synth.toml", "episodes = 2\nsteps = 12\nimage-size = 64\nout = \"" + dir.path("s.zarr") + "\"\n");
  ASSERT_EQ(run("store synth --config " + synth), 0);
 ASSERT_EQ(std::system(("'" + std::string(OMLA_BINARY_DIR) + "/omla' info " + dir.path("s.zarr") + " > " + dir.path("info.txt")).c_str()), 0);
  EXPECT_NE(read_text_file(dir.path("info.txt")).find("episodes   : 2"), std::string::npos);
  // train: pretraining for the config's steps; its saved config reproduces the run
  auto pre = write(dir, "pre.json", "{\"store\": \"" + dir.path("s.zarr") + "\", \"out\": \"" + dir.path("a.safetensors") +
                                        "\", \"steps\": 2, \"batch\": 2, \"tasks\": [0], \"threads\": 1}");
  ASSERT_EQ(run("pretrain --config " + pre), 0);
  auto saved = dir.path("a.safetensors.run/config.toml");
  ASSERT_TRUE(path_exists(saved));
  EXPECT_NE(read_text_file(saved).find("steps=2"), std::string::npos);
  ASSERT_EQ(run("pretrain --config " + saved + " --out " + dir.path("b.safetensors")), 0);
  EXPECT_EQ(read_file(dir.path("a.safetensors")), read_file(dir.path("b.safetensors")));
  // sim: the config's task and demo count
  auto rec = write(dir, "rec.toml", "tasks = \"1\"\ndemos = 1\nthreads = 1\nout = \"" + dir.path("demos") + "\"\n");
  ASSERT_EQ(run("sim record --config " + rec), 0);
  EXPECT_TRUE(path_exists(dir.path("demos/sim_record.toml")));
  // a bad key fails the verb
  auto bad = write(dir, "bad.toml", "stepz = 2\n");
  EXPECT_NE(run("pretrain --store x --out y --config " + bad), 0);
}

}  // namespace omla::cli

namespace omla::cli {

TEST(Cli, CountsSayWhatTheyNeedInWords) {
  CLI::App app{"test"};
  int batch = 32;
  double lr = 0;
  app.add_option("--batch", batch)->check(AtLeast(1));
  app.add_option("--lr", lr)->check(AtLeast(0));
  auto error = [&](std::vector<std::string> args) -> std::string {
    std::reverse(args.begin(), args.end());
    try {
      app.parse(args);
    } catch (const CLI::ParseError& e) {
      return e.what();
    }
    return "";
  };
  EXPECT_NE(error({"--batch", "0"}).find("must be at least 1, got 0"), std::string::npos);
  EXPECT_NE(error({"--batch", "-1"}).find("must be at least 1, got -1"), std::string::npos);
  EXPECT_NE(error({"--lr", "abc"}).find("must be a number, got 'abc'"), std::string::npos);
  EXPECT_LT(error({"--batch", "0"}).size(), 80u);  // no 309-digit bound
  EXPECT_EQ(error({"--batch", "4", "--lr", "0"}), "");
  EXPECT_EQ(batch, 4);
}

}  // namespace omla::cli
