#include "sim/model_xml.h"

#include <cmath>
#include <sstream>

#include "core/check.h"

namespace omla::sim {

namespace {
constexpr double kPi = 3.14159265358979323846;
}

std::string model_xml(const SuiteSpec& suite, const ModelOptions& o) {
  OMLA_CHECK(o.timestep > 0 && o.timestep <= 0.01, "timestep",
             "physics timestep must be in (0, 0.01] s, got " << o.timestep);
  OMLA_CHECK(o.offscreen_width > 0 && o.offscreen_height > 0 && o.offscreen_width <= 4096 && o.offscreen_height <= 4096,
             "image size", "image size must be 1-4096 pixels, got " << o.offscreen_width << "x" << o.offscreen_height);
  std::ostringstream x;
  x.precision(6);
  x << "<mujoco model=\"" << suite.name << "\">\n"
    << "  <compiler angle=\"radian\" autolimits=\"true\"/>\n"
    << "  <option timestep=\"" << o.timestep
    << "\" cone=\"elliptic\" impratio=\"10\" iterations=\"50\" tolerance=\"1e-8\"/>\n"
    << "  <size nconmax=\"200\" njmax=\"1000\"/>\n"
    << "  <statistic extent=\"1\" center=\"0 0 0.1\"/>\n"
    << "  <visual>\n"
    << "    <global offwidth=\"" << o.offscreen_width << "\" offheight=\"" << o.offscreen_height << "\"/>\n"
    << "    <quality shadowsize=\"0\" offsamples=\"" << o.multisamples << "\"/>\n"
    << "    <headlight ambient=\"0.45 0.45 0.45\" diffuse=\"0.35 0.35 0.35\" specular=\"0 0 0\"/>\n"
    << "    <map znear=\"0.01\" zfar=\"20\"/>\n"
    << "    <rgba haze=\"0.55 0.6 0.65 1\"/>\n"
    << "  </visual>\n"
    << "  <default>\n"
    << "    <geom friction=\"1.5 0.005 0.0001\" condim=\"4\" solref=\"0.01 1\"/>\n"
    << "    <default class=\"object\"><geom condim=\"4\" friction=\"1.5 0.005 0.0001\"/></default>\n"
    << "    <default class=\"visual\"><geom contype=\"0\" conaffinity=\"0\" group=\"1\"/></default>\n"
    << "  </default>\n";

  // assets: the objects' inline meshes
  std::ostringstream assets, bodies;
  for (size_t i = 0; i < suite.objects.size(); ++i) {
    const auto& obj = suite.objects[i];
    std::string prefix = "obj" + std::to_string(i);
    ShapeXml s = shape_xml(obj.shape, prefix, obj.rgba, 0.05);
    assets << s.assets;
    // parked out of sight by default; reset places the scene's objects on the table
    bodies << "    <body name=\"" << prefix << "\" pos=\"" << 3.0 + 0.15 * i << " 0 0.001\">\n"
           << "      <freejoint name=\"" << prefix << "_joint\"/>\n"
           << s.geoms << "    </body>\n";
  }
  x << "  <asset>\n" << assets.str() << "  </asset>\n";

  x << "  <worldbody>\n"
    << "    <light name=\"top\" directional=\"true\" pos=\"0 0 2\" dir=\"0.3 0.2 -1\" diffuse=\"0.55 0.55 0.55\" "
       "specular=\"0.1 0.1 0.1\" castshadow=\"false\"/>\n"
    // the table top (collides as an infinite plane; drawn 1 m x 1.3 m) and a visual floor under it
    << "    <geom name=\"table\" type=\"plane\" size=\"0.5 0.65 0.02\" rgba=\"0.62 0.60 0.56 1\"/>\n"
    << "    <geom name=\"table_edge\" class=\"visual\" type=\"box\" pos=\"0 0 -0.032\" size=\"0.5 0.65 0.03\" "
       "rgba=\"0.35 0.3 0.25 1\"/>\n"
    << "    <geom name=\"floor\" class=\"visual\" type=\"plane\" pos=\"0 0 -0.75\" size=\"3 3 0.1\" rgba=\"0.3 0.32 "
       "0.35 1\"/>\n"
    // a marker of where the robot stands (visual only)
    << "    <geom name=\"robot_base\" class=\"visual\" type=\"cylinder\" pos=\"" << kRobotBaseX
    << " 0 0.03\" size=\"0.07 0.03\" rgba=\"0.15 0.15 0.17 1\"/>\n"
    << "    <camera name=\"agentview\" pos=\"0.43 0 0.48\" xyaxes=\"0 1 0 -0.56 0 0.47\" fovy=\"" << o.agentview_fovy
    << "\"/>\n";

  // the gripper: a free body welded to a mocap body, two slide fingers with position actuators
  const double t = 0.25;  // eye-in-hand camera tilt towards the fingers (rad)
  x << "    <body name=\"gripper_mocap\" mocap=\"true\" pos=\"-0.12 0 0.22\"/>\n"
    << "    <body name=\"gripper\" pos=\"-0.12 0 0.22\">\n"
    << "      <freejoint name=\"gripper_joint\"/>\n"
    << "      <site name=\"tcp\" pos=\"0 0 0\" size=\"0.004\" rgba=\"1 0 0 0\"/>\n"
    << "      <geom name=\"palm\" type=\"box\" pos=\"0 0 " << kFingerLength + 0.01
    << "\" size=\"0.018 0.065 0.01\" mass=\"" << kGripperMass << "\" rgba=\"0.2 0.2 0.22 1\"/>\n"
    << "      <geom name=\"wrist\" type=\"cylinder\" pos=\"0 0 " << kFingerLength + 0.05
    << "\" size=\"0.025 0.03\" mass=\"0.05\" "
       "rgba=\"0.3 0.3 0.32 1\"/>\n"
    << "      <camera name=\"eye_in_hand\" pos=\"0.055 0 " << kFingerLength + 0.005 << "\" xyaxes=\"0 -1 0 "
    << std::cos(t) << " 0 " << -std::sin(t) << "\" fovy=\"" << o.eye_in_hand_fovy << "\"/>\n";
  for (int side = 0; side < 2; ++side) {
    const char* name = side == 0 ? "finger_left" : "finger_right";
    double sign = side == 0 ? 1 : -1;
    x << "      <body name=\"" << name << "\" pos=\"0 0 0\">\n"
      << "        <joint name=\"" << name << "\" type=\"slide\" axis=\"0 " << sign << " 0\" range=\"0 " << kFingerOpen
      << "\" damping=\"4\" armature=\"0.001\"/>\n"
      << "        <geom name=\"" << name << "_pad\" type=\"box\" pos=\"0 " << sign * kFingerThickness / 2 << " "
      << kFingerLength / 2 << "\" size=\"0.012 " << kFingerThickness / 2 << " " << kFingerLength / 2
      << "\" mass=\"0.04\" rgba=\"0.75 0.75 0.78 1\"/>\n"
      << "      </body>\n";
  }
  x << "    </body>\n";

  // the bowl: a floor disc and a ring of wall segments, one free body
  const int segments = 16;
  const double mid = (kBowlInnerRadius + kBowlOuterRadius) / 2, half_t = (kBowlOuterRadius - kBowlInnerRadius) / 2;
  const double half_len = kPi * kBowlOuterRadius / segments * 1.02;
  const double wall_h = (kBowlHeight - kBowlFloor) / 2;
  x << "    <body name=\"bowl\" pos=\"0 0.17 0\">\n"
    << "      <freejoint name=\"bowl_joint\"/>\n"
    << "      <geom name=\"bowl_floor\" type=\"cylinder\" pos=\"0 0 " << kBowlFloor / 2 << "\" size=\""
    << kBowlOuterRadius << " " << kBowlFloor / 2 << "\" mass=\"0.2\" rgba=\"0.82 0.82 0.80 1\"/>\n";
  for (int k = 0; k < segments; ++k) {
    double a = 2 * kPi * k / segments;
    x << "      <geom name=\"bowl_wall" << k << "\" type=\"box\" pos=\"" << mid * std::cos(a) << " "
      << mid * std::sin(a) << " " << kBowlFloor + wall_h << "\" size=\"" << half_t << " " << half_len << " " << wall_h
      << "\" euler=\"0 0 " << a << "\" mass=\"0.02\" rgba=\"0.96 0.96 0.94 1\"/>\n";
  }
  x << "    </body>\n" << bodies.str() << "  </worldbody>\n";

  x << "  <equality>\n"
    << "    <weld name=\"gripper_weld\" body1=\"gripper_mocap\" body2=\"gripper\" solref=\"0.01 1\"/>\n"
    << "  </equality>\n"
    << "  <actuator>\n"
    << "    <position name=\"finger_left\" joint=\"finger_left\" kp=\"200\" ctrlrange=\"0 " << kFingerOpen << "\"/>\n"
    << "    <position name=\"finger_right\" joint=\"finger_right\" kp=\"200\" ctrlrange=\"0 " << kFingerOpen << "\"/>\n"
    << "  </actuator>\n"
    << "</mujoco>\n";
  return x.str();
}

}  // namespace omla::sim
