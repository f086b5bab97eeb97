// Headless rendering of a MuJoCo model through OSMesa: one GL context per Renderer (per worker).
#pragma once

#include <cstdint>
#include <memory>

struct mjModel_;
struct mjData_;

namespace omla::sim {

// A camera's pinhole intrinsics in pixels (square pixels, principal point at the image centre).
struct Intrinsics {
  int width = 0, height = 0;
  double fx = 0, fy = 0, cx = 0, cy = 0;
};
// From the camera's vertical field of view: fy = (H / 2) / tan(fovy / 2), fx = fy, cx = W / 2, cy = H / 2.
Intrinsics intrinsics_from_fovy(double fovy_degrees, int width, int height);

// Renders the model's cameras offscreen. The model's offscreen buffer (visual/global offwidth,
// offheight) must be at least width x height. Not thread-safe: use a Renderer from one thread at
// a time (it makes its context current before every render, so it can be created on one thread
// and used on another, but never concurrently).
class Renderer {
 public:
  Renderer(const mjModel_* m, int width, int height);
  ~Renderer();
  Renderer(const Renderer&) = delete;
  Renderer& operator=(const Renderer&) = delete;

  int width() const;
  int height() const;

  // Renders camera `camera_id` of the current state (call mj_forward or mj_step first).
  // rgb: (H, W, 3) uint8, top row first (nullptr to skip); depth_m: (H, W) float metres along the
  // optical axis, top row first (nullptr to skip). Throws omla::Error on a GL failure.
  void render(const mjModel_* m, mjData_* d, int camera_id, uint8_t* rgb, float* depth_m);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace omla::sim
