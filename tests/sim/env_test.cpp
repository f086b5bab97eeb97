#include "sim/env.h"

#include <gtest/gtest.h>
#include <mujoco/mujoco.h>

#include <cmath>
#include <limits>
#include <thread>

#include "core/check.h"
#include "core/sha256.h"
#include "sim/expert.h"

namespace omla::sim {

namespace {

EnvOptions small_images() {
  EnvOptions o;
  o.width = 64;
  o.height = 64;
  return o;
}

// a fixed pseudo-random action sequence
std::array<double, kActionDim> wiggle(int t) {
  return {0.6 * std::sin(0.3 * t), 0.5 * std::cos(0.2 * t), -0.4, 0.9, -0.9,
          0.7 * std::sin(0.1 * t), t % 20 < 10 ? -1.0 : 1.0};
}

std::string digest(const Observation& o) {
  std::string s(o.agentview_rgb.begin(), o.agentview_rgb.end());
  s.append(o.eye_in_hand_rgb.begin(), o.eye_in_hand_rgb.end());
  s.append(reinterpret_cast<const char*>(o.joint_states.data()), sizeof(double) * 7);
  s.append(reinterpret_cast<const char*>(o.gripper_qpos.data()), sizeof(double) * 2);
  return s;
}

const std::array<double, kActionDim> kOpen = {0, 0, 0, 0, 0, 0, -1};
const std::array<double, kActionDim> kClosed = {0, 0, 0, 0, 0, 0, 1};

}  // namespace

TEST(Env, SameSeedGivesTheSameObservationBytes) {
  Env a("tabletop-object", small_images()), b("tabletop-object", small_images());
  std::string da = digest(a.reset(2, 7)), db = digest(b.reset(2, 7));
  EXPECT_EQ(da, db);
  for (int t = 0; t < 15; ++t) {
    auto ra = a.step(wiggle(t)), rb = b.step(wiggle(t));
    ASSERT_EQ(digest(ra.obs), digest(rb.obs)) << "step " << t;
  }
  // and again on the same env after a reset
  EXPECT_EQ(digest(a.reset(2, 7)), da);
  EXPECT_NE(digest(a.reset(2, 8)), da);
}

TEST(Env, ObservationShapesAndProprioception) {
  EnvOptions o = small_images();
  o.depth = true;
  Env env("tabletop-spatial", o);
  Observation obs = env.reset(0, 0);
  EXPECT_EQ(obs.agentview_rgb.size(), 64u * 64 * 3);
  EXPECT_EQ(obs.eye_in_hand_rgb.size(), 64u * 64 * 3);
  ASSERT_EQ(obs.agentview_depth.size(), 64u * 64);
  // the agent-view camera sees the table 0.3-1.5 m away
  float centre = obs.agentview_depth[32 * 64 + 32];
  EXPECT_GT(centre, 0.3f);
  EXPECT_LT(centre, 1.5f);
  EXPECT_NEAR(obs.ee_pos[2], env.scene().gripper[2], 0.02);
  EXPECT_NEAR(obs.gripper_qpos[0] + obs.gripper_qpos[1], 2 * kFingerOpen, 0.005);
  EXPECT_EQ(obs.joint_states[0], obs.ee_pos[0]);
  // images are not blank and the two cameras differ
  int lo = 255, hi = 0;
  for (uint8_t v : obs.agentview_rgb) lo = std::min<int>(lo, v), hi = std::max<int>(hi, v);
  EXPECT_GT(hi - lo, 100);
  EXPECT_NE(obs.agentview_rgb, obs.eye_in_hand_rgb);
  Intrinsics k = env.intrinsics(kAgentView);
  EXPECT_NEAR(k.fy, 32 / std::tan(25 * M_PI / 180), 1e-9);
  EXPECT_EQ(k.cx, 32);
}

TEST(Env, TargetColourIsVisibleInTheAgentView) {
  // every task's target shows as a patch of its own colour in the first 128x128 frame
  for (const std::string name : {"tabletop-object", "tabletop-spatial"}) {
    Env env(name);
    for (int task = 0; task < 10; task += 3) {
      Observation obs = env.reset(task, 0);
      const auto& rgba = env.suite().objects[env.suite().tasks[task].target].rgba;
      int close = 0;
      for (size_t p = 0; p < obs.agentview_rgb.size(); p += 3) {
        double d = 0;
        for (int c = 0; c < 3; ++c) d += std::abs(obs.agentview_rgb[p + c] / 255.0 - rgba[c]);
        close += d < 0.35;
      }
      EXPECT_GE(close, 12) << name << " task " << task + 1;
    }
  }
}

TEST(Env, BadActionsAreClearErrors) {
  EnvOptions o;
  o.render = false;
  Env env("tabletop-object", o);
  EXPECT_THROW(env.step(std::vector<double>(7, 0.0)), Error);  // before reset
  env.reset(0, 0);
  EXPECT_THROW(env.step(std::vector<double>(6, 0.0)), Error);
  EXPECT_THROW(env.step(std::vector<double>(8, 0.0)), Error);
  std::vector<double> nan(7, 0.0);
  nan[2] = std::numeric_limits<double>::quiet_NaN();
  try {
    env.step(nan);
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.subject(), "action");
    EXPECT_NE(std::string(e.what()).find("action[2]"), std::string::npos);
  }
  std::vector<double> inf(7, 0.0);
  inf[6] = std::numeric_limits<double>::infinity();
  EXPECT_THROW(env.step(inf), Error);
  // out-of-range values are clipped, not errors
  EXPECT_NO_THROW(env.step(std::vector<double>{5, -5, 3, 0, 0, 9, -2}));
  EXPECT_THROW(env.reset(10, 0), Error);
  EXPECT_THROW(env.reset("no such task", 0), Error);
  EXPECT_THROW(Env("tabletop-nothing", o), Error);
  EnvOptions bad = o;
  bad.timestep = 0.003;  // 1/20 s is not a whole number of 3 ms steps
  EXPECT_THROW(Env("tabletop-object", bad), Error);
}

// a slip's move: the object lands where asked, on the table, at rest, its yaw kept; a bad object is an error
TEST(Env, MoveObjectSetsItDownWhereAskedAtRest) {
  EnvOptions o;
  o.render = false;
  Env env("tabletop-object", o);
  EXPECT_THROW(env.move_object(0, 0, 0), Error);  // before reset
  env.reset(2, 7);
  const int target = env.suite().tasks[2].target;
  const double yaw = env.object_yaw(target);
  env.move_object(target, 0.05, -0.1);
  auto p = env.object_pos(target);
  EXPECT_NEAR(p[0], 0.05, 1e-9);
  EXPECT_NEAR(p[1], -0.1, 1e-9);
  EXPECT_NEAR(env.object_yaw(target), yaw, 1e-9);
  for (double v : env.object_velocity(target)) EXPECT_EQ(v, 0.0);
  for (int k = 0; k < 10; ++k) env.step(kOpen);
  p = env.object_pos(target);
  EXPECT_NEAR(p[0], 0.05, 2e-3) << "it lies still on the table";
  EXPECT_LT(p[2], 0.01);
  try {
    env.move_object(99, 0, 0);
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.subject(), "object");
  }
  EXPECT_THROW(env.move_object(target, std::nan(""), 0), Error);
}

TEST(Env, StepLimitEndsTheEpisode) {
  EnvOptions o;
  o.render = false;
  o.max_steps = 5;
  Env env("tabletop-object", o);
  env.reset(0, 0);
  StepResult r;
  for (int t = 0; t < 5; ++t) r = env.step(std::vector<double>(7, 0.0));
  EXPECT_TRUE(r.done);
  EXPECT_FALSE(r.success);
  EXPECT_THROW(env.step(std::vector<double>(7, 0.0)), Error);  // over: reset first
}

TEST(Env, SuccessNeedsTheTargetInTheBowlAndTheGripperOpen) {
  EnvOptions o;
  o.render = false;
  Env env("tabletop-object", o);
  env.reset(6, 3);  // pink cube
  EXPECT_FALSE(env.success());
  const mjModel* m = env.model();
  const int target = env.suite().tasks[6].target;
  const int adr = m->jnt_qposadr[mj_name2id(m, mjOBJ_JOINT, ("obj" + std::to_string(target) + "_joint").c_str())];
  auto state = env.state();
  auto bowl = env.bowl_pos();
  // drop the target just above the bowl floor
  state[adr] = bowl[0];
  state[adr + 1] = bowl[1];
  state[adr + 2] = bowl[2] + kBowlFloor + 0.005;
  env.set_state(state);
  StepResult r;
  for (int t = 0; t < 10 && !r.done; ++t) r = env.step(kOpen);
  EXPECT_TRUE(r.success);
  EXPECT_TRUE(r.done);
  // the same placement next to the bowl is no success
  env.reset(6, 3);
  state = env.state();
  state[adr] = bowl[0] + 0.2;
  state[adr + 1] = bowl[1];
  env.set_state(state);
  for (int t = 0; t < 10; ++t) EXPECT_FALSE(env.step(kOpen).success);
  // in the bowl but with the gripper closed: no success
  env.reset(6, 3);
  state = env.state();
  state[adr] = bowl[0];
  state[adr + 1] = bowl[1];
  state[adr + 2] = bowl[2] + kBowlFloor + 0.005;
  env.set_state(state);
  for (int t = 0; t < 10; ++t) EXPECT_FALSE(env.step(kClosed).success);
  EXPECT_THROW(env.set_state(std::vector<double>(3, 0.0)), Error);
}

TEST(Env, GraspingIsByFrictionOnly) {
  EnvOptions o;
  o.render = false;
  Env env("tabletop-object", o);
  const mjModel* m = env.model();
  // the only equality constraint welds the gripper to its mocap target; no object is ever attached
  ASSERT_EQ(m->neq, 1);
  EXPECT_EQ(m->eq_obj1id[0], mj_name2id(m, mjOBJ_BODY, "gripper_mocap"));
  EXPECT_EQ(m->eq_obj2id[0], mj_name2id(m, mjOBJ_BODY, "gripper"));
  for (int i = 0; i < 10; ++i) {
    int b = mj_name2id(m, mjOBJ_BODY, ("obj" + std::to_string(i)).c_str());
    EXPECT_EQ(m->body_mocapid[b], -1);
    EXPECT_EQ(m->body_weldid[b], b);  // a free body, not welded to anything
  }
  env.reset(4, 2);  // red star block
  Expert expert(env);
  const int target = env.suite().tasks[4].target;
  bool carried = false;
  for (int t = 0; t < 300 && !env.done(); ++t) {
    env.step(expert.act(env));
    if (expert.phase() == Expert::Phase::kCarry && env.object_pos(target)[2] > 0.08) {
      carried = true;
      // in the air, held only by finger contacts: both fingers touch it
      const mjData* d = env.data();
      int left = 0, right = 0, other = 0;
      int body = mj_name2id(m, mjOBJ_BODY, ("obj" + std::to_string(target)).c_str());
      for (int c = 0; c < d->ncon; ++c) {
        int b1 = m->geom_bodyid[d->contact[c].geom1], b2 = m->geom_bodyid[d->contact[c].geom2];
        if (b1 != body && b2 != body) continue;
        std::string peer = mj_id2name(m, mjOBJ_BODY, b1 == body ? b2 : b1);
        left += peer == "finger_left";
        right += peer == "finger_right";
        other += peer != "finger_left" && peer != "finger_right";
      }
      EXPECT_GT(left, 0);
      EXPECT_GT(right, 0);
      EXPECT_EQ(other, 0);
    }
  }
  EXPECT_TRUE(carried);
  EXPECT_TRUE(env.success());
}

TEST(Env, ThreadsGiveTheSameResultsAsOneThread) {
  auto run = [](int task, uint64_t seed) {
    Env env("tabletop-object", small_images());
    std::string h = digest(env.reset(task, seed));
    Expert expert(env);
    StepResult r;
    for (int t = 0; t < 40; ++t) {
      r = env.step(expert.act(env));
      h = sha256_hex(h + digest(r.obs));
      if (r.done) break;
    }
    return h;
  };
  std::string serial[2] = {run(1, 5), run(8, 6)};
  std::string parallel[2];
  std::thread t0([&] { parallel[0] = run(1, 5); });
  std::thread t1([&] { parallel[1] = run(8, 6); });
  t0.join();
  t1.join();
  EXPECT_EQ(serial[0], parallel[0]);
  EXPECT_EQ(serial[1], parallel[1]);
  EXPECT_NE(serial[0], serial[1]);
}

}  // namespace omla::sim
