#include "sim/episode.h"

#include <cmath>

#include "core/check.h"

namespace omla::sim {

void depth_to_millimetres(const float* metres, size_t n, uint16_t* out) {
  for (size_t i = 0; i < n; ++i) {
    float m = metres[i];
    out[i] = (std::isfinite(m) && m > 0 && m <= 65.535f) ? uint16_t(std::lround(m * 1000.0f)) : uint16_t(0);
  }
}

RgbdFrame rgbd_frame(const Episode& e, const std::string& camera, int t) {
  OMLA_CHECK(camera == "agentview" || camera == "eye_in_hand", "camera",
             "unknown camera '" << camera << "'; cameras: agentview, eye_in_hand");
  OMLA_CHECK(t >= 0 && t < e.steps(), "frame", "frame " << t << " out of range 0-" << e.steps() - 1);
  const bool agent = camera == "agentview";
  const auto& depth = agent ? e.agentview_depth : e.eye_in_hand_depth;
  OMLA_CHECK(!depth.empty(), "depth", "the episode has no depth images; record with depth enabled");
  const size_t px = size_t(e.height) * e.width;
  RgbdFrame f;
  f.timestamp = e.timestamps[t];
  f.height = e.height;
  f.width = e.width;
  f.rgb = (agent ? e.agentview_rgb : e.eye_in_hand_rgb).data() + px * 3 * t;
  f.depth.resize(px);
  depth_to_millimetres(depth.data() + px * t, px, f.depth.data());
  return f;
}

}  // namespace omla::sim
