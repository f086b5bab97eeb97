#include "sim/suite.h"

#include <algorithm>
#include <cctype>
#include <cmath>

#include "core/check.h"
#include "core/random.h"

namespace omla::sim {

namespace {

constexpr double kPi = 3.14159265358979323846;

std::array<float, 4> colour_rgba(const std::string& c) {
  if (c == "blue") return {0.10f, 0.30f, 0.95f, 1};
  if (c == "ochre yellow") return {0.86f, 0.66f, 0.08f, 1};
  if (c == "orange") return {1.00f, 0.40f, 0.00f, 1};
  if (c == "pink") return {1.00f, 0.48f, 0.78f, 1};
  if (c == "red") return {0.85f, 0.06f, 0.06f, 1};
  if (c == "green") return {0.08f, 0.62f, 0.18f, 1};
  if (c == "purple") return {0.50f, 0.16f, 0.80f, 1};
  return {0.5f, 0.5f, 0.5f, 1};
}

std::string to_file_name(const std::string& s) {
  std::string out;
  for (char c : s) out += (c == ' ' || c == '-') ? '_' : char(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

ObjectSpec make_object(const std::string& colour, Shape shape) {
  return {colour + " " + shape_name(shape), colour, shape, colour_rgba(colour)};
}

SuiteSpec make_object_suite() {
  SuiteSpec s;
  s.name = "tabletop-object";
  s.objects_per_scene = 5;
  const std::pair<const char*, Shape> table[] = {
      {"blue", Shape::kPentagonalPrism},
      {"ochre yellow", Shape::kCrossBlock},
      {"orange", Shape::kRhombusPrism},
      {"pink", Shape::kHexagonalPrism},
      {"red", Shape::kStarBlock},
      {"ochre yellow", Shape::kCylinder},
      {"pink", Shape::kCube},
      {"pink", Shape::kHeartBlock},
      {"green", Shape::kQuarterCylinder},
      {"purple", Shape::kObliqueRectangularPrism},
  };
  for (auto& [colour, shape] : table) s.objects.push_back(make_object(colour, shape));
  for (int i = 0; i < 10; ++i) {
    TaskSpec t;
    t.index = i;
    t.target = i;
    t.instruction = "Pick up the " + s.objects[i].name + " and place it in the bowl";
    t.name = to_file_name(t.instruction);
    s.tasks.push_back(t);
  }
  return s;
}

// tabletop-spatial: two red cubes (obj0, obj1) and two blue cylinders (obj2, obj3) in every scene.
SuiteSpec make_spatial_suite() {
  SuiteSpec s;
  s.name = "tabletop-spatial";
  s.objects_per_scene = 4;
  s.objects = {make_object("red", Shape::kCube), make_object("red", Shape::kCube),
               make_object("blue", Shape::kCylinder), make_object("blue", Shape::kCylinder)};
  struct Row {
    int target;
    Relation rel;
    const char* words;
  };
  const Row rows[] = {
      {0, Relation::kLeftOfBowl, "left of the bowl"},
      {2, Relation::kRightOfBowl, "right of the bowl"},
      {0, Relation::kNearestRobot, "nearest the robot"},
      {2, Relation::kFarthestFromRobot, "farthest from the robot"},
      {0, Relation::kBetween, "between the blue cylinders"},
      {2, Relation::kLeftOfBowl, "left of the bowl"},
      {0, Relation::kRightOfBowl, "right of the bowl"},
      {2, Relation::kNearestRobot, "nearest the robot"},
      {0, Relation::kFarthestFromRobot, "farthest from the robot"},
      {2, Relation::kBetween, "between the red cubes"},
  };
  for (int i = 0; i < 10; ++i) {
    TaskSpec t;
    t.index = i;
    t.target = rows[i].target;
    t.relation = rows[i].rel;
    t.instruction = "Pick up the " + s.objects[t.target].name + " " + rows[i].words + " and place it in the bowl";
    t.name = to_file_name(t.instruction);
    s.tasks.push_back(t);
  }
  return s;
}

uint64_t name_hash(const std::string& s) {
  uint64_t h = 1469598103934665603ull;
  for (unsigned char c : s) h = (h ^ c) * 1099511628211ull;
  return h;
}

double uniform(Rng& rng, double lo, double hi) { return lo + (hi - lo) * rng.uniform(); }

Pose2 parked(int i) { return {3.0 + 0.15 * i, 0.0, 0.0}; }

bool same_kind(const ObjectSpec& a, const ObjectSpec& b) { return a.colour == b.colour && a.shape == b.shape; }

// how far p lies between a and b: true when its projection falls inside the segment's middle part
// and it is close to the segment
bool lies_between(const Pose2& p, const Pose2& a, const Pose2& b) {
  double dx = b.x - a.x, dy = b.y - a.y, len2 = dx * dx + dy * dy;
  if (len2 < 1e-9) return false;
  double t = ((p.x - a.x) * dx + (p.y - a.y) * dy) / len2;
  double px = a.x + t * dx - p.x, py = a.y + t * dy - p.y;
  return t > 0.25 && t < 0.75 && std::hypot(px, py) < 0.04;
}

}  // namespace

const SuiteSpec& get_suite(const std::string& name, const std::string& subject) {
  static const SuiteSpec object_suite = make_object_suite();
  static const SuiteSpec spatial_suite = make_spatial_suite();
  if (name == object_suite.name) return object_suite;
  if (name == spatial_suite.name) return spatial_suite;
  OMLA_FAIL(subject,
            "unknown suite '" << name << "'; known suites: " << object_suite.name << ", " << spatial_suite.name);
}

std::vector<std::string> suite_names() { return {"tabletop-object", "tabletop-spatial"}; }

int find_task(const SuiteSpec& suite, const std::string& key) {
  if (!key.empty() &&
      std::all_of(key.begin(), key.end(), [](char c) { return std::isdigit(static_cast<unsigned char>(c)); })) {
    int n = std::stoi(key.size() > 6 ? std::string("0") : key);
    OMLA_CHECK(n >= 1 && n <= int(suite.tasks.size()), "--tasks",
               "task number " << key << " is out of range 1-" << suite.tasks.size() << " in " << suite.name);
    return n - 1;
  }
  for (auto& t : suite.tasks)
    if (t.name == key || t.instruction == key || to_file_name(key) == t.name) return t.index;
  OMLA_FAIL("--tasks", "unknown task '" << key << "' in " << suite.name << "; use a number 1-" << suite.tasks.size()
                                        << ", a task name (omla sim info --suite " << suite.name << ") or 'all'");
}

std::vector<int> parse_task_list(const SuiteSpec& suite, const std::string& list) {
  std::vector<int> out;
  auto add = [&](int t) {
    if (std::find(out.begin(), out.end(), t) == out.end()) out.push_back(t);
  };
  size_t pos = 0;
  while (pos <= list.size()) {
    size_t comma = list.find(',', pos);
    std::string item = list.substr(pos, comma == std::string::npos ? std::string::npos : comma - pos);
    pos = comma == std::string::npos ? list.size() + 1 : comma + 1;
    item.erase(0, item.find_first_not_of(" \t"));
    item.erase(item.find_last_not_of(" \t") + 1);
    if (item.empty()) continue;
    int n = int(suite.tasks.size());
    if (item == "all") {
      for (int t = 0; t < n; ++t) add(t);
    } else if (item == "pretrain") {
      for (int t = 0; t < suite.pretrain_tasks; ++t) add(t);
    } else if (item == "adapt") {
      for (int t = suite.pretrain_tasks; t < n; ++t) add(t);
    } else if (auto dash = item.find('-');
               dash != std::string::npos && dash > 0 && std::all_of(item.begin(), item.end(), [](char c) {
                 return std::isdigit(static_cast<unsigned char>(c)) || c == '-';
               })) {
      int a = find_task(suite, item.substr(0, dash)), b = find_task(suite, item.substr(dash + 1));
      OMLA_CHECK(a <= b, "--tasks", "task range '" << item << "' is empty");
      for (int t = a; t <= b; ++t) add(t);
    } else {
      add(find_task(suite, item));
    }
  }
  OMLA_CHECK(!out.empty(), "--tasks", "no tasks given; use 'all', '1-5' or task names");
  return out;
}

bool relation_holds(const SuiteSpec& suite, int task, const std::vector<Pose2>& objects,
                    const std::vector<bool>& active, const Pose2& bowl) {
  const TaskSpec& t = suite.tasks.at(task);
  if (t.relation == Relation::kNone) return true;
  const auto& target = suite.objects[t.target];
  const int n = int(objects.size());
  auto holds = [&](int i) {
    const Pose2& p = objects[i];
    switch (t.relation) {
      case Relation::kLeftOfBowl:
        return p.y > bowl.y + 0.05;
      case Relation::kRightOfBowl:
        return p.y < bowl.y - 0.05;
      case Relation::kNearestRobot:
      case Relation::kFarthestFromRobot: {
        bool far = t.relation == Relation::kFarthestFromRobot;
        for (int j = 0; j < n; ++j) {
          if (j == i || !active[j] || !same_kind(suite.objects[j], target)) continue;
          double margin = far ? p.x - objects[j].x : objects[j].x - p.x;
          if (margin < 0.08) return false;
        }
        return true;
      }
      case Relation::kBetween: {
        std::vector<int> others;
        for (int j = 0; j < n; ++j)
          if (active[j] && !same_kind(suite.objects[j], target)) others.push_back(j);
        return others.size() == 2 && lies_between(p, objects[others[0]], objects[others[1]]);
      }
      case Relation::kNone:
        return true;
    }
    return true;
  };
  if (!active[t.target] || !holds(t.target)) return false;
  for (int j = 0; j < n; ++j)
    if (j != t.target && active[j] && same_kind(suite.objects[j], target) && holds(j)) return false;
  return true;
}

Scene sample_scene(const SuiteSpec& suite, int task, uint64_t seed) {
  OMLA_CHECK(task >= 0 && task < int(suite.tasks.size()), "task",
             "task index " << task << " out of range in " << suite.name);
  const TaskSpec& t = suite.tasks[task];
  Rng rng(seed, name_hash(suite.name) + uint64_t(task) * 0x9e3779b97f4a7c15ull);
  const int n = int(suite.objects.size());
  Scene sc;
  sc.objects.resize(n);
  sc.active.assign(n, false);
  for (int i = 0; i < n; ++i) sc.objects[i] = parked(i);
  sc.gripper = {-0.12 + uniform(rng, -0.01, 0.01), uniform(rng, -0.01, 0.01), 0.22 + uniform(rng, -0.01, 0.01)};
  sc.gripper_yaw = 0;
  auto yaw = [&] { return uniform(rng, -kPi / 4, kPi / 4); };

  if (t.relation == Relation::kNone) {
    // the target, four distractors drawn from the other objects, the bowl to the left
    std::vector<int> others;
    for (int i = 0; i < n; ++i)
      if (i != t.target) others.push_back(i);
    for (size_t i = 0; i + 1 < others.size(); ++i) std::swap(others[i], others[i + rng.below(others.size() - i)]);
    std::vector<int> chosen = {t.target};
    for (int k = 0; k < suite.objects_per_scene - 1 && k < int(others.size()); ++k) chosen.push_back(others[k]);
    sc.bowl = {0.02 + uniform(rng, -0.03, 0.03), 0.17 + uniform(rng, -0.03, 0.03), 0};
    std::vector<Pose2> placed;
    for (int obj : chosen) {
      Pose2 p;
      for (int tries = 0;; ++tries) {
        OMLA_CHECK(tries < 10000, suite.name,
                   "could not place the objects of task " << task + 1 << " for seed " << seed);
        const TableRegion& r = kObjectRegion;
        p = {uniform(rng, r.x_lo, r.x_hi), uniform(rng, r.y_lo, r.y_hi), yaw()};
        bool ok = std::hypot(p.x - sc.bowl.x, p.y - sc.bowl.y) > kObjectBowlClearance;
        for (auto& q : placed) ok = ok && std::hypot(p.x - q.x, p.y - q.y) > 0.10;
        if (ok) break;
      }
      placed.push_back(p);
      sc.objects[obj] = p;
      sc.active[obj] = true;
    }
    return sc;
  }

  // spatial: slots around the bowl, chosen by the relation; small noise on every position
  const Pose2 L{0.0, 0.17, 0}, R{0.0, -0.17, 0}, N{-0.16, 0.0, 0}, F{0.16, 0.0, 0};
  const int tgt = t.target;
  const int same = tgt == 0 ? 1 : 3;             // the other object of the target's kind
  const int o1 = tgt == 0 ? 2 : 0, o2 = o1 + 1;  // the two objects of the other kind
  Pose2 pos[4];
  switch (t.relation) {
    case Relation::kLeftOfBowl:
    case Relation::kRightOfBowl: {
      bool left = t.relation == Relation::kLeftOfBowl;
      pos[tgt] = left ? L : R;
      pos[same] = left ? R : L;
      bool swap = rng.below(2);
      pos[o1] = swap ? F : N;
      pos[o2] = swap ? N : F;
      break;
    }
    case Relation::kNearestRobot:
    case Relation::kFarthestFromRobot: {
      bool near = t.relation == Relation::kNearestRobot;
      pos[tgt] = near ? N : F;
      pos[same] = near ? F : N;
      bool swap = rng.below(2);
      pos[o1] = swap ? R : L;
      pos[o2] = swap ? L : R;
      break;
    }
    default: {  // between: a row of three far from the robot, the target in the middle
      pos[tgt] = {0.15, 0.0, 0};
      bool swap = rng.below(2);
      pos[o1] = {0.15, swap ? 0.13 : -0.13, 0};
      pos[o2] = {0.15, swap ? -0.13 : 0.13, 0};
      pos[same] = {-0.15, rng.below(2) ? 0.1 : -0.1, 0};
      break;
    }
  }
  sc.bowl = {uniform(rng, -0.02, 0.02), uniform(rng, -0.02, 0.02), 0};
  for (int i = 0; i < 4; ++i) {
    sc.objects[i] = {pos[i].x + uniform(rng, -0.02, 0.02), pos[i].y + uniform(rng, -0.02, 0.02), yaw()};
    sc.active[i] = true;
  }
  OMLA_CHECK(relation_holds(suite, task, sc.objects, sc.active, sc.bowl), suite.name,
             "internal: the layout of task " << task + 1 << " for seed " << seed << " breaks its relation");
  return sc;
}

}  // namespace omla::sim
