// The tabletop suites: their objects, their ten tasks, and the initial scenes drawn from seeds.
//
// World frame (metres): the table top is the plane z = 0, the robot stands at x = -0.55 and faces +x,
// so "left" is +y and "nearest the robot" is the smallest x. The bowl and the objects lie in the
// workspace x in [-0.2, 0.2], y in [-0.27, 0.27].
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "core/task_split.h"
#include "sim/shapes.h"

namespace omla::sim {

// One object of a suite's model (every scene of the suite holds the same bodies).
struct ObjectSpec {
  std::string name;    // "blue pentagonal prism"
  std::string colour;  // "blue"
  Shape shape;
  std::array<float, 4> rgba;  // render colour
};

// A spatial relation naming the target in tabletop-spatial ("the red cube left of the bowl").
enum class Relation { kNone, kLeftOfBowl, kRightOfBowl, kNearestRobot, kFarthestFromRobot, kBetween };

struct TaskSpec {
  int index = 0;            // 0-based position in the suite (task "1" of the paper is index 0)
  std::string name;         // file-name form: "pick_up_the_blue_pentagonal_prism_and_place_it_in_the_bowl"
  std::string instruction;  // "Pick up the blue pentagonal prism and place it in the bowl"
  int target = 0;           // index into SuiteSpec::objects of the object to put in the bowl
  Relation relation = Relation::kNone;
};

struct SuiteSpec {
  std::string name;                 // "tabletop-object" or "tabletop-spatial"
  std::vector<ObjectSpec> objects;  // (n_objects,) bodies obj0..obj{n-1} in the model
  std::vector<TaskSpec> tasks;      // (10,)
  int objects_per_scene = 5;        // objects on the table in one scene; the others are parked out of sight
  int pretrain_tasks =
      kPretrainTaskCount;  // tasks [0, pretrain_tasks) pretrain, the rest are adaptation tasks (core/task_split.h)
};

// The suites by name; throws omla::Error naming `subject` (the flag or setting) and the known names for an
// unknown one.
const SuiteSpec& get_suite(const std::string& name, const std::string& subject = "--suite");
std::vector<std::string> suite_names();

// A task by its name, its instruction, or its 1-based number ("3"); throws on an unknown one.
int find_task(const SuiteSpec& suite, const std::string& name_or_number);
// A task list: "all", "pretrain", "adapt", "1-5", "1,3,7", task names, or a mix separated by commas.
std::vector<int> parse_task_list(const SuiteSpec& suite, const std::string& list);

// Seeds. Training scenes (demos) use seeds in [0, kEvalSeedBase); evaluation scenes use
// eval_seed(i) = kEvalSeedBase + i, so the two sets never overlap by construction. The recorder
// refuses evaluation seeds.
constexpr uint64_t kEvalSeedBase = uint64_t(1) << 40;
inline uint64_t train_seed(uint64_t i) { return i; }
inline uint64_t eval_seed(uint64_t i) { return kEvalSeedBase + i; }
inline bool is_eval_seed(uint64_t seed) { return seed >= kEvalSeedBase; }

// A planar pose on the table.
struct Pose2 {
  double x = 0, y = 0, yaw = 0;
};

// An initial scene: where every body starts.
struct Scene {
  std::vector<Pose2> objects;  // (n_objects,) parked objects lie out of sight at x >= 3
  std::vector<bool> active;    // (n_objects,) true for the objects on the table
  Pose2 bowl;
  std::array<double, 3> gripper{-0.12, 0.0, 0.22};  // start position of the gripper's grasp point
  double gripper_yaw = 0;
};

// The initial scene of `task` for `seed` (deterministic: the same suite, task and seed give the same scene).
Scene sample_scene(const SuiteSpec& suite, int task, uint64_t seed);

// True when the target of a spatial task is the only object of its kind satisfying the relation in
// this layout (always true for tasks without a relation).
bool relation_holds(const SuiteSpec& suite, int task, const std::vector<Pose2>& objects,
                    const std::vector<bool>& active, const Pose2& bowl);

// Bowl geometry (m), shared by the model builder, success detection and the expert.
constexpr double kBowlInnerRadius = 0.072;
constexpr double kBowlOuterRadius = 0.082;
constexpr double kBowlHeight = 0.045;
constexpr double kBowlFloor = 0.008;
constexpr double kRobotBaseX = -0.55;

// Where tabletop-object's scenes place the objects' centres (m), and their least distance from the bowl's centre.
struct TableRegion {
  double x_lo, x_hi, y_lo, y_hi;
};
constexpr TableRegion kObjectRegion = {-0.16, 0.16, -0.23, 0.05};
constexpr double kObjectBowlClearance = 0.17;

}  // namespace omla::sim
