#include "sim/shapes.h"

#include <cmath>
#include <cstdio>
#include <sstream>

#include "core/check.h"

namespace omla::sim {

namespace {

constexpr double kPi = 3.14159265358979323846;

struct Vec2 {
  double x, y;
};

std::string fmt(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.5g", std::abs(v) < 1e-12 ? 0.0 : v);
  return buf;
}

// A builder of the geoms of one shape: each piece is a convex geom of the same colour.
class Builder {
 public:
  Builder(std::string prefix, const std::array<float, 4>& rgba) : prefix_(std::move(prefix)) {
    std::ostringstream c;
    c << rgba[0] << " " << rgba[1] << " " << rgba[2] << " " << rgba[3];
    rgba_ = c.str();
  }

  // a vertical prism over a convex polygon (counter-clockwise or not: the hull is taken)
  void prism(const std::vector<Vec2>& poly, double z0, double z1) {
    std::vector<std::array<double, 3>> v;
    for (auto& p : poly) v.push_back({p.x, p.y, z0});
    for (auto& p : poly) v.push_back({p.x, p.y, z1});
    mesh(v);
  }
  void mesh(const std::vector<std::array<double, 3>>& vertices) {
    std::string name = prefix_ + "_m" + std::to_string(meshes_++);
    assets_ << "    <mesh name=\"" << name << "\" vertex=\"";
    for (size_t i = 0; i < vertices.size(); ++i)
      assets_ << (i ? " " : "") << fmt(vertices[i][0]) << " " << fmt(vertices[i][1]) << " " << fmt(vertices[i][2]);
    assets_ << "\"/>\n";
    pieces_.push_back("type=\"mesh\" mesh=\"" + name + "\"");
  }
  void box(double cx, double cy, double cz, double hx, double hy, double hz, double yaw = 0) {
    std::string s = "type=\"box\" pos=\"" + fmt(cx) + " " + fmt(cy) + " " + fmt(cz) + "\" size=\"" + fmt(hx) + " " +
                    fmt(hy) + " " + fmt(hz) + "\"";
    if (yaw != 0) s += " euler=\"0 0 " + fmt(yaw) + "\"";
    pieces_.push_back(s);
  }
  // a vertical cylinder as a 24-sided convex prism (mesh contacts with the table stay stable at
  // 5 ms steps where MuJoCo's cylinder primitive let a standing cylinder jump)
  void cylinder(double cx, double cy, double radius, double height) {
    std::vector<Vec2> p;
    for (int k = 0; k < 24; ++k) {
      double a = 2 * 3.14159265358979323846 * k / 24;
      p.push_back({cx + radius * std::cos(a), cy + radius * std::sin(a)});
    }
    prism(p, 0, height);
  }

  ShapeXml finish(double mass) const {
    ShapeXml out;
    out.assets = assets_.str();
    std::ostringstream g;
    for (size_t i = 0; i < pieces_.size(); ++i)
      g << "      <geom name=\"" << prefix_ << "_g" << i << "\" class=\"object\" " << pieces_[i] << " rgba=\"" << rgba_
        << "\" mass=\"" << fmt(mass / pieces_.size()) << "\"/>\n";
    out.geoms = g.str();
    return out;
  }

 private:
  std::string prefix_;
  std::string rgba_;
  std::ostringstream assets_;
  std::vector<std::string> pieces_;
  int meshes_ = 0;
};

std::vector<Vec2> regular_polygon(int n, double radius, double first_angle) {
  std::vector<Vec2> p;
  for (int k = 0; k < n; ++k) {
    double a = first_angle + 2 * kPi * k / n;
    p.push_back({radius * std::cos(a), radius * std::sin(a)});
  }
  return p;
}

// dimensions (m)
constexpr double kPentR = 0.026, kPentH = 0.04;
constexpr double kCrossL = 0.03, kCrossW = 0.01, kCrossH = 0.04;
constexpr double kRhombA = 0.032, kRhombB = 0.021, kRhombH = 0.04;
constexpr double kHexR = 0.025, kHexH = 0.04;
constexpr double kStarR = 0.031, kStarr = 0.014, kStarH = 0.035;
constexpr double kCylR = 0.021, kCylH = 0.045;
constexpr double kCubeH = 0.04;
constexpr double kHeartS = 0.03, kHeartH = 0.04;
constexpr double kQuarterR = 0.042, kQuarterL = 0.04;
constexpr double kOblW = 0.04, kOblD = 0.035, kOblShear = 0.02, kOblH = 0.045;

}  // namespace

const char* shape_name(Shape s) {
  switch (s) {
    case Shape::kPentagonalPrism:
      return "pentagonal prism";
    case Shape::kCrossBlock:
      return "cross block";
    case Shape::kRhombusPrism:
      return "rhombus prism";
    case Shape::kHexagonalPrism:
      return "hexagonal prism";
    case Shape::kStarBlock:
      return "star block";
    case Shape::kCylinder:
      return "cylinder";
    case Shape::kCube:
      return "cube";
    case Shape::kHeartBlock:
      return "heart block";
    case Shape::kQuarterCylinder:
      return "quarter cylinder";
    case Shape::kObliqueRectangularPrism:
      return "oblique rectangular prism";
  }
  return "?";
}

std::vector<Shape> all_shapes() {
  std::vector<Shape> v;
  for (int i = 0; i < kNumShapes; ++i) v.push_back(Shape(i));
  return v;
}

GraspInfo shape_grasp(Shape s) {
  switch (s) {
    case Shape::kPentagonalPrism:  // jaws along a vertex-to-opposite-face axis
      return {0.0, 2 * kPi / 5, kPentR * (1 + std::cos(kPi / 5)), kPentH};
    case Shape::kCrossBlock:
      return {0.0, kPi / 2, 2 * kCrossL, kCrossH};
    case Shape::kRhombusPrism: {  // jaws normal to a pair of parallel sides
      double axis = std::atan2(kRhombA, kRhombB);
      return {axis - kPi / 2, kPi, 2 * kRhombA * kRhombB / std::hypot(kRhombA, kRhombB), kRhombH};
    }
    case Shape::kHexagonalPrism:
      return {0.0, kPi / 3, 2 * kHexR * std::cos(kPi / 6), kHexH};
    case Shape::kStarBlock:  // one jaw on a tip, the other on the two opposite tips
      return {0.0, 2 * kPi / 5, kStarR * (1 + std::cos(kPi / 5)), kStarH};
    case Shape::kCylinder:
      return {0.0, kPi / 4, 2 * kCylR, kCylH};
    case Shape::kCube:
      return {0.0, kPi / 2, kCubeH, kCubeH};
    case Shape::kHeartBlock:
      return {0.0, kPi, kHeartS / std::sqrt(2.0) + kHeartS, kHeartH};
    case Shape::kQuarterCylinder:
      return {0.0, kPi, kQuarterL, kQuarterR};
    case Shape::kObliqueRectangularPrism:
      return {0.0, kPi, kOblD, kOblH};
  }
  return {0, kPi, 0.04, 0.04};
}

double shape_radius(Shape s) {
  switch (s) {
    case Shape::kPentagonalPrism:
      return kPentR;
    case Shape::kCrossBlock:
      return std::hypot(kCrossL, kCrossW);
    case Shape::kRhombusPrism:
      return kRhombA;
    case Shape::kHexagonalPrism:
      return kHexR;
    case Shape::kStarBlock:
      return kStarR;
    case Shape::kCylinder:
      return kCylR;
    case Shape::kCube:
      return kCubeH * std::sqrt(0.5);
    case Shape::kHeartBlock:
      return 0.032;
    case Shape::kQuarterCylinder:
      return std::hypot(kQuarterR / 2, kQuarterL / 2);
    case Shape::kObliqueRectangularPrism:
      return std::hypot(kOblW / 2 + kOblShear / 2, kOblD / 2);
  }
  return 0.03;
}

ShapeXml shape_xml(Shape s, const std::string& prefix, const std::array<float, 4>& rgba, double mass) {
  OMLA_CHECK(mass > 0, prefix, "object mass must be positive, got " << mass);
  Builder b(prefix, rgba);
  switch (s) {
    case Shape::kPentagonalPrism:
      b.prism(regular_polygon(5, kPentR, kPi / 2), 0, kPentH);
      break;
    case Shape::kCrossBlock:
      b.box(0, 0, kCrossH / 2, kCrossL, kCrossW, kCrossH / 2);
      b.box(0, 0, kCrossH / 2, kCrossW, kCrossL, kCrossH / 2);
      break;
    case Shape::kRhombusPrism:
      b.prism({{kRhombA, 0}, {0, kRhombB}, {-kRhombA, 0}, {0, -kRhombB}}, 0, kRhombH);
      break;
    case Shape::kHexagonalPrism:
      b.prism(regular_polygon(6, kHexR, 0), 0, kHexH);
      break;
    case Shape::kStarBlock: {
      // the inner pentagon plus one triangular prism per point: six convex pieces
      auto tips = regular_polygon(5, kStarR, kPi / 2);
      auto inner = regular_polygon(5, kStarr, kPi / 2 + kPi / 5);
      b.prism(inner, 0, kStarH);
      for (int k = 0; k < 5; ++k) b.prism({inner[(k + 4) % 5], tips[k], inner[k]}, 0, kStarH);
      break;
    }
    case Shape::kCylinder:
      b.cylinder(0, 0, kCylR, kCylH);
      break;
    case Shape::kCube:
      b.box(0, 0, kCubeH / 2, kCubeH / 2, kCubeH / 2, kCubeH / 2);
      break;
    case Shape::kHeartBlock: {
      // a square standing on a corner (the point, towards -x) and two round lobes on its upper sides
      double d = kHeartS / std::sqrt(2.0);
      double shift = -((d / 2 + kHeartS / 2) - d) / 2;  // centre the footprint in x
      b.box(shift, 0, kHeartH / 2, kHeartS / 2, kHeartS / 2, kHeartH / 2, kPi / 4);
      b.cylinder(shift + d / 2, d / 2, kHeartS / 2, kHeartH);
      b.cylinder(shift + d / 2, -d / 2, kHeartS / 2, kHeartH);
      break;
    }
    case Shape::kQuarterCylinder: {
      // a quarter of a cylinder lying on one flat face, its axis along y
      std::vector<std::array<double, 3>> v;
      for (double y : {-kQuarterL / 2, kQuarterL / 2}) {
        v.push_back({-kQuarterR / 2, y, 0});
        for (int i = 0; i <= 10; ++i) {
          double a = kPi / 2 * i / 10;
          v.push_back({-kQuarterR / 2 + kQuarterR * std::cos(a), y, kQuarterR * std::sin(a)});
        }
      }
      b.mesh(v);
      break;
    }
    case Shape::kObliqueRectangularPrism: {
      // a parallelepiped: the top face is shifted along x against the bottom face
      std::vector<std::array<double, 3>> v;
      for (double z : {0.0, kOblH}) {
        double off = (z == 0 ? -kOblShear / 2 : kOblShear / 2);
        for (double x : {-kOblW / 2, kOblW / 2})
          for (double y : {-kOblD / 2, kOblD / 2}) v.push_back({x + off, y, z});
      }
      b.mesh(v);
      break;
    }
  }
  return b.finish(mass);
}

}  // namespace omla::sim
