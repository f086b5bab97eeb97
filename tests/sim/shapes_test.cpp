#include "sim/shapes.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <set>

#include "sim/model_xml.h"
#include "tests/expect_error.h"
#include "tests/sim/mjcf_test_util.h"

namespace omla::sim {

using omla::test::expect_error;
using test::compile_mjcf;

namespace {

// One shape compiled alone: a fixed body at the origin, so body frame = world frame.
struct CompiledShape {
  test::ModelPtr model;
  std::vector<std::array<double, 3>> vertices;  // (n, 3) every mesh vertex and box corner, body frame (m)
  double mass = 0;                              // the body's compiled mass (kg)
};

CompiledShape compile_shape(Shape s, double mass = 0.05) {
  ShapeXml x = shape_xml(s, "obj", {0.2f, 0.4f, 0.6f, 1.0f}, mass);
  CompiledShape out;
  out.model = compile_mjcf("<mujoco>\n  <default><default class=\"object\"><geom/></default></default>\n  <asset>\n" +
                           x.assets + "  </asset>\n  <worldbody>\n    <body name=\"obj\">\n" + x.geoms +
                           "    </body>\n  </worldbody>\n</mujoco>\n");
  if (!out.model) return out;
  const mjModel* m = out.model.get();
  mjData* d = mj_makeData(m);
  mj_forward(m, d);
  auto add = [&](int g, double lx, double ly, double lz) {
    const mjtNum* p = d->geom_xpos + 3 * g;
    const mjtNum* r = d->geom_xmat + 9 * g;
    out.vertices.push_back({p[0] + r[0] * lx + r[1] * ly + r[2] * lz, p[1] + r[3] * lx + r[4] * ly + r[5] * lz,
                            p[2] + r[6] * lx + r[7] * ly + r[8] * lz});
  };
  for (int g = 0; g < m->ngeom; ++g) {
    if (m->geom_type[g] == mjGEOM_MESH) {
      const int mesh = m->geom_dataid[g];
      const float* v = m->mesh_vert + 3 * m->mesh_vertadr[mesh];
      for (int i = 0; i < m->mesh_vertnum[mesh]; ++i) add(g, v[3 * i], v[3 * i + 1], v[3 * i + 2]);
    } else {
      EXPECT_EQ(m->geom_type[g], mjGEOM_BOX) << shape_name(s);
      const mjtNum* h = m->geom_size + 3 * g;
      for (int corner = 0; corner < 8; ++corner)
        add(g, (corner & 1 ? 1 : -1) * h[0], (corner & 2 ? 1 : -1) * h[1], (corner & 4 ? 1 : -1) * h[2]);
    }
  }
  out.mass = m->body_mass[1];
  mj_deleteData(d);
  return out;
}

// The distance between two parallel jaws closing along the horizontal direction at `yaw` (the gripper's y axis).
double jaw_span(const CompiledShape& c, double yaw) {
  double lo = 1e9, hi = -1e9;
  for (auto& v : c.vertices) {
    double along = -std::sin(yaw) * v[0] + std::cos(yaw) * v[1];
    lo = std::min(lo, along);
    hi = std::max(hi, along);
  }
  return hi - lo;
}

}  // namespace

TEST(Shapes, TenDistinctShapesInThePapersOrder) {
  auto shapes = all_shapes();
  ASSERT_EQ(int(shapes.size()), kNumShapes);
  std::set<std::string> names;
  for (int i = 0; i < kNumShapes; ++i) {
    EXPECT_EQ(int(shapes[size_t(i)]), i);
    names.insert(shape_name(shapes[size_t(i)]));
  }
  EXPECT_EQ(int(names.size()), kNumShapes);
  EXPECT_STREQ(shape_name(Shape::kPentagonalPrism), "pentagonal prism");
  EXPECT_STREQ(shape_name(Shape::kObliqueRectangularPrism), "oblique rectangular prism");
}

TEST(Shapes, EachStandsOnZeroAtItsGraspHeightWithTheGivenMass) {
  for (Shape s : all_shapes()) {
    CompiledShape c = compile_shape(s, 0.07);
    ASSERT_TRUE(c.model) << shape_name(s);
    double lo = 1e9, hi = -1e9;
    for (auto& v : c.vertices) {
      lo = std::min(lo, v[2]);
      hi = std::max(hi, v[2]);
    }
    EXPECT_NEAR(lo, 0.0, 1e-6) << shape_name(s);
    EXPECT_NEAR(hi, shape_grasp(s).height, 1e-6) << shape_name(s);
    EXPECT_NEAR(c.mass, 0.07, 1e-5) << shape_name(s);  // each piece's mass is written to 5 digits
  }
}

TEST(Shapes, TheJawsSpanTheGraspWidthWhichRepeatsWithItsSymmetryAndFitsTheGripper) {
  for (Shape s : all_shapes()) {
    CompiledShape c = compile_shape(s);
    ASSERT_TRUE(c.model) << shape_name(s);
    const GraspInfo g = shape_grasp(s);
    EXPECT_NEAR(jaw_span(c, g.yaw), g.width, 1e-5) << shape_name(s);
    for (int k = 1; k <= 3; ++k)
      EXPECT_NEAR(jaw_span(c, g.yaw + k * g.symmetry), g.width, 1e-5) << shape_name(s) << " turn " << k;
    EXPECT_LT(g.width, 2 * kFingerOpen) << shape_name(s) << " does not fit between the open jaws";
  }
}

TEST(Shapes, TheRadiusIsTheFootprintsExtent) {
  for (Shape s : all_shapes()) {
    CompiledShape c = compile_shape(s);
    ASSERT_TRUE(c.model) << shape_name(s);
    double widest = 0;
    for (auto& v : c.vertices) widest = std::max(widest, std::hypot(v[0], v[1]));
    EXPECT_LE(widest, shape_radius(s) + 1e-5) << shape_name(s);
    // the heart's radius is set by hand, 3.5 mm over its true 28.5 mm (the expert keeps clear by it);
    // every other one is the shape's exact extent
    if (s == Shape::kHeartBlock) {
      EXPECT_GE(widest, 0.85 * shape_radius(s)) << shape_name(s);
    } else {
      EXPECT_NEAR(widest, shape_radius(s), 1e-5) << shape_name(s);
    }
  }
}

TEST(Shapes, AMasslessObjectIsAnErrorNamingIt) {
  expect_error([] { shape_xml(Shape::kCube, "obj3", {1, 1, 1, 1}, 0.0); }, "obj3", "mass must be positive");
}

}  // namespace omla::sim
