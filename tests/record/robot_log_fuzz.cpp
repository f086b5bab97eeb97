// Fuzz target for robot logs: CSV and JSON Lines logs through read_robot_log, and JSON mapping files
// (--log-mapping). Any crash, sanitizer report or exception other than omla::Error is a bug; omla::Error is
// the expected answer to bad bytes.
#include <unistd.h>

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "core/check.h"
#include "core/file_io.h"
#include "record/robot_log.h"
#include "tests/fuzz_target.h"

using namespace omla;
using namespace omla::record;

namespace {

const std::string& scratch() { return test::fuzz_scratch_dir("log_fuzz"); }

std::vector<uint8_t> with_mode(uint8_t mode, const std::string& text) {
  std::vector<uint8_t> v = {mode};
  v.insert(v.end(), text.begin(), text.end());
  return v;
}

}  // namespace

// first byte: 0 a CSV log, 1 a JSON Lines log, 2 a mapping file (then the default CSV log is read with it)
extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const uint8_t mode = data[0] % 3;
  const std::string file = scratch() + (mode == 0 ? "/log.csv" : mode == 1 ? "/log.jsonl" : "/mapping.json");
  write_file_atomic(file, data + 1, size - 1, false);
  try {
    RobotLogMapping m;
    if (mode == 2) {
      m = RobotLogMapping::from_file(file);
      write_file_atomic(scratch() + "/log.csv", std::string("timestamp,q_0,q_1,g_0,a_0\n0.0,1,2,3,4\n0.1,1,2,3,4\n"),
                        false);
      (void)read_robot_log(scratch() + "/log.csv", m);
    } else {
      (void)read_robot_log(file, m);
    }
  } catch (const Error&) {
  }
  return 0;
}

std::vector<std::vector<uint8_t>> fuzz_seed_corpus() {
  return {
      with_mode(0,
                "timestamp,joint_0,joint_1,gripper_0,action_0,action_1\n0.0,0.1,0.2,0.04,1,2\n0.05,0.1,0.2,0.04,1,2\n"
                "0.10,\"0.3\",0.2,0.04,1,2\n"),
      with_mode(0, "# comment\ntimestamp,joint_0,gripper_0,action_0\n1e3,1,2,3\n"),
      with_mode(1,
                "{\"timestamp\": 0.0, \"joint\": [0.1, 0.2], \"gripper\": [0.04], \"action\": [1, 2]}\n"
                "{\"timestamp\": 0.1, \"joint\": [0.1, 0.2], \"gripper\": [0.04], \"action\": [1, 2]}\n"),
      with_mode(2,
                "{\"timestamp\": \"timestamp\", \"joint\": \"q_*\", \"gripper\": [\"g_0\"], \"action\": \"a\", "
                "\"time_scale\": 1}"),
      with_mode(2, "{\"joint\": [\"q_0\", \"q_1\"], \"ee\": \"q_*\", \"time_scale\": 0.001}")};
}
