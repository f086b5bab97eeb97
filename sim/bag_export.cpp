#include "sim/bag_export.h"

#include "core/check.h"
#include "record/realsense_bag_writer.h"
#include "record/robot_log.h"

namespace omla::sim {

void export_realsense_episode(const Episode& e, const std::string& stem, const std::string& camera) {
  OMLA_CHECK(e.steps() > 0, stem, "an empty episode cannot be exported");
  const Intrinsics& in = camera == "agentview" ? e.agentview_intrinsics : e.eye_in_hand_intrinsics;
  record::RsIntrinsics rs;
  rs.width = in.width;
  rs.height = in.height;
  rs.fx = in.fx;
  rs.fy = in.fy;
  rs.ppx = in.cx;
  rs.ppy = in.cy;
  rs.model = "Brown Conrady";
  rs.coeffs = {0, 0, 0, 0, 0};
  // a simulated camera: colour and depth share one optical centre, so the extrinsics are the identity
  record::RealSenseBagWriter bag(stem + ".bag");
  int color = bag.add_stream({"Color", 1, 0, 20, "rgb8", rs, {}, 0.f});
  int depth = bag.add_stream({"Depth", 0, 0, 20, "mono16", rs, {}, 0.001f});
  for (int t = 0; t < e.steps(); ++t) {
    RgbdFrame f = rgbd_frame(e, camera, t);
    OMLA_CHECK(!f.depth.empty(), stem, "the episode has no " << camera << " depth; record with --depth");
    bag.write_depth(depth, f.timestamp, t, f.depth.data());
    bag.write_color(color, f.timestamp, t, f.rgb);
  }
  bag.close();

  record::RobotLog log;
  log.path = stem + ".csv";
  log.joint_dim = 7;
  log.gripper_dim = 2;
  log.action_dim = 7;
  for (int k = 0; k < 7; ++k) log.joint_columns.push_back("joint_" + std::to_string(k));
  for (int k = 0; k < 2; ++k) log.gripper_columns.push_back("gripper_" + std::to_string(k));
  for (int k = 0; k < 7; ++k) log.action_columns.push_back("action_" + std::to_string(k));
  log.t = e.timestamps;
  for (double v : e.joint_states) log.joint.push_back(float(v));
  for (double v : e.gripper_states) log.gripper.push_back(float(v));
  for (double v : e.actions) log.action.push_back(float(v));
  record::write_robot_log_csv(log.path, log);
}

}  // namespace omla::sim
