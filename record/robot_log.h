// Robot logs of real recordings: CSV (header row) or JSON Lines, one row per control step.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace omla::record {

// Which log columns hold what. A field lists column names, or one name that expands: an exact
// column, a glob with '*' ("joint_*", numeric order), JSON Lines arrays ("joint" -> joint[0..]) or
// numbered columns ("joint" -> joint_0, joint_1, ...).
struct RobotLogMapping {
  std::string timestamp = "timestamp";
  std::vector<std::string> joint = {"joint"};
  std::vector<std::string> gripper = {"gripper"};
  std::vector<std::string> action = {"action"};
  std::vector<std::string> ee;  // optional end-effector state
  double time_scale = 1.0;      // timestamp units to seconds (1e-3 for milliseconds)

  // Reads a JSON mapping file: {"timestamp": "t", "joint": "q_*", "gripper": ["g0", "g1"], "action": "a",
  // "ee": "ee_*", "time_scale": 0.001}; absent fields keep their defaults.
  static RobotLogMapping from_file(const std::string& path);
};

// A robot log resolved to arrays.
struct RobotLog {
  std::string path;
  std::vector<double> t;  // (T,) seconds, strictly increasing
  int joint_dim = 0, gripper_dim = 0, action_dim = 0, ee_dim = 0;
  std::vector<float> joint;    // (T, joint_dim)
  std::vector<float> gripper;  // (T, gripper_dim)
  std::vector<float> action;   // (T, action_dim)
  std::vector<float> ee;       // (T, ee_dim), empty when not mapped
  std::vector<std::string> joint_columns, gripper_columns, action_columns, ee_columns;
  int64_t steps() const { return int64_t(t.size()); }
};

// Reads a .csv or .jsonl/.ndjson log. Throws naming the file and the column or line: missing
// columns, non-numeric values, non-monotonic timestamps.
RobotLog read_robot_log(const std::string& path, const RobotLogMapping& mapping);

// Writes a CSV log: timestamp, joint_0.., gripper_0.., action_0.. (the default mapping reads it back).
void write_robot_log_csv(const std::string& path, const RobotLog& log);

}  // namespace omla::record
