#include "sim/suite.h"

#include <gtest/gtest.h>

#include <cmath>
#include <set>

#include "core/check.h"

namespace omla::sim {

TEST(Suite, ObjectSuiteHasThePapersTenTasks) {
  const auto& s = get_suite("tabletop-object");
  ASSERT_EQ(s.tasks.size(), 10u);
  const char* expected[] = {
      "Pick up the blue pentagonal prism and place it in the bowl",
      "Pick up the ochre yellow cross block and place it in the bowl",
      "Pick up the orange rhombus prism and place it in the bowl",
      "Pick up the pink hexagonal prism and place it in the bowl",
      "Pick up the red star block and place it in the bowl",
      "Pick up the ochre yellow cylinder and place it in the bowl",
      "Pick up the pink cube and place it in the bowl",
      "Pick up the pink heart block and place it in the bowl",
      "Pick up the green quarter cylinder and place it in the bowl",
      "Pick up the purple oblique rectangular prism and place it in the bowl",
  };
  for (int i = 0; i < 10; ++i) EXPECT_EQ(s.tasks[i].instruction, expected[i]);
  EXPECT_EQ(s.tasks[0].name, "pick_up_the_blue_pentagonal_prism_and_place_it_in_the_bowl");
  EXPECT_EQ(s.pretrain_tasks, 5);
}

TEST(Suite, SpatialSuiteNamesTargetsByPlace) {
  const auto& s = get_suite("tabletop-spatial");
  ASSERT_EQ(s.tasks.size(), 10u);
  std::set<std::string> names;
  for (auto& t : s.tasks) {
    names.insert(t.instruction);
    EXPECT_NE(t.relation, Relation::kNone);
  }
  EXPECT_EQ(names.size(), 10u);
  EXPECT_EQ(s.tasks[0].instruction, "Pick up the red cube left of the bowl and place it in the bowl");
}

TEST(Suite, UnknownNamesAreClearErrors) {
  try {
    get_suite("libero-object");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("tabletop-object"), std::string::npos);
    EXPECT_EQ(e.subject(), "--suite");
  }
  const auto& s = get_suite("tabletop-object");
  EXPECT_THROW(find_task(s, "pick up the moon"), Error);
  EXPECT_THROW(find_task(s, "11"), Error);
  EXPECT_THROW(find_task(s, "0"), Error);
  EXPECT_THROW(parse_task_list(s, ""), Error);
  EXPECT_THROW(parse_task_list(s, "3-1"), Error);
}

TEST(Suite, TaskListsParse) {
  const auto& s = get_suite("tabletop-object");
  EXPECT_EQ(parse_task_list(s, "all").size(), 10u);
  EXPECT_EQ(parse_task_list(s, "pretrain"), (std::vector<int>{0, 1, 2, 3, 4}));
  EXPECT_EQ(parse_task_list(s, "adapt"), (std::vector<int>{5, 6, 7, 8, 9}));
  EXPECT_EQ(parse_task_list(s, "2-4, 9"), (std::vector<int>{1, 2, 3, 8}));
  EXPECT_EQ(parse_task_list(s, "pick_up_the_pink_cube_and_place_it_in_the_bowl"), (std::vector<int>{6}));
  EXPECT_EQ(find_task(s, "Pick up the red star block and place it in the bowl"), 4);
}

// every suite has the split core/task_split.h defines, which the training defaults and the CLI use
TEST(Suite, EverySuiteHasTheOnePretrainAdaptSplit) {
  for (const auto& name : suite_names()) {
    const auto& s = get_suite(name);
    EXPECT_EQ(s.pretrain_tasks, kPretrainTaskCount) << name;
    EXPECT_EQ(s.tasks.size(), size_t(kPretrainTaskCount + kAdaptTaskCount)) << name;
    const auto pretrain = pretrain_task_indices(), adapt = adapt_task_indices();
    EXPECT_EQ(parse_task_list(s, "pretrain"), std::vector<int>(pretrain.begin(), pretrain.end())) << name;
    EXPECT_EQ(parse_task_list(s, "adapt"), std::vector<int>(adapt.begin(), adapt.end())) << name;
  }
}

TEST(Suite, TrainingAndEvaluationSeedsNeverOverlap) {
  for (uint64_t i : {0ull, 1ull, 1000ull, (1ull << 39)}) {
    EXPECT_FALSE(is_eval_seed(train_seed(i)));
    EXPECT_TRUE(is_eval_seed(eval_seed(i)));
  }
  // the first evaluation scenes differ from every one of the first training scenes
  const auto& s = get_suite("tabletop-object");
  for (int e = 0; e < 5; ++e) {
    Scene ev = sample_scene(s, 0, eval_seed(e));
    for (int t = 0; t < 200; ++t) {
      Scene tr = sample_scene(s, 0, train_seed(t));
      bool same = true;
      for (size_t k = 0; k < ev.objects.size(); ++k) same = same && ev.objects[k].x == tr.objects[k].x;
      EXPECT_FALSE(same);
    }
  }
}

TEST(Suite, ScenesAreDeterministicAndValid) {
  for (const std::string name : {"tabletop-object", "tabletop-spatial"}) {
    const auto& s = get_suite(name);
    for (int task = 0; task < 10; ++task) {
      for (uint64_t seed = 0; seed < 50; ++seed) {
        Scene a = sample_scene(s, task, seed), b = sample_scene(s, task, seed);
        int active = 0;
        for (size_t k = 0; k < a.objects.size(); ++k) {
          EXPECT_EQ(a.objects[k].x, b.objects[k].x);
          EXPECT_EQ(a.objects[k].yaw, b.objects[k].yaw);
          if (!a.active[k]) continue;
          ++active;
          EXPECT_LT(std::abs(a.objects[k].x), 0.25);
          EXPECT_LT(std::abs(a.objects[k].y), 0.3);
          EXPECT_GT(std::hypot(a.objects[k].x - a.bowl.x, a.objects[k].y - a.bowl.y), 0.105);
          for (size_t j = 0; j < k; ++j)
            if (a.active[j]) {
              EXPECT_GT(std::hypot(a.objects[k].x - a.objects[j].x, a.objects[k].y - a.objects[j].y), 0.09);
            }
        }
        EXPECT_EQ(active, s.objects_per_scene);
        EXPECT_TRUE(a.active[s.tasks[task].target]);
        EXPECT_TRUE(relation_holds(s, task, a.objects, a.active, a.bowl))
            << name << " task " << task + 1 << " seed " << seed;
      }
    }
  }
}

TEST(Suite, ObjectScenesDrawFourDistinctDistractors) {
  const auto& s = get_suite("tabletop-object");
  std::set<std::vector<bool>> sets;
  for (uint64_t seed = 0; seed < 30; ++seed) sets.insert(sample_scene(s, 3, seed).active);
  EXPECT_GT(sets.size(), 10u);  // the distractors vary with the seed
}

TEST(Suite, SpatialRelationCheckRejectsAmbiguousLayouts) {
  const auto& s = get_suite("tabletop-spatial");
  Scene sc = sample_scene(s, 0, 1);  // red cube left of the bowl
  auto objs = sc.objects;
  std::swap(objs[0], objs[1]);  // now the target is right of the bowl
  EXPECT_FALSE(relation_holds(s, 0, objs, sc.active, sc.bowl));
}

}  // namespace omla::sim
