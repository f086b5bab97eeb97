// --config FILE on every verb: settings read into flags, the command line winning, every bad file named.
#include "tools/cli.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <regex>
#include <set>

#include "core/check.h"
#include "core/file_io.h"
#include "tests/expect_error.h"
#include "tests/formats/test_util.h"
#include "train/options.h"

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

// the omla binary with `args`: its stdout and stderr together, its exit status in *rc
std::string run_omla(const formats::testing::ScratchDir& dir, const std::string& args, int* rc) {
  const std::string omla = "'" + std::string(OMLA_BINARY_DIR) + "/omla' ";
  *rc = std::system((omla + args + " > '" + dir.path("log.txt") + "' 2>&1").c_str());
  return read_text_file(dir.path("log.txt"));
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
  // an empty string (a resolved config's unset text flag) stays empty: the next key keeps its own value
  auto empty = write(dir, "empty.toml", "out = \"\"\ntasks = [7, 8]\n");
  Verb e;
  e.parse({"store", "synth", "--config", empty});
  EXPECT_EQ(e.out, "");
  EXPECT_EQ(e.tasks, (std::vector<int64_t>{7, 8}));
  // no --config: the arguments unchanged
  Verb n;
  EXPECT_EQ(n.expand({"store", "synth", "--episodes", "3"}),
            (std::vector<std::string>{"store", "synth", "--episodes", "3"}));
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
  expect_error("binary.toml",
               std::string("\x7f"
                           "ELF\0\0\1",
                           7),
               "not a text file");
}

TEST(Cli, EveryVerbFamilyReadsItsConfig) {
  formats::testing::ScratchDir dir("cli_verbs");
  const std::string omla = std::string(OMLA_BINARY_DIR) + "/omla -q";
  auto run = [&](const std::string& args) { return std::system((omla + " " + args + " >/dev/null 2>&1").c_str()); };
  // store: the config's episode count and output
  auto synth =
      write(dir, "synth.toml", "episodes = 2\nsteps = 12\nimage-size = 64\nout = \"" + dir.path("s.zarr") + "\"\n");
  ASSERT_EQ(run("store synth --config " + synth), 0);
  ASSERT_EQ(std::system(("'" + std::string(OMLA_BINARY_DIR) + "/omla' info " + dir.path("s.zarr") + " > " +
                         dir.path("info.txt"))
                            .c_str()),
            0);
  EXPECT_NE(read_text_file(dir.path("info.txt")).find("episodes   : 2"), std::string::npos);
  // train: pretraining for the config's steps; its saved config reproduces the run
  auto pre = write(dir, "pre.json",
                   "{\"store\": \"" + dir.path("s.zarr") + "\", \"out\": \"" + dir.path("a.safetensors") +
                       "\", \"steps\": 2, \"batch\": 2, \"tasks\": [1], \"threads\": 1}");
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
  // adapt: its saved config (every default, lists and empty texts too) reads back; this run stops at its --lr-min
  const std::string log = dir.path("adapt.txt");
  auto adapt = [&](const std::string& args) {
    return std::system((omla + " adapt --store x --base y " + args + " > '" + log + "' 2>&1").c_str());
  };
  EXPECT_NE(adapt("--out " + dir.path("r") + " --tasks 7 8 --lr-min 1"), 0);
  ASSERT_TRUE(path_exists(dir.path("r/config.toml")));
  EXPECT_NE(adapt("--config " + dir.path("r/config.toml") + " --out " + dir.path("r2")), 0);
  EXPECT_NE(read_text_file(log).find("the cosine schedule ends at --lr-min 1"), std::string::npos)
      << read_text_file(log);
  // --paper: the saved config shows the paper's values it applied, and the flags given beside it
  EXPECT_NE(adapt("--out " + dir.path("p") + " --paper --epochs 7 --lr-min 1"), 0);
  const std::string paper_config = read_text_file(dir.path("p/config.toml"));
  const train::PaperValues paper;
  for (const std::string& line : {std::string("epochs=7"), "meta-iters=" + std::to_string(paper.meta_iterations),
                                  "demos=" + std::to_string(paper.demos), "rank=" + std::to_string(paper.lora_rank),
                                  "save-every=" + std::to_string(paper.save_every)})
    EXPECT_NE(paper_config.find("\n" + line + "\n"), std::string::npos) << line << " in\n" << paper_config;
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

namespace omla::cli {

TEST(Cli, TaskNumbersAreOneBasedInEveryVerb) {
  EXPECT_EQ(task_indices({"1", "6-8", "3"}, "--tasks"), (std::vector<int64_t>{0, 5, 6, 7, 2}));  // in the order given
  EXPECT_TRUE(task_indices({}, "--tasks").empty());
  test::expect_error([] { task_indices({"0"}, "--tasks"); }, "--tasks", "tasks are numbered from 1");
  test::expect_error([] { task_indices({"0-4"}, "--pretrain-tasks"); }, "--pretrain-tasks",
                     "task 0: tasks are numbered from 1");
  test::expect_error([] { task_indices({"-1"}, "--tasks"); }, "--tasks", "numbered from 1");
  test::expect_error([] { task_indices({"six"}, "--tasks"); }, "--tasks", "'six' is not a task number or range");
  test::expect_error([] { task_indices({"3x"}, "--tasks"); }, "--tasks", "'3x' is not a task number");
  test::expect_error([] { task_indices({"8-6"}, "--tasks"); }, "--tasks", "empty range");
}

namespace {

// a verb with a renamed flag, a boolean and a setting another implies
struct Features {
  CLI::App app{"test"};
  CLI::App* verb = nullptr;
  std::string base;
  bool depth = true;
  std::string bag;
  Features() {
    verb = app.add_subcommand("features", "features");
    verb->add_option("--base", base)->required();
    add_renamed_flag(verb, "--checkpoint", "--base");
    add_bool_flag(verb, "depth", depth, "depth");
    verb->add_option("--bag", bag);
    add_config_flag(verb);
  }
  void parse(std::vector<std::string> args) {
    args.insert(args.begin(), "omla");
    std::vector<const char*> argv;
    for (auto& a : args) argv.push_back(a.c_str());
    auto expanded = expand_config(app, int(argv.size()), argv.data());
    std::reverse(expanded.begin(), expanded.end());
    app.parse(expanded);
  }
};

}  // namespace

TEST(Cli, ARenamedFlagIsAnErrorNamingItsNewName) {
  formats::testing::ScratchDir dir("cli_renamed");
  // before the missing --base is reported: the message says what the old name became
  test::expect_error(
      [] {
        Features().parse({"features", "--checkpoint", "b.safetensors"});
      },
      "--checkpoint", "`omla features` has no --checkpoint any more: use --base");
  // in a config file too
  auto old = write(dir, "old.toml", "checkpoint = \"b.safetensors\"\n");
  test::expect_error([&] { Features().parse({"features", "--config", old}); }, "--checkpoint", "use --base");
  // hidden: not in --help, not in a resolved config
  Features f;
  f.parse({"features", "--base", "b.safetensors"});
  EXPECT_EQ(f.base, "b.safetensors");
  EXPECT_EQ(f.verb->help().find("--checkpoint"), std::string::npos) << f.verb->help();
  EXPECT_EQ(resolved_config(f.verb).find("checkpoint"), std::string::npos) << resolved_config(f.verb);
  EXPECT_NE(resolved_config(f.verb).find("base=\"b.safetensors\""), std::string::npos) << resolved_config(f.verb);
}

TEST(Cli, BooleansAreAFlagAndItsNoForm) {
  Features on;
  on.depth = false;
  on.parse({"features", "--base", "b", "--depth"});
  EXPECT_TRUE(on.depth);
  Features off;
  off.parse({"features", "--base", "b", "--no-depth"});
  EXPECT_FALSE(off.depth);
  EXPECT_NE(resolved_config(off.verb).find("depth=false"), std::string::npos) << resolved_config(off.verb);
  Features value;
  value.parse({"features", "--base", "b", "--depth=false"});
  EXPECT_FALSE(value.depth);
  // the old spelling with a separate value would leave "false" to a positional argument: an error naming both forms
  test::expect_error(
      [] {
        Features().parse({"features", "--base", "b", "--depth", "false"});
      },
      "--depth", "--depth takes no value: write --depth to turn it on or --no-depth to turn it off");
}

TEST(Cli, AnImpliedSettingIsWhatTheSavedConfigSays) {
  Features f;
  f.parse({"features", "--base", "b", "--no-depth", "--bag", "x"});
  EXPECT_FALSE(f.depth);
  imply_setting(f.verb, "--depth", "true");
  EXPECT_TRUE(f.depth);
  EXPECT_NE(resolved_config(f.verb).find("depth=true"), std::string::npos) << resolved_config(f.verb);
  // the user set --base, --depth and --bag; the rest was defaulted
  auto given = given_settings(f.verb);
  std::sort(given.begin(), given.end());
  EXPECT_EQ(given, (std::vector<std::string>{"bag", "base", "depth"}));
}

}  // namespace omla::cli

namespace omla::cli {

// every flag an error, hint or help string of the tools/ and ingest/ sources names is a flag of a verb that file
// serves (a renamed flag's old name aside), so no message sends a user to a flag that does not exist
TEST(Cli, EveryFlagAMessageNamesExistsOnItsVerb) {
  formats::testing::ScratchDir dir("cli_flag_names");
  const std::string src = OMLA_SOURCE_DIR;
  const std::map<std::string, std::vector<std::string>> verbs_of = {
      {"tools/verb_adapt.cpp", {"adapt"}},
      {"tools/verb_eval.cpp", {"eval"}},
      {"tools/verb_experiment.cpp", {"experiment"}},
      {"tools/verb_features.cpp", {"features"}},
      {"tools/verb_index.cpp", {"index build", "index query", "index info"}},
      {"tools/verb_info.cpp", {"info"}},
      {"tools/verb_ingest.cpp", {"ingest libero", "ingest realsense", "ingest zarr"}},
      {"tools/verb_model.cpp", {"model info", "model init"}},
      {"tools/verb_pretrain.cpp", {"pretrain"}},
      {"tools/verb_serve.cpp", {"serve"}},
      {"tools/verb_sim.cpp", {"sim info", "sim record", "sim render", "sim rollout"}},
      {"tools/verb_store.cpp", {"store synth"}},
      {"tools/verb_verify.cpp", {"verify"}},
      {"tools/verb_view.cpp", {"view"}},
      {"ingest/hdf5_file.cpp", {"ingest libero"}},
      {"ingest/libero_ingest.cpp", {"ingest libero"}},
      {"record/libero_synth.cpp", {"ingest libero"}},
      {"record/realsense_bag.cpp", {"ingest realsense"}},
      {"record/realsense_bag_writer.cpp", {"ingest realsense", "sim record"}},
      {"ingest/realsense_ingest.cpp", {"ingest realsense"}},
      {"record/robot_log.cpp", {"ingest realsense"}},
      {"record/ros_bag.cpp", {"ingest realsense"}},
      {"ingest/zarr_ingest.cpp", {"ingest zarr"}},
  };
  // a new source file must say which verbs its messages speak for
  for (const char* folder : {"tools", "ingest"})
    for (auto& e : std::filesystem::directory_iterator(src + "/" + folder)) {
      const std::string name = e.path().filename().string();
      if (e.path().extension() == ".cpp" && (std::string(folder) == "ingest" || name.rfind("verb_", 0) == 0)) {
        EXPECT_TRUE(verbs_of.count(std::string(folder) + "/" + name))
            << folder << "/" << name << " is not in the table";
      }
    }
  const std::regex flag_re("(^|[^A-Za-z0-9_-])(--[a-z][a-z0-9-]*)");
  auto flags_in = [&](const std::string& text) {
    std::set<std::string> out;
    for (std::sregex_iterator it(text.begin(), text.end(), flag_re), end; it != end; ++it) out.insert((*it)[2]);
    return out;
  };
  // the flags of a verb: those its --help lists (empty when this build leaves its stage out)
  std::map<std::string, std::set<std::string>> helps;
  auto help_flags = [&](const std::string& verb, bool& built) {
    if (!helps.count(verb)) {
      const std::string out = dir.path("help.txt");
      const std::string cmd = "'" + std::string(OMLA_BINARY_DIR) + "/omla' " + verb + " --help > '" + out + "' 2>&1";
      helps[verb] = std::system(cmd.c_str()) == 0 ? flags_in(read_text_file(out)) : std::set<std::string>();
    }
    built = !helps[verb].empty();
    return helps[verb];
  };
  bool built = true;
  const auto top = help_flags("", built);  // --map, --quiet, ...
  const std::regex literal_re("\"((?:[^\"\\\\\\n]|\\\\.)*)\"");
  // a renamed flag's old name, and what its error says about it, are the point of naming it
  const std::regex renamed_re("add_renamed_flag\\([^;]*;");
  int checked = 0;
  for (const auto& [file, verbs] : verbs_of) {
    std::set<std::string> known = top;
    bool any_built = false;
    for (const auto& v : verbs) {
      auto f = help_flags(v, built);
      any_built = any_built || built;
      known.insert(f.begin(), f.end());
    }
    if (!any_built) continue;  // a stage this build leaves out
    const std::string text = std::regex_replace(read_text_file(src + "/" + file), renamed_re, "");
    for (std::sregex_iterator it(text.begin(), text.end(), literal_re), end; it != end; ++it)
      for (const auto& flag : flags_in((*it)[1])) {
        // "--log-" + name: a prefix of the flags it completes
        auto prefix_of_one = [&] {
          return std::any_of(known.begin(), known.end(), [&](const std::string& k) { return k.rfind(flag, 0) == 0; });
        };
        EXPECT_TRUE(known.count(flag) || (flag.back() == '-' && prefix_of_one()))
            << file << " names " << flag << ", which no verb it serves has: \"" << (*it)[1] << "\"";
        ++checked;
      }
  }
  EXPECT_GT(checked, 100);  // the scan found the flags
}

}  // namespace omla::cli

namespace omla::cli {

// `sim record --bag` records depth for the bags: its saved config says so, and re-running the verb from that
// file (into other folders) records the same demos and bags
// `omla model info --base B` counts B's own sizes; --preset or --encoder beside it counts those instead
TEST(Cli, ModelInfoCountsTheBasesOwnSizes) {
  formats::testing::ScratchDir dir("cli_model_info");
  const std::string omla = "'" + std::string(OMLA_BINARY_DIR) + "/omla' -q ";
  auto run = [&](const std::string& args) {
    const int rc = std::system((omla + args + " > '" + dir.path("log.txt") + "' 2>&1").c_str());
    EXPECT_EQ(rc, 0) << args << "\n" << read_text_file(dir.path("log.txt"));
    return read_text_file(dir.path("log.txt"));
  };
  const std::string base = dir.path("a1.safetensors");
  run("model init --preset small --encoder A1 --out " + base);
  EXPECT_NE(run("model info --base " + base).find("policy: preset small, encoder A1"), std::string::npos);
  EXPECT_NE(run("model info --base " + base + " --preset paper").find("policy: preset paper, encoder A0"),
            std::string::npos);
}

// `sim record --action-noise`: the expert's noise is a flag, saved with the run, and changes the demos
TEST(Cli, SimRecordTakesTheExpertsNoise) {
  formats::testing::ScratchDir dir("cli_sim_noise");
  const std::string omla = "'" + std::string(OMLA_BINARY_DIR) + "/omla' -q ";
  auto run = [&](const std::string& args) {
    return std::system((omla + args + " > '" + dir.path("log.txt") + "' 2>&1").c_str());
  };
  const std::string common = "sim record --tasks 1 --demos 1 --threads 1 --width 32 --height 32 --gzip 0 --out ";
  ASSERT_EQ(run(common + dir.path("a")), 0) << read_text_file(dir.path("log.txt"));
  ASSERT_EQ(run(common + dir.path("b") + " --action-noise 0.3"), 0) << read_text_file(dir.path("log.txt"));
  EXPECT_NE(read_text_file(dir.path("b/sim_record.toml")).find("action-noise=0.3"), std::string::npos)
      << read_text_file(dir.path("b/sim_record.toml"));
  const std::string demo = "/pick_up_the_blue_pentagonal_prism_and_place_it_in_the_bowl_demo.hdf5";
  EXPECT_NE(read_file(dir.path("a") + demo), read_file(dir.path("b") + demo));
  EXPECT_NE(run(common + dir.path("c") + " --action-noise 2"), 0);
  EXPECT_NE(read_text_file(dir.path("log.txt")).find("--action-noise"), std::string::npos)
      << read_text_file(dir.path("log.txt"));
}

TEST(Cli, SimRecordWithBagsSavesTheSettingsItRan) {
  formats::testing::ScratchDir dir("cli_sim_bag");
  const std::string omla = "'" + std::string(OMLA_BINARY_DIR) + "/omla' -q ";
  auto run = [&](const std::string& args) {
    return std::system((omla + args + " > '" + dir.path("log.txt") + "' 2>&1").c_str());
  };
  ASSERT_EQ(run("sim record --tasks 1 --demos 1 --threads 1 --width 32 --height 32 --out " + dir.path("a") + " --bag " +
                dir.path("a_bags")),
            0)
      << read_text_file(dir.path("log.txt"));
  const std::string saved = read_text_file(dir.path("a/sim_record.toml"));
  EXPECT_NE(saved.find("depth=true"), std::string::npos) << saved;
  ASSERT_EQ(run("sim record --config " + dir.path("a/sim_record.toml") + " --out " + dir.path("b") + " --bag " +
                dir.path("b_bags")),
            0)
      << read_text_file(dir.path("log.txt"));
  // the same files with the same bytes (the saved configs differ only in their folders)
  auto files = [&](const std::string& folder) {
    std::map<std::string, std::vector<uint8_t>> out;
    for (auto& e : std::filesystem::directory_iterator(dir.path(folder)))
      if (e.path().extension() != ".toml") out[e.path().filename().string()] = read_file(e.path().string());
    return out;
  };
  EXPECT_FALSE(files("a_bags").empty());
  EXPECT_TRUE(files("a_bags") == files("b_bags")) << "the bags differ";
  // the demo files hold the same datasets, depth included (HDF5 files also record when they were written)
  if (std::system("/usr/bin/python3 -c 'import h5py, numpy' 2>/dev/null") == 0) {
    write_file_atomic(
        dir.path("same.py"),
        "import sys, glob, os, h5py, numpy as np\n"
        "def items(path):\n"
        "    out = {}\n"
        "    with h5py.File(path, 'r') as f:\n"
        "        f.visititems(lambda k, v: out.__setitem__(k, v[()]) if isinstance(v, h5py.Dataset) else None)\n"
        "    return out\n"
        "a, b = (sorted(glob.glob(os.path.join(d, '*.hdf5'))) for d in sys.argv[1:3])\n"
        "assert a and [os.path.basename(x) for x in a] == [os.path.basename(x) for x in b], (a, b)\n"
        "for x, y in zip(a, b):\n"
        "    p, q = items(x), items(y)\n"
        "    assert sorted(p) == sorted(q), (sorted(p), sorted(q))\n"
        "    assert any(k.endswith('agentview_depth') for k in p), sorted(p)\n"
        "    for k in p: assert np.array_equal(p[k], q[k]), k\n");
    EXPECT_EQ(
        std::system(("/usr/bin/python3 " + dir.path("same.py") + " " + dir.path("a") + " " + dir.path("b")).c_str()), 0)
        << "the demo files differ (see above)";
  }
  // --no-depth cannot go with --bag
  EXPECT_NE(
      run("sim record --tasks 1 --demos 1 --out " + dir.path("c") + " --bag " + dir.path("c_bags") + " --no-depth"), 0);
  EXPECT_NE(read_text_file(dir.path("log.txt")).find("--bag exports depth: drop --no-depth"), std::string::npos)
      << read_text_file(dir.path("log.txt"));
}

// the command line's own errors read as every other error: "omla: error: <what> (<verb>)", exit code non-zero
TEST(Cli, ParseErrorsNameTheirVerbAsEveryError) {
  formats::testing::ScratchDir dir("cli_parse_errors");
  auto run = [&](const std::string& args, int* rc) { return run_omla(dir, args, rc); };
  int rc = 0;
  EXPECT_EQ(run("pretrain --store " + dir.path("s.zarr"), &rc),
            "omla: error: --out is required (omla pretrain)\nRun 'omla pretrain --help' for its flags.\n");
  EXPECT_NE(rc, 0);
  std::string log = run("store synth --out " + dir.path("s.zarr") + " --bogus 3", &rc);
  EXPECT_EQ(log.rfind("omla: error: ", 0), 0u) << log;
  EXPECT_NE(log.find("--bogus"), std::string::npos) << log;
  EXPECT_NE(log.find("(omla store synth)"), std::string::npos) << log;
  EXPECT_NE(rc, 0);
  log = run("pretrain --out x --store y --steps nine", &rc);
  EXPECT_EQ(log.rfind("omla: error: ", 0), 0u) << log;
  EXPECT_NE(log.find("--steps"), std::string::npos) << log;
  EXPECT_NE(rc, 0);
  log = run("no-such-verb", &rc);
  EXPECT_EQ(log.rfind("omla: error: ", 0), 0u) << log;
  EXPECT_NE(log.find("(omla)"), std::string::npos) << log;
  EXPECT_NE(rc, 0);
  // help is no error: it goes to stdout and exits 0
  log = run("pretrain --help", &rc);
  EXPECT_EQ(rc, 0);
  EXPECT_EQ(log.find("omla: error"), std::string::npos) << log;
}

// `omla experiment standard` resolves its tabletop-object recipe from the suite that --set names
TEST(Cli, TheStandardsRecipeFollowsTheSuiteTheCommandLineNames) {
  formats::testing::ScratchDir dir("cli_standard_recipe");
  auto run = [&](const std::string& args, int* rc) { return run_omla(dir, args, rc); };
  int rc = 0;
  auto object = nlohmann::json::parse(run("experiment standard --print-config", &rc));
  EXPECT_EQ(rc, 0);
  EXPECT_EQ(object["goal_select"], true);
  EXPECT_EQ(object["task_token"], false);
  EXPECT_EQ(object["pretrain_demos"], 400);
  EXPECT_EQ(object["demo_slip"], 0.25);
  auto spatial = nlohmann::json::parse(run("experiment standard --set suite=tabletop-spatial --print-config", &rc));
  EXPECT_EQ(rc, 0);
  EXPECT_EQ(spatial["goal_select"], false);
  EXPECT_EQ(spatial["task_token"], true);
  EXPECT_EQ(spatial["pretrain_demos"], 200);
  EXPECT_EQ(spatial["demo_slip"], 0.0);
  // a user's change wins over the recipe; one that leaves nothing to read the task is refused
  auto changed = nlohmann::json::parse(run("experiment standard --set pretrain_demos=50 --print-config", &rc));
  EXPECT_EQ(changed["pretrain_demos"], 50);
  EXPECT_EQ(changed["goal_select"], true);
  const std::string log = run("experiment standard --set goal_select=false --print-config", &rc);
  EXPECT_NE(rc, 0);
  EXPECT_EQ(log,
            "omla: error: without its task token the policy reads the task through FiLM or goal_select only: "
            "enable one (task_token)\n");
}

}  // namespace omla::cli
