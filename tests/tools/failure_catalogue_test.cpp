// The failure catalogue (docs/failures.md) kept true: every row's bad input run through the omla binary
// gives the message the row promises, and every row of the document is a case here or names its test.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <regex>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "core/file_io.h"
#include "tests/formats/test_util.h"

namespace omla {

namespace {

struct Case {
  std::string id;       // the row of docs/failures.md
  std::string setup;    // bash in a fresh folder, before the command (exit status not checked)
  std::string command;  // bash; $OMLA is the binary
  std::string expect;   // in the output, and in the document's row
  bool fails = true;    // exits non-zero
};

// stores, run folders and demo files the rows start from
const std::string kSynth = "$OMLA -q store synth --out s.zarr --episodes 2 --steps 20 --image-size 32 >/dev/null; ";
const std::string kSynth64 =
    "$OMLA -q store synth --out s.zarr --episodes 2 --steps 30 --image-size 64 >/dev/null; ";  // 21 frames a chunk
const std::string kLibero =  // a LIBERO-layout file of two demos; MODIFY changes it (h5py)
    "cat > mk.py <<'PY'\n"
    "import sys, h5py, numpy as np\n"
    "with h5py.File(sys.argv[1], 'w') as f:\n"
    "    for d in range(2):\n"
    "        g = f.create_group('data/demo_%d' % d)\n"
    "        g['obs/agentview_rgb'] = np.zeros((4, 8, 8, 3), np.uint8)\n"
    "        g['obs/joint_states'] = np.zeros((4, 7))\n"
    "        a = np.zeros((4, 7))\n"
    "        if sys.argv[2] == 'nan' and d == 1: a[2, 3] = np.nan\n"
    "        if sys.argv[2] == 'garbage' and d == 1: a[2, 3] = 3.5e37\n"
    "        if not (sys.argv[2] == 'no-actions' and d == 0): g['actions'] = a\n"
    "PY\n";

const std::vector<Case> kCases = {
    {"F01", "", "$OMLA store synth --out ''", "--out: must not be empty"},
    {"F02", "", "$OMLA store synth --out $(printf 'x%.0s' $(seq 300))",
     "cannot create the store: a name in the path has 300 characters"},
    {"F03", "touch f", "$OMLA store synth --out f/s.zarr",
     "cannot create the store: f is a file, not a folder (f/s.zarr)"},
    {"F04", "", "$OMLA store synth --out s.zarr --image-codec zstd:99",
     "codec 'zstd:99': the zstd level must be -7 to 22, got 99 (--image-codec)"},
    {"F05", kSynth, "$OMLA store synth --out s.zarr",
     "a store already exists here; pass --overwrite to replace it (s.zarr)"},
    {"F06", kSynth + "rm s.zarr/data/action/0.0", "$OMLA verify s.zarr",
     "damaged: s.zarr/data/action/0.0: missing (rows 0..36 were written by a commit)"},
    {"F07", kSynth + "rm s.zarr/data/action/0.0",
     "$OMLA -q pretrain --store s.zarr --out b.safetensors --tasks 1 --steps 1",
     "chunk file is missing, but a commit wrote it"},
    {"F08",
     kSynth64 +
         "printf 'x' | dd of=s.zarr/data/observation.images.agentview/0.0.0.0 bs=1 seek=400 conv=notrunc 2>/dev/null",
     "$OMLA verify s.zarr",
     "s.zarr/data/observation.images.agentview/0.0.0.0: its bytes differ from what the commit wrote (CRC-32 mismatch: "
     "altered)"},
    {"F09", kSynth64 + "printf 'garbage' > s.zarr/data/observation.images.agentview/0.0.0.0",
     "$OMLA -q pretrain --store s.zarr --out b.safetensors --tasks 1 --steps 1",
     "chunk file has 7 bytes, but the commit wrote"},
    {"F10",
     kSynth + "/usr/bin/python3 -c \"import json; p='s.zarr/.zattrs'; a=json.load(open(p)); a['omla']['tasks']=5; "
              "json.dump(a, open(p,'w'))\"",
     "$OMLA info s.zarr",
     "field omla.tasks must be a list of {\"instruction\": ...} objects, not number (s.zarr/.zattrs)"},
    {"F11", kLibero + "/usr/bin/python3 mk.py t_demo.hdf5 no-actions",
     "$OMLA -q ingest libero t_demo.hdf5 --out s.zarr",
     "data/demo_0 has no actions but data/demo_1 has: every demo needs the same datasets"},
    {"F12", kLibero + "/usr/bin/python3 mk.py t_demo.hdf5 nan", "$OMLA -q ingest libero t_demo.hdf5 --out s.zarr",
     "data/demo_1/actions step 2 element 3 is nan (--skip-bad-demos leaves such demos out and reports them) "
     "(t_demo.hdf5)"},
    {"F13", kLibero + "/usr/bin/python3 mk.py t_demo.hdf5 garbage", "$OMLA -q ingest libero t_demo.hdf5 --out s.zarr",
     "data/demo_1/actions step 2 element 3 is 3.5e+37, beyond --max-abs 1e+06 (garbage?)"},
    {"F14", kLibero + "/usr/bin/python3 mk.py t_demo.hdf5 nan",
     "$OMLA -q ingest libero t_demo.hdf5 --out s.zarr --skip-bad-demos",
     "left out (--skip-bad-demos): data/demo_1/actions step 2 element 3 is nan", false},
    {"F15", kLibero + "/usr/bin/python3 mk.py $'caf\\xe9_demo.hdf5' ok",
     "$OMLA -q ingest libero caf*_demo.hdf5 --out s.zarr", "the file name is not valid UTF-8: rename it"},
    {"F16", "printf 'not hdf5' > junk_demo.hdf5", "$OMLA -q ingest libero junk_demo.hdf5 --out s.zarr",
     "not an HDF5 file (or its superblock is corrupt) (junk_demo.hdf5)"},
    {"F17", "", "$OMLA ingest libero x_demo.hdf5 --out s.zarr --threads 1000", "--threads: must be 1 to 2, got 1000"},
    {"F18", "", "$OMLA ingest realsense x.bag --robot-log x.csv --task t --out s.zarr --threads -1",
     "--threads: must be 1 to 256, got -1"},
    {"F19", "", "$OMLA sim record --out demos --threads -1", "--threads: must be 0 to 256, got -1"},
    {"F20", "", "$OMLA pretrain --store s.zarr --out b.safetensors --lr -1", "--lr: must be at least 0, got -1"},
    {"F21", "", "$OMLA pretrain --store s.zarr --out b.safetensors --lr nan", "--lr: must be a number, got 'nan'"},
    {"F22", "", "$OMLA pretrain --store s.zarr --out b.safetensors --grad-clip -1",
     "--grad-clip: must be at least 0, got -1"},
    {"F23", "", "$OMLA pretrain --store s.zarr --out b.safetensors --batch 0", "--batch: must be at least 1, got 0"},
    {"F24", kSynth, "$OMLA -q pretrain --store s.zarr --out b.safetensors --lr 0.001 --lr-min 0.01",
     "the cosine schedule ends at --lr-min 0.01, above --lr 0.001 (it would rise) (--lr-min)"},
    {"F25", kSynth, "$OMLA -q pretrain --store s.zarr --out b.safetensors --tasks 1 --shift 100000",
     "the random shift is 0 to 63 pixels (the policy's images are 64 wide), got 100000 (--shift)"},
    {"F26", kSynth + "mkdir b", "$OMLA -q pretrain --store s.zarr --out b",
     "b is a folder; --out names the base checkpoint file to write (--out)"},
    {"F27", kSynth + "echo notes > b.safetensors", "$OMLA -q pretrain --store s.zarr --out b.safetensors",
     "b.safetensors exists and was not written by this run: choose another --out, or --overwrite to replace it "
     "(--out)"},
    {"F28",
     kSynth + "mkdir b.safetensors.run && printf 'store=\"s.zarr\"\\nout=\"b.safetensors\"\\nsteps=20\\n' > "
              "b.safetensors.run/config.toml && "
              "touch b.safetensors.run/run.json",
     "$OMLA -q pretrain --store s.zarr --out b.safetensors --steps 30",
     "the run folder holds a run with other settings (--steps 20 there, 30 here; see b.safetensors.run/config.toml): "
     "use another --out, or "
     "--overwrite to start afresh (b.safetensors.run)"},
    {"F29", "mkdir r && echo 'method=\"lora\"' > r/config.toml && touch r/run.json",
     "$OMLA -q adapt --store s.zarr --base b.safetensors --out r --method er", "--method \"lora\" there, \"er\" here"},
    {"F30", "echo x > m.safetensors", "$OMLA -q model init --out m.safetensors",
     "m.safetensors exists; choose another --out, or --overwrite to replace it (--out)"},
    {"F50", "", "$OMLA -q adapt --store s.zarr --base b.safetensors --out r --lr 0.001 --lr-min 0.01",
     "the cosine schedule ends at --lr-min 0.01, above --lr 0.001 (it would rise) (--lr-min)"},
    {"F51", "", "$OMLA -q adapt --store s.zarr --base b.safetensors --out r --method lora --lr-min 0.001",
     "the cosine schedule ends at --lr-min 0.001, above the method's rate (--lr 0) 0.0003 (it would rise) (--lr-min)"},
    {"F52", "", "$OMLA -q pretrain --store s.zarr --out b.safetensors --tasks 0",
     "task 0: tasks are numbered from 1, as the suite and `omla info` number them (the first task is 1) (--tasks)"},
    {"F53", "", "$OMLA -q adapt --store s.zarr --base b.safetensors --out r --pretrain-tasks 0-4",
     "task 0: tasks are numbered from 1, as the suite and `omla info` number them (the first task is 1) "
     "(--pretrain-tasks)"},
    {"F54", "", "$OMLA store synth --out s.zarr --tasks 3",
     "`omla store synth` has no --tasks any more: use --num-tasks (how many tasks; --tasks names tasks in the other "
     "verbs) (--tasks)"},
    {"F55", "", "$OMLA features --store s.zarr --checkpoint b.safetensors",
     "`omla features` has no --checkpoint any more: use --base (the base checkpoint, as in every verb) (--checkpoint)"},
    {"F56", "", "$OMLA adapt --store s.zarr --base b.safetensors --out r --encoder abc",
     "`omla adapt` has no --encoder any more: use --features-id (the feature cache's id; --encoder is the A0/A1 "
     "architecture of pretrain and model) (--encoder)"},
    {"F57", "", "$OMLA ingest libero x_demo.hdf5 --out s.zarr --depth false",
     "--depth takes no value: write --depth to turn it on or --no-depth to turn it off (--depth)"},
    {"F31", "", "$OMLA store synth --config missing.toml", "the config file does not exist (missing.toml)"},
    {"F32", "echo 'epsodes = 2' > c.toml", "$OMLA store synth --config c.toml",
     "key 'epsodes' is no flag of `omla store synth`"},
};

// what a case prints (stdout and stderr), with its exit status
std::string run(const std::string& dir, const Case& c, int& status) {
  const std::string script = dir + "/case.sh";
  write_file_atomic(script, "cd '" + dir + "'\nOMLA='" + std::string(OMLA_BINARY_DIR) + "/omla'\n" + c.setup + "\n" +
                                c.command + "\n");
  std::string cmd = "bash '" + script + "' 2>&1";
  FILE* p = ::popen(cmd.c_str(), "r");
  std::string out;
  char buf[4096];
  for (size_t n; p && (n = std::fread(buf, 1, sizeof buf, p)) > 0;) out.append(buf, n);
  int rc = p ? ::pclose(p) : -1;
  status = WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
  return out;
}

std::string read_doc() { return read_text_file(std::string(OMLA_SOURCE_DIR) + "/docs/failures.md"); }

}  // namespace

TEST(FailureCatalogue, EveryRowGivesTheMessageItPromises) {
  if (std::system("/usr/bin/python3 -c 'import h5py, numpy' 2>/dev/null") != 0)
    GTEST_SKIP() << "/usr/bin/python3 with h5py and numpy writes the rows' HDF5 files (apt-get install python3-h5py)";
  const std::string doc = read_doc();
  for (const auto& c : kCases) {
    formats::testing::ScratchDir dir("catalogue_" + c.id);
    int status = 0;
    std::string out = run(dir.path(), c, status);
    EXPECT_EQ(status != 0, c.fails) << c.id << " exited " << status << ":\n" << out;
    EXPECT_NE(out.find(c.expect), std::string::npos) << c.id << ": '" << c.expect << "' not in:\n" << out;
    EXPECT_EQ(out.find("json.exception"), std::string::npos) << c.id << ": a library message:\n" << out;
    EXPECT_EQ(out.find(".omla-new-"), std::string::npos) << c.id << ": a temporary path:\n" << out;
    // no temporary folder is left behind
    for (auto& e : std::filesystem::directory_iterator(dir.path()))
      EXPECT_NE(e.path().filename().string().rfind(".omla-new-", 0), 0u) << c.id << " left " << e.path();
    // the document promises the same words
    std::regex row("\\| " + c.id + " \\|[^\\n]*");
    std::smatch m;
    if (!std::regex_search(doc, m, row)) {
      ADD_FAILURE() << "docs/failures.md has no row " << c.id;
      continue;
    }
    std::string line = m.str();
    line.erase(std::remove(line.begin(), line.end(), '`'), line.end());  // code spans quote the message
    std::string quoted = c.expect;
    quoted.erase(std::remove(quoted.begin(), quoted.end(), '`'), quoted.end());
    EXPECT_NE(line.find(quoted), std::string::npos)
        << "docs/failures.md row " << c.id << " does not quote '" << c.expect << "'";
  }
}

// rows kept true by other tests name them: the named test must exist
TEST(FailureCatalogue, EveryOtherRowNamesAnExistingTest) {
  const std::string doc = read_doc();
  std::set<std::string> cases;
  for (const auto& c : kCases) cases.insert(c.id);
  std::string tests_text;
  for (auto& e : std::filesystem::recursive_directory_iterator(std::string(OMLA_SOURCE_DIR) + "/tests"))
    if (e.is_regular_file() && e.path().extension() == ".cpp") tests_text += read_text_file(e.path().string());
  std::istringstream in(doc);
  int rows = 0;
  std::regex row_re("^\\| (F[0-9]+) \\|.*\\| ([^|]*) \\|\\s*$");
  for (std::string line; std::getline(in, line);) {
    std::smatch m;
    if (!std::regex_match(line, m, row_re)) continue;
    ++rows;
    const std::string id = m[1], kept = m[2];
    if (cases.count(id)) {
      EXPECT_NE(kept.find("FailureCatalogue"), std::string::npos) << id << " is a case here; its row should say so";
      continue;
    }
    std::smatch t;
    std::regex test_re("([A-Za-z]+)\\.([A-Za-z0-9]+)");
    ASSERT_TRUE(std::regex_search(kept, t, test_re)) << id << " names no test: " << kept;
    EXPECT_NE(tests_text.find("(" + std::string(t[1]) + ", " + std::string(t[2]) + ")"), std::string::npos)
        << id << ": no test " << t.str();
  }
  EXPECT_GE(rows, int(kCases.size()));
}

}  // namespace omla
