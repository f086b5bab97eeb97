#include "formats/synthetic_store.h"

#include <cmath>
#include <vector>

#include "core/progress.h"
#include "core/random.h"
#include "formats/episode_writer.h"

namespace omla::formats {

void write_synthetic_store(const std::string& path, const SyntheticStoreOptions& o, bool overwrite) {
  StoreSpec spec;
  spec.fps = 20;
  const int S = o.image_size;
  for (const char* cam : {"observation.images.agentview", "observation.images.eye_in_hand"})
    spec.features.push_back({cam, dtype_u8(), {S, S, 3}, {"height", "width", "channel"}, Compressor::parse(o.image_codec, "image codec")});
  Compressor low = Compressor::parse(o.lowdim_codec, "low-dim codec");
  spec.features.push_back({"observation.state.joint", dtype_f32(), {7}, {}, low});
  spec.features.push_back({"observation.state.gripper", dtype_f32(), {2}, {}, low});
  spec.features.push_back({"action", dtype_f32(), {7}, {}, low});
  auto writer = EpisodeWriter::create(path, spec, overwrite);
  std::vector<int64_t> tasks;
  for (int64_t t = 0; t < o.tasks; ++t) tasks.push_back(writer->add_task("synthetic task " + std::to_string(t) + ": move the block"));
  Progress progress("synth", o.episodes, "episodes");
  Rng rng(o.seed);
  for (int64_t e = 0; e < o.episodes; ++e) {
    int64_t T = std::max<int64_t>(1, o.steps + rng.range(-o.steps / 10, o.steps / 10));
    std::vector<uint8_t> agent(size_t(T * S * S * 3)), wrist(agent.size());
    std::vector<float> joint(size_t(T * 7)), grip(size_t(T * 2)), action(size_t(T * 7));
    double phase = rng.uniform() * 6.28;
    for (int64_t t = 0; t < T; ++t) {
      // a flat table, a moving block and some shading: compresses like a render, not like noise
      int bx = int(S / 4 + (S / 2) * (0.5 + 0.5 * std::sin(phase + 0.03 * t))), by = S / 2;
      for (int y = 0; y < S; ++y)
        for (int x = 0; x < S; ++x) {
          size_t p = size_t(((t * S + y) * S + x) * 3);
          bool block = std::abs(x - bx) < S / 12 && std::abs(y - by) < S / 12;
          uint8_t shade = uint8_t(120 + (y * 60) / S);
          agent[p] = block ? 200 : shade;
          agent[p + 1] = block ? 40 : uint8_t(shade - 20);
          agent[p + 2] = block ? 40 : uint8_t(shade - 40);
          wrist[p] = uint8_t(shade / 2 + (block ? 100 : 0));
          wrist[p + 1] = uint8_t(shade / 2);
          wrist[p + 2] = uint8_t(shade / 3);
        }
      for (int j = 0; j < 7; ++j) {
        joint[size_t(t * 7 + j)] = float(std::sin(phase + 0.05 * t + j));
        action[size_t(t * 7 + j)] = float(0.5 * std::cos(phase + 0.05 * t + j));
      }
      grip[size_t(t * 2)] = grip[size_t(t * 2 + 1)] = float(t > T / 2 ? 0.01 : 0.04);
    }
    EpisodeData ep(T);
    ep.task = tasks[size_t(e % o.tasks)];
    ep.set("observation.images.agentview", agent);
    ep.set("observation.images.eye_in_hand", wrist);
    ep.set("observation.state.joint", joint);
    ep.set("observation.state.gripper", grip);
    ep.set("action", action);
    writer->append(ep);
    writer->commit();
    progress.advance();
  }
  progress.finish();
}

}  // namespace omla::formats
