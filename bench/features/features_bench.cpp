// omla_bench_features: feature caching frames/s (features::cache_features end to end: store reading,
// the frozen encoder, writing and committing the cache) and the encoder alone on preloaded batches, for
// both model presets, per thread count; GFLOP per frame (counted over one encode_frames call), achieved
// GFLOP/s and the fraction of the sgemm peak measured right before, with the same thread count.
// Prints a markdown table.
//   omla_bench_features [--presets small,paper] [--encoders A0] [--threads 1,2] [--frames 0]
//                       [--seconds 2] [--batch 0] [--dir /tmp]      (0 = the preset's default; --help)
#include <torch/torch.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <string>
#include <vector>

#include "bench/bench_cli.h"
#include "bench/torch_bench.h"
#include "core/progress.h"
#include "core/thread_pool.h"
#include "core/version.h"
#include "features/cache_writer.h"
#include "formats/episode_store.h"
#include "formats/synthetic_store.h"
#include "model/policy.h"

using namespace omla;

namespace {

namespace fs = std::filesystem;

// defaults per preset, so that a whole run stays near a minute and a half on 2 cores: the paper
// encoder runs at a few frames/s per core, the small one at about a thousand
int64_t default_frames(const std::string& preset) { return preset == "paper" ? 100 : 2048; }
int default_batch(const std::string& preset) { return preset == "paper" ? 16 : 64; }

struct Row {
  std::string preset, encoder;
  int threads = 0;
  int batch = 0;           // frames per forward pass, both ways
  int64_t frames = 0;      // frames cached end to end
  double gflop_frame = 0;  // counted forward FLOPs per frame / 1e9
  double encode_fps = 0;   // encode_frames on a preloaded batch
  double cache_fps = 0;    // cache_features end to end
  double peak = 0;         // sgemm GFLOP/s, same threads
};

// One preloaded batch of the store's first `n` frames: the policy's inputs.
struct Batch {
  std::vector<torch::Tensor> images;  // per camera (n, H, W, 3) uint8
  torch::Tensor proprio;              // (n, proprio_dim)
  torch::Tensor task;                 // (text_dim)
};

Batch preload(const formats::EpisodeStore& store, const features::FeatureCacheOptions& o, const model::PolicyConfig& c,
              int64_t n) {
  Batch b;
  for (auto& cam : o.cameras) {
    auto t = torch::empty({n, c.image_size, c.image_size, 3}, torch::kUInt8);
    store.array(cam).read_rows(0, n, t.data_ptr());
    b.images.push_back(t);
  }
  std::vector<torch::Tensor> parts;
  for (auto& key : o.proprio) {
    const auto& a = store.array(key);
    auto t = torch::empty({n, a.meta().row_elements()}, torch::kFloat32);
    a.read_rows(0, n, t.data_ptr());
    parts.push_back(t);
  }
  b.proprio = torch::cat(parts, 1);
  b.task = torch::randn({c.text_dim});
  return b;
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string> presets = {"small", "paper"}, encoders = {"A0"};
  std::vector<int> threads = {1, 2};
  int64_t frames_flag = 0;  // 0 = default_frames(preset)
  double min_s = 2.0;
  int batch_flag = 0;  // 0 = default_batch(preset)
  std::string dir = fs::temp_directory_path().string();
  bench::Cli cli(argc, argv, "omla_bench_features",
                 "Feature caching frames/s end to end and the encoder alone, GFLOP/s and % of the sgemm peak");
  cli.app.add_option("--presets", presets, "presets, comma separated")->delimiter(',');
  cli.app.add_option("--encoders", encoders, "encoders, comma separated (A0, A1)")->delimiter(',');
  cli.app.add_option("--threads", threads, "thread counts, comma separated")->delimiter(',');
  cli.app.add_option("--frames", frames_flag,
                     "frames per store, rounded up to whole episodes (0 = " + std::to_string(default_frames("small")) +
                         " small, " + std::to_string(default_frames("paper")) + " paper)");
  cli.app.add_option("--seconds", min_s, "seconds of the encode-only timing");
  cli.app.add_option("--batch", batch_flag,
                     "frames per forward pass (0 = " + std::to_string(default_batch("small")) + " small, " +
                         std::to_string(default_batch("paper")) + " paper)");
  cli.app.add_option("--dir", dir, "scratch folder for the stores");
  cli.parse();
  Progress::set_quiet(true);
  const char* omp = std::getenv("OMP_NUM_THREADS");
  const char* tunables = std::getenv("GLIBC_TUNABLES");  // malloc's mmap/trim thresholds change these figures
  bool blas = set_blas_threads(1);
  std::cout << "# omla feature caching benchmark (" << git_version() << ")\n\n"
            << "libtorch " << TORCH_VERSION << ", CPU, OMP_NUM_THREADS=" << (omp ? omp : "unset")
            << ", openblas_set_num_threads " << (blas ? "found (set to the thread count)" : "not found")
            << ", GLIBC_TUNABLES=" << (tunables ? tunables : "unset") << "\n"
            << cli.blas_line() << "\n"
            << "synthetic stores (two cameras, blosc:zstd:5 images, episodes of ~100 steps), a random base per "
               "preset/encoder, "
               "tokens float16.\n"
            << "end to end = features::cache_features from opening the store to the last commit (policy load, image "
               "reads and decoding, encoder, float16 conversion, chunk writes and fsyncs); encode only = "
               "Policy::encode_frames on one preloaded batch. GFLOP/frame = matrix products of one encode_frames call "
               "(counted). peak = "
            << bench::peak_description() << ", measured right before each row with its thread count.\n\n";
  std::vector<Row> rows;
  for (const auto& preset : presets) {
    const auto base_config = model::PolicyConfig::make(preset);
    const int64_t frames = frames_flag > 0 ? frames_flag : default_frames(preset);
    const int batch = batch_flag > 0 ? batch_flag : default_batch(preset);
    const std::string store = dir + "/omla_bench_features_" + preset + ".zarr";
    formats::SyntheticStoreOptions so;
    so.steps = 100;
    so.episodes = std::max<int64_t>(1, (frames + so.steps - 1) / so.steps);
    so.image_size = base_config.image_size;
    formats::write_synthetic_store(store, so, true);
    auto opened = formats::EpisodeStore::open(store);
    for (const auto& enc : encoders) {
      auto config = model::PolicyConfig::make(preset, model::parse_encoder(enc));
      const std::string checkpoint = dir + "/omla_bench_features_" + preset + "_" + enc + ".safetensors";
      model::Policy(config, torch::kCPU, torch::kFloat32, 1).save(checkpoint);
      auto policy = model::Policy::load(checkpoint);
      policy.eval();
      features::FeatureCacheOptions options;
      options.checkpoint = checkpoint;
      options.batch = batch;
      const int64_t n = std::min<int64_t>(batch, opened->num_steps());
      auto in = preload(*opened, options, config, n);
      torch::NoGradGuard no_grad;
      model::flops_enable(true);
      model::flops_take();
      policy.encode_frames(in.images, in.proprio, in.task);
      const double gflop_frame = double(model::flops_take()) / double(n) / 1e9;
      model::flops_enable(false);
      for (int t : threads) {
        torch::set_num_threads(t);
        set_blas_threads(t);
        Row r{preset, enc, t, batch};
        r.gflop_frame = gflop_frame;
        r.peak = bench::sgemm_peak(0.5);
        double s = bench::time_steps([&] { policy.encode_frames(in.images, in.proprio, in.task); }, min_s, 1);
        r.encode_fps = double(n) / s;
        // a cold cache every time: the whole store is computed
        fs::remove_all(store + "/features");
        options.threads = t;
        auto report = features::cache_features(store, options);
        r.frames = report.frames;
        r.cache_fps = double(report.frames) / report.seconds;
        rows.push_back(r);
        std::cerr << "done " << preset << " " << enc << " " << t << " thread(s)\n";
      }
      fs::remove(checkpoint);
    }
    fs::remove_all(store);
  }

  std::cout << "| preset | enc | threads | batch | frames | GFLOP/frame | encode only frames/s | end to end frames/s | "
               "end to end GFLOP/s | sgemm peak GFLOP/s | of peak, end to end | of peak, encode only | store share |\n"
            << "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n";
  for (const auto& r : rows) {
    const double gflops = r.cache_fps * r.gflop_frame;
    std::printf("| %s | %s | %d | %d | %lld | %.3f | %.1f | %.1f | %.1f | %.1f | %.0f%% | %.0f%% | %.0f%% |\n",
                r.preset.c_str(), r.encoder.c_str(), r.threads, r.batch, (long long)r.frames, r.gflop_frame,
                r.encode_fps, r.cache_fps, gflops, r.peak, 100 * gflops / r.peak,
                100 * r.encode_fps * r.gflop_frame / r.peak, 100 * (1 - r.cache_fps / r.encode_fps));
  }
  std::cout << "\nstore share = 1 - end to end / encode only: the time spent outside the encoder (reading, writing, "
               "committing, policy load); within a few percent of 0 it is the noise of a shared machine.\n";
  return 0;
}
