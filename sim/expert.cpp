#include "sim/expert.h"

#include <algorithm>
#include <cmath>

#include "core/check.h"

namespace omla::sim {

namespace {

constexpr double kPi = 3.14159265358979323846;

double wrap(double a) {
  while (a > kPi) a -= 2 * kPi;
  while (a < -kPi) a += 2 * kPi;
  return a;
}

// the salt of the expert's noise stream, apart from the scene's
constexpr uint64_t kExpertStream = 0x45585045525431ull;

}  // namespace

const char* Expert::phase_name(Phase p) {
  switch (p) {
    case Phase::kApproach:
      return "approach";
    case Phase::kDescend:
      return "descend";
    case Phase::kClose:
      return "close";
    case Phase::kLift:
      return "lift";
    case Phase::kCarry:
      return "carry";
    case Phase::kLower:
      return "lower";
    case Phase::kRelease:
      return "release";
    case Phase::kRetreat:
      return "retreat";
  }
  return "?";
}

Expert::Expert(const Env& env, const ExpertOptions& options)
    : options_(options), rng_(env.seed(), kExpertStream + uint64_t(env.task())) {
  target_ = options_.target >= 0 ? options_.target : env.suite().tasks.at(env.task()).target;
  OMLA_CHECK(target_ < int(env.suite().objects.size()) && env.scene().active[size_t(target_)], "target",
             "object " << target_ << " is not in the scene");
  for (int k = 0; k < 2; ++k) release_offset_[k] = noise(2.5 * options_.waypoint_noise);
  hover_z_ = 0.11 + noise(0.01);
  carry_z_ = 0.14 + noise(0.01);
  release_z_ = kBowlHeight + 0.035 + noise(0.005);
  plan_grasp(env);
}

void Expert::plan_grasp(const Env& env) {
  const SuiteSpec& suite = env.suite();
  const Scene& scene = env.scene();
  const GraspInfo g = shape_grasp(suite.objects[target_].shape);
  auto o = env.object_pos(target_);
  const double obj_yaw = env.object_yaw(target_);
  const double now = env.tcp_yaw();
  auto b = env.bowl_pos();
  double best_cost = 1e9;
  for (int k = -12; k <= 12; ++k) {
    double yaw = obj_yaw + g.yaw + k * g.symmetry;
    if (std::abs(yaw) > kPi - 0.05) continue;
    // the open fingers' centres, and how close they come to the other objects and the bowl wall
    double ax = -std::sin(yaw), ay = std::cos(yaw), reach = kFingerOpen + kFingerThickness / 2;
    double penalty = 0;
    for (double side : {-1.0, 1.0}) {
      double px = o[0] + side * reach * ax, py = o[1] + side * reach * ay;
      for (size_t j = 0; j < suite.objects.size(); ++j) {
        if (int(j) == target_ || !scene.active[j]) continue;
        auto q = env.object_pos(int(j));
        double d = std::hypot(px - q[0], py - q[1]) - shape_radius(suite.objects[j].shape);
        penalty += std::max(0.0, 0.03 - d);
      }
      double d = std::hypot(px - b[0], py - b[1]) - kBowlOuterRadius;
      penalty += std::max(0.0, 0.03 - d);
    }
    double cost = 100 * penalty + std::abs(wrap(yaw - now));
    if (cost < best_cost) {
      best_cost = cost;
      grasp_yaw_ = yaw;
    }
  }
  for (int k = 0; k < 2; ++k) grasp_offset_[k] = noise(options_.waypoint_noise);
  grasp_z_ = 0.012 + noise(0.002);
}

std::array<double, kActionDim> Expert::act(const Env& env) {
  const auto tcp = env.tcp_pos();
  const double yaw = env.tcp_yaw();
  const auto obj = env.object_pos(target_);
  const auto bowl = env.bowl_pos();
  std::array<double, 3> wp = tcp;
  double wyaw = grasp_yaw_;
  double grip = -1;
  double speed = 1.0;
  auto xy_err = [&](const std::array<double, 3>& w) { return std::hypot(w[0] - tcp[0], w[1] - tcp[1]); };

  auto grasp_point = [&](double z) {
    return std::array<double, 3>{obj[0] + grasp_offset_[0], obj[1] + grasp_offset_[1], obj[2] + z};
  };
  auto retry = [&] {
    ++retries_;
    plan_grasp(env);
    phase_ = Phase::kApproach;
  };

  switch (phase_) {
    case Phase::kApproach: {
      wp = grasp_point(hover_z_);
      if (xy_err(wp) < 0.008 && std::abs(tcp[2] - wp[2]) < 0.03 && std::abs(wrap(grasp_yaw_ - yaw)) < 0.06)
        phase_ = Phase::kDescend;
      break;
    }
    case Phase::kDescend: {
      wp = grasp_point(grasp_z_);
      speed = 0.7;
      if (std::abs(tcp[2] - wp[2]) < 0.006 && xy_err(wp) < 0.008) {
        phase_ = Phase::kClose;
        wait_ = 5 + int(rng_.below(uint64_t(options_.max_extra_wait) + 1));
      }
      break;
    }
    case Phase::kClose: {
      wp = grasp_point(grasp_z_);
      grip = 1;
      if (--wait_ <= 0) phase_ = Phase::kLift;
      break;
    }
    case Phase::kLift: {
      wp = {tcp[0], tcp[1], carry_z_};
      grip = 1;
      speed = 0.8;
      if (tcp[2] > carry_z_ - 0.03) {
        if (obj[2] < 0.03 && retries_ < options_.max_retries) retry();
        else phase_ = Phase::kCarry;
      }
      break;
    }
    case Phase::kCarry: {
      wp = {bowl[0] + release_offset_[0], bowl[1] + release_offset_[1], carry_z_};
      grip = 1;
      if (obj[2] < 0.03 && std::hypot(obj[0] - bowl[0], obj[1] - bowl[1]) > kBowlInnerRadius &&
          retries_ < options_.max_retries)
        retry();
      else if (xy_err(wp) < 0.012) phase_ = Phase::kLower;
      break;
    }
    case Phase::kLower: {
      wp = {bowl[0] + release_offset_[0], bowl[1] + release_offset_[1], bowl[2] + release_z_};
      grip = 1;
      speed = 0.7;
      if (std::abs(tcp[2] - wp[2]) < 0.01) {
        phase_ = Phase::kRelease;
        wait_ = 4 + int(rng_.below(uint64_t(options_.max_extra_wait) + 1));
      }
      break;
    }
    case Phase::kRelease: {
      wp = {bowl[0] + release_offset_[0], bowl[1] + release_offset_[1], bowl[2] + release_z_};
      grip = -1;
      if (--wait_ <= 0) phase_ = Phase::kRetreat;
      break;
    }
    case Phase::kRetreat: {
      wp = {tcp[0], tcp[1], 0.2};
      grip = -1;
      break;
    }
  }

  std::array<double, kActionDim> a{};
  const double scale = env.options().max_translation;
  // a straight line to the waypoint: the velocity is scaled as a whole, not clamped per axis, so every
  // action points at the waypoint (per-axis clamping made the far actions (+-1, +-1): only the quadrant of
  // the target, the signal a policy must learn where the target is from)
  std::array<double, 3> v{};
  double largest = 0;
  for (int k = 0; k < 3; ++k) {
    v[k] = 0.8 * (wp[k] - tcp[k]) / scale;
    largest = std::max(largest, std::abs(v[k]));
  }
  const double shrink = largest > speed ? speed / largest : 1.0;
  for (int k = 0; k < 3; ++k) a[k] = std::clamp(v[k] * shrink + noise(options_.action_noise), -1.0, 1.0);
  // yaw gets the same noise as translation: a noiseless yaw is near 0 on most steps, a spike no likelihood fits
  a[5] = std::clamp(0.8 * wrap(wyaw - yaw) / env.options().max_yaw + noise(options_.action_noise), -1.0, 1.0);
  a[6] = grip;
  return a;
}

}  // namespace omla::sim
