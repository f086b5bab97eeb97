#include "sim/expert.h"

#include <gtest/gtest.h>

#include "sim/recorder.h"

namespace omla::sim {

// The expert succeeds on a few training and evaluation seeds of every task of both suites
// (the benchmark measures 40 seeds per task).
TEST(Expert, SucceedsOnEveryTask) {
  EnvOptions o;
  o.render = false;
  for (const std::string name : {"tabletop-object", "tabletop-spatial"}) {
    Env env(name, o);
    int total = 0, ok = 0;
    for (int task = 0; task < 10; ++task) {
      int task_ok = 0;
      for (uint64_t seed : {train_seed(0), train_seed(1), eval_seed(0), eval_seed(1)}) {
        Episode e = run_expert_episode(env, task, seed);
        task_ok += e.success;
        ++total;
        if (e.success) {
          EXPECT_LT(e.steps(), o.max_steps);
          EXPECT_EQ(e.rewards.back(), 1);
        }
      }
      EXPECT_GE(task_ok, 3) << name << " task " << task + 1;
      ok += task_ok;
    }
    EXPECT_GE(ok, total * 95 / 100) << name;
  }
}

TEST(Expert, IsDeterministicForASeed) {
  EnvOptions o;
  o.render = false;
  Env env("tabletop-spatial", o);
  Episode a = run_expert_episode(env, 4, 11), b = run_expert_episode(env, 4, 11), c = run_expert_episode(env, 4, 12);
  EXPECT_EQ(a.actions, b.actions);
  EXPECT_EQ(a.states, b.states);
  EXPECT_NE(a.actions, c.actions);
  for (double v : a.actions) {
    EXPECT_GE(v, -1.0);
    EXPECT_LE(v, 1.0);
  }
}

}  // namespace omla::sim
