#include "formats/synthetic_store.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "core/progress.h"
#include "core/random.h"
#include "formats/episode_writer.h"

namespace omla::formats {

void synthetic_frame(uint8_t* dst, int S, int camera, double phase, int64_t t, Rng& rng) {
  // a shaded table, a moving block and a little sensor noise: compresses like a render, not like noise
  int bx = int(S / 4 + (S / 2) * (0.5 + 0.5 * std::sin(phase + 0.03 * double(t)))), by = camera ? S / 3 : S / 2;
  int half = camera ? S / 6 : S / 12;
  for (int y = 0; y < S; ++y)
    for (int x = 0; x < S; ++x) {
      uint8_t* p = dst + size_t((y * S + x) * 3);
      bool block = std::abs(x - bx) < half && std::abs(y - by) < half;
      int shade = 110 + (y * 70) / S + ((x / 16 + y / 16) % 2) * 6;
      int noise = int(rng.next() & 7) - 3;
      p[0] = uint8_t(std::clamp((block ? 205 : shade) + noise, 0, 255));
      p[1] = uint8_t(std::clamp((block ? 45 : shade - 18) + noise, 0, 255));
      p[2] = uint8_t(std::clamp((block ? 40 : shade - 40 + camera * 30) + noise, 0, 255));
    }
}

void write_synthetic_store(const std::string& path, const SyntheticStoreOptions& o, bool overwrite) {
  StoreSpec spec;
  spec.fps = 20;
  const int S = o.image_size;
  const auto& cameras = default_camera_keys();   // agent view, wrist
  const auto& proprio = default_proprio_keys();  // joint (7), gripper (2)
  for (const auto& cam : cameras)
    spec.features.push_back({cam,
                             dtype_u8(),
                             {S, S, 3},
                             {"height", "width", "channel"},
                             Compressor::parse(o.image_codec, "--image-codec")});
  Compressor low = Compressor::parse(o.lowdim_codec, "--lowdim-codec");
  spec.features.push_back({proprio[0], dtype_f32(), {7}, {}, low});
  spec.features.push_back({proprio[1], dtype_f32(), {2}, {}, low});
  spec.features.push_back({"action", dtype_f32(), {7}, {}, low});
  // written aside and moved into place at the end: a killed run leaves the old store (or none), never a part
  auto writer = EpisodeWriter::create_staged(path, spec, overwrite);
  std::vector<int64_t> tasks;
  for (int64_t t = 0; t < o.tasks; ++t)
    tasks.push_back(writer->add_task("synthetic task " + std::to_string(t) + ": move the block"));
  Progress progress("synth", o.episodes, "episodes");
  Rng rng(o.seed);
  for (int64_t e = 0; e < o.episodes; ++e) {
    int64_t T = std::max<int64_t>(1, o.steps + rng.range(-o.steps / 10, o.steps / 10));
    std::vector<uint8_t> agent(size_t(T * S * S * 3)), wrist(agent.size());
    std::vector<float> joint(size_t(T * 7)), grip(size_t(T * 2)), action(size_t(T * 7));
    double phase = rng.uniform() * 6.28;
    for (int64_t t = 0; t < T; ++t) {
      synthetic_frame(agent.data() + size_t(t * S * S * 3), S, 0, phase, t, rng);
      synthetic_frame(wrist.data() + size_t(t * S * S * 3), S, 1, phase, t, rng);
      for (int j = 0; j < 7; ++j) {
        joint[size_t(t * 7 + j)] = float(std::sin(phase + 0.05 * t + j));
        action[size_t(t * 7 + j)] = float(0.5 * std::cos(phase + 0.05 * t + j));
      }
      grip[size_t(t * 2)] = grip[size_t(t * 2 + 1)] = float(t > T / 2 ? 0.01 : 0.04);
    }
    EpisodeData ep(T);
    ep.task = tasks[size_t(e % o.tasks)];
    ep.set(cameras[0], agent);
    ep.set(cameras[1], wrist);
    ep.set(proprio[0], joint);
    ep.set(proprio[1], grip);
    ep.set("action", action);
    writer->append(ep);
    writer->commit();
    progress.advance();
  }
  writer->finish();
  progress.finish();
}

}  // namespace omla::formats
