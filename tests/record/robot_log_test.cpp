#include "record/robot_log.h"

#include <gtest/gtest.h>

#include "core/file_io.h"
#include "tests/ingest/test_util.h"

namespace omla::record {
namespace {

using ingest::test::TempDir;
using test::expect_error;

TEST(RobotLog, CsvRoundTripWithDefaultMapping) {
  TempDir dir("log");
  RobotLog log;
  log.joint_dim = 7;
  log.gripper_dim = 1;
  log.action_dim = 7;
  for (int t = 0; t < 10; ++t) {
    log.t.push_back(5.0 + 0.1 * t);
    for (int j = 0; j < 7; ++j) log.joint.push_back(float(t + 0.1 * j));
    log.gripper.push_back(0.5f);
    for (int j = 0; j < 7; ++j) log.action.push_back(float(-t));
  }
  write_robot_log_csv(dir / "log.csv", log);
  RobotLog back = read_robot_log(dir / "log.csv", {});
  EXPECT_EQ(back.steps(), 10);
  EXPECT_EQ(back.joint_dim, 7);
  EXPECT_EQ(back.gripper_dim, 1);
  EXPECT_EQ(back.joint_columns.front(), "joint_0");
  EXPECT_FLOAT_EQ(back.joint[7 * 3 + 2], 3.2f);
  EXPECT_DOUBLE_EQ(back.t[9], log.t[9]);
}

TEST(RobotLog, JsonLinesArraysAndMappingFile) {
  TempDir dir("log-jsonl");
  write_file_atomic(dir / "log.jsonl", std::string("{\"t_ms\": 1000, \"q\": [1,2,3], \"g\": 0.1, \"a\": [0,1,2,3]}\n"
                                                   "{\"t_ms\": 1100, \"q\": [4,5,6], \"g\": 0.2, \"a\": [4,5,6,7]}\n"));
  write_file_atomic(dir / "map.json", std::string("{\"timestamp\": \"t_ms\", \"joint\": \"q\", \"gripper\": [\"g\"], "
                                                  "\"action\": \"a\", \"time_scale\": 0.001}"));
  RobotLog log = read_robot_log(dir / "log.jsonl", RobotLogMapping::from_file(dir / "map.json"));
  EXPECT_EQ(log.steps(), 2);
  EXPECT_EQ(log.joint_dim, 3);
  EXPECT_EQ(log.action_dim, 4);
  EXPECT_DOUBLE_EQ(log.t[1], 1.1);
  EXPECT_FLOAT_EQ(log.joint[5], 6.f);
}

TEST(RobotLog, BadLogsNameFileAndField) {
  TempDir dir("log-bad");
  write_file_atomic(dir / "nonmono.csv",
                    std::string("timestamp,joint_0,gripper_0,action_0\n0.0,1,1,1\n0.2,1,1,1\n0.1,1,1,1\n"));
  expect_error([&] { read_robot_log(dir / "nonmono.csv", {}); }, {"nonmono.csv:4", "not increasing", "timestamp"});
  write_file_atomic(dir / "nogrip.csv", std::string("timestamp,joint_0,action_0\n0.0,1,1\n"));
  expect_error([&] { read_robot_log(dir / "nogrip.csv", {}); }, {"nogrip.csv", "gripper"});
  write_file_atomic(dir / "nan.csv", std::string("timestamp,joint_0,gripper_0,action_0\n0.0,1,x,1\n"));
  expect_error([&] { read_robot_log(dir / "nan.csv", {}); }, {"nan.csv:2", "gripper_0"});
  RobotLogMapping m;
  m.joint = {"j_a", "j_b"};
  write_file_atomic(dir / "named.csv", std::string("timestamp,j_a,gripper,action\n0.0,1,1,1\n"));
  expect_error([&] { read_robot_log(dir / "named.csv", m); }, {"named.csv", "j_b", "joint"});
  // issue 15, defect 5: a repeated column name gave a wrong joint vector
  write_file_atomic(dir / "twice.csv",
                    std::string("timestamp,joint_0,joint_1,joint_0,gripper_0,action_0\n0.0,1,2,3,1,1\n"));
  expect_error([&] { read_robot_log(dir / "twice.csv", {}); }, {"twice.csv:1", "column(s) 'joint_0' more than once"});
}

}  // namespace
}  // namespace omla::record
