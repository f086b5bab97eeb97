#include "sim/render.h"

#include <GL/osmesa.h>
#include <mujoco/mujoco.h>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <mutex>
#include <vector>

#include "core/check.h"

namespace omla::sim {

namespace {
// GL loading inside mjr_makeContext and OSMesa context creation touch process-wide state.
std::mutex& gl_setup_mutex() {
  static std::mutex m;
  return m;
}
}  // namespace

Intrinsics intrinsics_from_fovy(double fovy_degrees, int width, int height) {
  Intrinsics k;
  k.width = width;
  k.height = height;
  k.fy = 0.5 * height / std::tan(0.5 * fovy_degrees * 3.14159265358979323846 / 180.0);
  k.fx = k.fy;
  k.cx = 0.5 * width;
  k.cy = 0.5 * height;
  return k;
}

struct Renderer::Impl {
  int width = 0, height = 0;
  OSMesaContext ctx = nullptr;
  std::vector<uint8_t> framebuffer;  // (H, W, 4) the OSMesa default buffer; MuJoCo draws to its own FBO
  mjvScene scene;
  mjvOption option;
  mjvCamera camera;
  mjrContext context;
  bool scene_made = false, context_made = false;
  std::vector<uint8_t> rgb_flip;  // (H, W, 3) bottom-up read-back
  std::vector<float> depth_flip;  // (H, W) bottom-up z-buffer values

  void make_current() {
    if (OSMesaGetCurrentContext() == ctx) return;
    OMLA_CHECK(OSMesaMakeCurrent(ctx, framebuffer.data(), GL_UNSIGNED_BYTE, width, height), "render",
               "OSMesaMakeCurrent failed for a " << width << "x" << height << " buffer");
  }
};

Renderer::Renderer(const mjModel* m, int width, int height) : impl_(new Impl) {
  OMLA_CHECK(width > 0 && height > 0 && width <= 4096 && height <= 4096, "image size",
             "image size must be 1-4096 pixels, got " << width << "x" << height);
  OMLA_CHECK(width <= m->vis.global.offwidth && height <= m->vis.global.offheight, "image size",
             "image " << width << "x" << height << " exceeds the model's offscreen buffer " << m->vis.global.offwidth
                      << "x" << m->vis.global.offheight);
  auto& s = *impl_;
  s.width = width;
  s.height = height;
  s.framebuffer.assign(size_t(width) * height * 4, 0);
  std::lock_guard<std::mutex> lock(gl_setup_mutex());
  // llvmpipe rasterises in the calling thread with 0 helper threads: best when one worker runs per
  // core (a 128x128 image is too small to gain from helpers). An explicit LP_NUM_THREADS wins.
  setenv("LP_NUM_THREADS", "0", 0);
  s.ctx = OSMesaCreateContextExt(OSMESA_RGBA, 24, 8, 0, nullptr);
  OMLA_CHECK(s.ctx != nullptr, "render",
             "OSMesaCreateContextExt failed: no headless OpenGL (is libosmesa6 installed?)");
  try {
    s.make_current();
    mjv_defaultScene(&s.scene);
    mjv_defaultOption(&s.option);
    mjv_defaultCamera(&s.camera);
    mjr_defaultContext(&s.context);
    mjv_makeScene(m, &s.scene, 1000);
    s.scene_made = true;
    mjr_makeContext(m, &s.context, mjFONTSCALE_50);
    s.context_made = true;
    OMLA_CHECK(s.context.offWidth >= width && s.context.offHeight >= height, "render",
               "MuJoCo could not make a " << width << "x" << height << " offscreen buffer");
    mjr_setBuffer(mjFB_OFFSCREEN, &s.context);
    OMLA_CHECK(s.context.currentBuffer == mjFB_OFFSCREEN, "render", "MuJoCo's offscreen framebuffer is not available");
  } catch (...) {
    if (s.context_made) mjr_freeContext(&s.context);
    if (s.scene_made) mjv_freeScene(&s.scene);
    OSMesaDestroyContext(s.ctx);
    throw;
  }
  // cheap, consistent images: no shadows, reflections, skybox or haze
  s.scene.flags[mjRND_SHADOW] = 0;
  s.scene.flags[mjRND_REFLECTION] = 0;
  s.scene.flags[mjRND_SKYBOX] = 0;
  s.scene.flags[mjRND_FOG] = 0;
  s.scene.flags[mjRND_HAZE] = 0;
  s.camera.type = mjCAMERA_FIXED;
  s.rgb_flip.resize(size_t(width) * height * 3);
  s.depth_flip.resize(size_t(width) * height);
}

Renderer::~Renderer() {
  auto& s = *impl_;
  if (s.ctx) {
    OSMesaMakeCurrent(s.ctx, s.framebuffer.data(), GL_UNSIGNED_BYTE, s.width, s.height);
    mjr_freeContext(&s.context);
    mjv_freeScene(&s.scene);
    OSMesaDestroyContext(s.ctx);
  }
}

int Renderer::width() const { return impl_->width; }
int Renderer::height() const { return impl_->height; }

void Renderer::render(const mjModel* m, mjData* d, int camera_id, uint8_t* rgb, float* depth_m) {
  auto& s = *impl_;
  OMLA_CHECK(camera_id >= 0 && camera_id < m->ncam, "camera",
             "camera id " << camera_id << " out of range 0-" << m->ncam - 1);
  s.make_current();
  s.camera.fixedcamid = camera_id;
  mjv_updateScene(m, d, &s.option, nullptr, &s.camera, mjCAT_ALL, &s.scene);
  mjrRect viewport = {0, 0, s.width, s.height};
  mjr_setBuffer(mjFB_OFFSCREEN, &s.context);
  mjr_render(viewport, &s.scene, &s.context);
  mjr_readPixels(rgb ? s.rgb_flip.data() : nullptr, depth_m ? s.depth_flip.data() : nullptr, viewport, &s.context);
  GLenum err = glGetError();
  OMLA_CHECK(err == GL_NO_ERROR, "render",
             "OpenGL error 0x" << std::hex << err << " while rendering camera " << camera_id);
  const int w = s.width, h = s.height;
  if (rgb) {
    for (int r = 0; r < h; ++r)
      std::memcpy(rgb + size_t(r) * w * 3, s.rgb_flip.data() + size_t(h - 1 - r) * w * 3, size_t(w) * 3);
  }
  if (depth_m) {
    // z-buffer value to metres (MuJoCo's perspective projection with near/far from the model)
    const double extent = m->stat.extent;
    const double znear = m->vis.map.znear * extent, zfar = m->vis.map.zfar * extent;
    for (int r = 0; r < h; ++r) {
      const float* src = s.depth_flip.data() + size_t(h - 1 - r) * w;
      float* dst = depth_m + size_t(r) * w;
      for (int c = 0; c < w; ++c) dst[c] = float(znear / (1.0 - src[c] * (1.0 - znear / zfar)));
    }
  }
}

}  // namespace omla::sim
