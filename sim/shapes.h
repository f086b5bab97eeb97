// The ten object shapes of the tabletop suites as MuJoCo collision geometry built in code.
//
// Every shape is real collision geometry: convex shapes are one inline convex mesh (or a MuJoCo
// primitive where one exists: box, cylinder); non-convex shapes (cross, star, heart) are compounds
// of several convex geoms in one body. Each shape is described in its own body frame: the bottom
// face lies on z = 0, the footprint is centred on the z axis, x and y are the horizontal axes.
#pragma once

#include <array>
#include <string>
#include <vector>

namespace omla::sim {

enum class Shape {
  kPentagonalPrism,
  kCrossBlock,
  kRhombusPrism,
  kHexagonalPrism,
  kStarBlock,
  kCylinder,
  kCube,
  kHeartBlock,
  kQuarterCylinder,
  kObliqueRectangularPrism,
};
constexpr int kNumShapes = 10;

// How the scripted expert grasps a shape with the parallel-jaw gripper.
struct GraspInfo {
  double yaw;  // gripper yaw relative to the object's yaw that closes the jaws across a good pair of faces (rad)
  double
      symmetry;   // the grasp repeats every `symmetry` radians (pi for any parallel-jaw grasp, less for regular shapes)
  double width;   // distance between the jaws' contact faces at that yaw (m)
  double height;  // object height (m)
};

// "pentagonal prism", "cross block", ... (the paper's words).
const char* shape_name(Shape s);
// All shapes in the paper's task order.
std::vector<Shape> all_shapes();
GraspInfo shape_grasp(Shape s);
// A rough footprint radius (m): the largest horizontal distance of the shape from its axis.
double shape_radius(Shape s);

// MJCF fragments for one object: `assets` goes inside <asset> (inline meshes, named with `prefix`),
// `geoms` inside the object's <body> (collision and visual geoms with the given colour).
struct ShapeXml {
  std::string assets;
  std::string geoms;
};
ShapeXml shape_xml(Shape s, const std::string& prefix, const std::array<float, 4>& rgba, double mass);

}  // namespace omla::sim
