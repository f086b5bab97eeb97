// The MJCF model of a suite: table, bowl, the suite's objects, the parallel-jaw gripper and two cameras.
//
// One model per suite (every scene of a suite has the same bodies; objects a scene does not use
// are parked out of sight), so the state size is the same for all tasks of a suite and one render
// context serves every episode of a worker.
#pragma once

#include <string>

#include "sim/suite.h"

namespace omla::sim {

// Physics and camera settings baked into the model.
struct ModelOptions {
  double timestep = 0.005;    // physics step (s)
  int offscreen_width = 128;  // offscreen buffer (at least the largest rendered image)
  int offscreen_height = 128;
  int multisamples = 0;          // offscreen anti-aliasing samples (0 = off; 4 looks smoother, costs ~30% render time)
  double agentview_fovy = 50;    // degrees
  double eye_in_hand_fovy = 75;  // degrees
};

// Gripper geometry (m) shared with the env and the expert. The gripper body's origin is the grasp
// point (TCP) between the finger tips; the fingers close along the gripper's local y axis.
constexpr double kFingerOpen = 0.045;       // each finger's slide travel: jaw gap = 2 * finger position
constexpr double kFingerThickness = 0.012;  // along y
constexpr double kFingerLength = 0.07;      // the fingers span z in [0, kFingerLength] above the TCP
constexpr double kGripperMass = 0.35;       // palm (kg)

std::string model_xml(const SuiteSpec& suite, const ModelOptions& options = {});

}  // namespace omla::sim
