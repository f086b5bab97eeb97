// The scripted expert: approach, grasp, lift, carry, release, with noise on waypoints and timing.
//
// It reads privileged state (object and bowl poses) from the Env and outputs the same 7-d actions
// a policy would. The noise comes from Rng(seed, stream) apart from the scene's stream, so demos
// of one seed are reproducible and differ between seeds.
#pragma once

#include <array>
#include <cstdint>
#include <string>

#include "core/random.h"
#include "sim/env.h"

namespace omla::sim {

// Bumped whenever the expert's motion changes, so recorded demos (and stages keyed by them) are redone.
// 2: straight lines to each waypoint (velocity scaled as a whole, not clamped per axis).
constexpr int kExpertVersion = 2;

struct ExpertOptions {
  double waypoint_noise = 0.004;  // uniform +- noise on grasp and release points (m)
  double action_noise = 0.05;     // uniform +- noise added to the translation and yaw actions
  int max_extra_wait = 4;         // extra steps drawn in [0, max_extra_wait] at each wait (grasp, release)
  int max_retries = 2;            // re-grasps after a failed lift
  int target = -1;                // the object to pick: -1 = the task's target (another: a confused policy, for tests)
  // fraction of demos in which the target slips out of the closed fingers once, at the first lift (set down
  // slip_distance aside), so the demo shows the expert's check and its re-grasp: the recovery a policy needs
  // after a missed grasp, which a precise expert otherwise never shows (0 = none; the demos' labels stay the
  // expert's own actions)
  double slip_rate = 0;
  double slip_distance = 0.06;  // (m) how far aside the target lands (clear of the fingers and the palm)
};

class Expert {
 public:
  enum class Phase { kApproach, kDescend, kClose, kLift, kCarry, kLower, kRelease, kRetreat };

  // Plans for the episode env was just reset to (its task, scene and seed).
  Expert(const Env& env, const ExpertOptions& options = {});

  // The next action for the current state.
  std::array<double, kActionDim> act(const Env& env);

  Phase phase() const { return phase_; }
  int retries() const { return retries_; }
  static const char* phase_name(Phase p);

 private:
  void plan_grasp(const Env& env);
  double noise(double amplitude) { return amplitude * (2 * rng_.uniform() - 1); }

  ExpertOptions options_;
  Rng rng_;
  int target_ = 0;
  Phase phase_ = Phase::kApproach;
  int wait_ = 0;  // steps left in a timed phase
  int retries_ = 0;
  double grasp_yaw_ = 0;
  std::array<double, 3> grasp_offset_{};    // noise on the grasp point
  std::array<double, 3> release_offset_{};  // noise on the release point
  double grasp_z_ = 0.01, hover_z_ = 0.12, carry_z_ = 0.14, release_z_ = 0.085;
};

}  // namespace omla::sim
