#include "sim/model_xml.h"

#include <gtest/gtest.h>

#include <cmath>

#include "tests/expect_error.h"
#include "tests/sim/mjcf_test_util.h"

namespace omla::sim {

using omla::test::expect_error;
using test::compile_mjcf;

namespace {
int id_of(const mjModel* m, mjtObj type, const std::string& name) {
  int id = mj_name2id(m, type, name.c_str());
  EXPECT_GE(id, 0) << "the model has no '" << name << "'";
  return id;
}
}  // namespace

TEST(ModelXml, EverySuiteCompilesWithItsObjectsParkedApartOffTheTable) {
  for (const std::string& name : suite_names()) {
    const SuiteSpec& suite = get_suite(name);
    auto model = compile_mjcf(model_xml(suite));
    ASSERT_TRUE(model) << name;
    const mjModel* m = model.get();
    double last_x = 0;
    for (size_t i = 0; i < suite.objects.size(); ++i) {
      int b = id_of(m, mjOBJ_BODY, "obj" + std::to_string(i));
      ASSERT_GE(b, 0);
      const double x = m->body_pos[3 * b];
      EXPECT_GE(x, 3.0) << name << " obj" << i << " is not parked out of sight";
      if (i > 0) {
        const double apart = shape_radius(suite.objects[i - 1].shape) + shape_radius(suite.objects[i].shape);
        EXPECT_GE(x - last_x, apart) << name << " obj" << i << " overlaps its neighbour";
      }
      last_x = x;
      EXPECT_GE(id_of(m, mjOBJ_JOINT, "obj" + std::to_string(i) + "_joint"), 0);
    }
    EXPECT_EQ(mj_name2id(m, mjOBJ_BODY, ("obj" + std::to_string(suite.objects.size())).c_str()), -1) << name;
    for (const char* body : {"gripper", "gripper_mocap", "finger_left", "finger_right", "bowl"})
      id_of(m, mjOBJ_BODY, body);
    EXPECT_GE(id_of(m, mjOBJ_SITE, "tcp"), 0);
    EXPECT_GE(id_of(m, mjOBJ_EQUALITY, "gripper_weld"), 0);
  }
}

TEST(ModelXml, TheOptionsReachTheCompiledModel) {
  ModelOptions o;
  o.timestep = 0.002;
  o.offscreen_width = 320;
  o.offscreen_height = 200;
  o.multisamples = 4;
  o.agentview_fovy = 42;
  o.eye_in_hand_fovy = 80;
  auto model = compile_mjcf(model_xml(get_suite("tabletop-object"), o));
  ASSERT_TRUE(model);
  const mjModel* m = model.get();
  EXPECT_DOUBLE_EQ(m->opt.timestep, 0.002);
  EXPECT_EQ(m->vis.global.offwidth, 320);
  EXPECT_EQ(m->vis.global.offheight, 200);
  EXPECT_EQ(m->vis.quality.offsamples, 4);
  EXPECT_DOUBLE_EQ(m->cam_fovy[id_of(m, mjOBJ_CAMERA, "agentview")], 42);
  EXPECT_DOUBLE_EQ(m->cam_fovy[id_of(m, mjOBJ_CAMERA, "eye_in_hand")], 80);
  EXPECT_EQ(m->ncam, 2);
}

TEST(ModelXml, TheGripperAndBowlHaveTheSharedDimensions) {
  auto model = compile_mjcf(model_xml(get_suite("tabletop-object")));
  ASSERT_TRUE(model);
  const mjModel* m = model.get();
  // each finger slides [0, kFingerOpen] and its actuator commands the same range
  for (const char* finger : {"finger_left", "finger_right"}) {
    int j = id_of(m, mjOBJ_JOINT, finger), a = id_of(m, mjOBJ_ACTUATOR, finger);
    ASSERT_GE(j, 0);
    ASSERT_GE(a, 0);
    EXPECT_EQ(m->jnt_type[j], mjJNT_SLIDE);
    EXPECT_DOUBLE_EQ(m->jnt_range[2 * j], 0);
    EXPECT_DOUBLE_EQ(m->jnt_range[2 * j + 1], kFingerOpen);
    EXPECT_DOUBLE_EQ(m->actuator_ctrlrange[2 * a + 1], kFingerOpen);
    int pad = id_of(m, mjOBJ_GEOM, std::string(finger) + "_pad");
    EXPECT_NEAR(2 * m->geom_size[3 * pad + 1], kFingerThickness, 1e-9);
    EXPECT_NEAR(2 * m->geom_size[3 * pad + 2], kFingerLength, 1e-9);
  }
  // every bowl wall segment spans the inner to the outer radius up to the bowl's height
  for (int k = 0; k < 16; ++k) {
    int g = id_of(m, mjOBJ_GEOM, "bowl_wall" + std::to_string(k));
    ASSERT_GE(g, 0);
    const mjtNum* p = m->geom_pos + 3 * g;
    const mjtNum* half = m->geom_size + 3 * g;
    const double r = std::hypot(p[0], p[1]);
    EXPECT_NEAR(r - half[0], kBowlInnerRadius, 1e-6) << k;
    EXPECT_NEAR(r + half[0], kBowlOuterRadius, 1e-6) << k;
    EXPECT_NEAR(p[2] + half[2], kBowlHeight, 1e-6) << k;
    EXPECT_NEAR(p[2] - half[2], kBowlFloor, 1e-6) << k;
  }
}

TEST(ModelXml, BadOptionsAreErrorsNamingThem) {
  const SuiteSpec& suite = get_suite("tabletop-object");
  for (double step : {0.0, -0.001, 0.02}) {
    ModelOptions o;
    o.timestep = step;
    expect_error([&] { model_xml(suite, o); }, "timestep", "must be in (0, 0.01]");
  }
  for (int width : {0, 4097}) {
    ModelOptions o;
    o.offscreen_width = width;
    expect_error([&] { model_xml(suite, o); }, "image size", "1-4096 pixels, got " + std::to_string(width) + "x128");
  }
}

}  // namespace omla::sim
