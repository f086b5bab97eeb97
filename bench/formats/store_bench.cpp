// Episode-store benchmark: window sampling and image-chunk decoding, each beside the Python tools a
// user would otherwise pick (numpy, zarr-python), measured in the same run.
//   omla_bench_store [--seconds 2] [--frames 2000]   (--help lists the flags)
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "bench/bench_cli.h"
#include "core/file_io.h"
#include "core/random.h"
#include "formats/episode_store.h"
#include "formats/episode_writer.h"
#include "formats/synthetic_store.h"
#include "formats/window_sampler.h"

using namespace omla;
using namespace omla::formats;

namespace {

double now() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

nlohmann::json run_peer(const std::string& args) {
  std::string cmd = "/usr/bin/python3 " + std::string(OMLA_SOURCE_DIR) + "/bench/formats/store_peer.py " + args;
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) return nullptr;
  std::string out;
  char buf[4096];
  size_t n;
  while ((n = fread(buf, 1, sizeof buf, p)) > 0) out.append(buf, n);
  if (pclose(p) != 0) {
    std::fprintf(stderr, "peer failed: %s\n", cmd.c_str());
    return nullptr;
  }
  return nlohmann::json::parse(out, nullptr, false);
}

// memcpy bandwidth of one core, bytes copied per second (best of several passes over 256 MiB)
double memcpy_bandwidth() {
  size_t n = size_t(256) << 20;
  std::vector<uint8_t> a(n, 1), b(n, 2);
  double best = 0;
  for (int i = 0; i < 5; ++i) {
    double t0 = now();
    std::memcpy(b.data(), a.data(), n);
    best = std::max(best, double(n) / (now() - t0));
  }
  return best + b[n / 2] * 0;
}

void row(const char* label, const std::string& value) { std::printf("| %-58s | %24s |\n", label, value.c_str()); }
std::string fmt(const char* f, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, f, v);
  return buf;
}

}  // namespace

int main(int argc, char** argv) {
  double seconds = 2.0;
  int64_t frames = 2000;
  bench::Cli cli(argc, argv, "omla_bench_store",
                 "Episode store: window sampling and image-chunk decoding beside numpy and zarr-python");
  cli.app.add_option("--seconds", seconds, "seconds per window-sampling measurement");
  cli.app.add_option("--frames", frames, "128x128 image frames written and decoded");
  cli.parse();
  auto dir = std::filesystem::temp_directory_path() / ("omla_bench_store_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const int C = 10, B = 1024;

  // --- window sampling over cached-feature-sized rows ---
  std::vector<int64_t> ends;
  Rng rng(0);
  int64_t total = 0;
  for (int e = 0; e < 200; ++e) ends.push_back(total += 150 + rng.range(-30, 30));
  std::vector<uint16_t> feats(size_t(total) * 128);
  std::vector<float> state(size_t(total) * 9), action(size_t(total) * 7);
  for (auto& v : feats) v = float_to_half(float(rng.uniform()));
  for (auto& v : state) v = float(rng.uniform());
  for (auto& v : action) v = float(rng.uniform());
  std::string rows_dir = (dir / "rows").string();
  make_dirs(rows_dir);
  write_file_atomic(rows_dir + "/episode_ends.raw", ends.data(), ends.size() * 8);
  write_file_atomic(rows_dir + "/features.raw", feats.data(), feats.size() * 2);
  write_file_atomic(rows_dir + "/state.raw", state.data(), state.size() * 4);
  write_file_atomic(rows_dir + "/action.raw", action.data(), action.size() * 4);
  {
    // the same rows as a store, for zarr-python's per-window slicing
    StoreSpec spec;
    spec.features.push_back({"features", dtype_f16(), {2, 64}, {}, Compressor::zstd(3)});
    spec.features.push_back({"observation.state", dtype_f32(), {9}, {}, Compressor::zstd(3)});
    spec.features.push_back({"action", dtype_f32(), {7}, {}, Compressor::zstd(3)});
    auto w = EpisodeWriter::create((dir / "rows.zarr").string(), spec);
    int64_t task = w->add_task("bench");
    for (size_t e = 0; e < ends.size(); ++e) {
      int64_t s = e ? ends[e - 1] : 0, T = ends[e] - s;
      EpisodeData ep(T);
      ep.task = task;
      ep.set("features", feats.data() + s * 128, size_t(T) * 256);
      ep.set("observation.state", state.data() + s * 9, size_t(T) * 36);
      ep.set("action", action.data() + s * 7, size_t(T) * 28);
      w->append(ep);
    }
    w->commit();
  }
  nlohmann::json rows_meta = {
      {"store", (dir / "rows.zarr").string()},
      {"keys", nlohmann::json::array({"data/features", "data/observation.state", "data/action"})}};
  write_file_atomic(rows_dir + "/rows.json", rows_meta.dump());

  WindowSampler sampler(WindowSpec{C}, ends);
  MemoryRows f_rows(feats.data(), 256, total), s_rows(state.data(), 36, total), a_rows(action.data(), 28, total);
  std::vector<uint8_t> f_out(size_t(B) * C * 256), s_out(size_t(B) * C * 36), a_out(size_t(B) * C * 28),
      mask(size_t(B) * C);
  std::vector<Window> windows(B);
  Rng draw(1);
  int64_t done = 0;
  double t0 = now();
  while (now() - t0 < seconds) {
    sampler.sample(draw, B, windows.data());
    sampler.gather(windows.data(), B, f_rows, f_out.data());
    sampler.gather(windows.data(), B, s_rows, s_out.data());
    sampler.gather(windows.data(), B, a_rows, a_out.data());
    sampler.pad_mask(windows.data(), B, mask.data());
    done += B;
  }
  double ours = double(done) / (now() - t0);
  double bw = memcpy_bandwidth();
  double bytes_per_window = double(C) * (256 + 36 + 28 + 1);
  double floor_rate = bw / bytes_per_window;
  auto peer_windows = run_peer("windows " + rows_dir + " " + std::to_string(C) + " " + std::to_string(B) + " " +
                               std::to_string(seconds));

  // --- image chunk decoding ---
  StoreSpec img_spec;
  img_spec.features.push_back({"images.zstd", dtype_u8(), {128, 128, 3}, {}, Compressor::zstd(3)});
  img_spec.features.push_back({"images.blosc", dtype_u8(), {128, 128, 3}, {}, Compressor::blosc("zstd", 5)});
  std::string img_store = (dir / "images.zarr").string();
  {
    auto w = EpisodeWriter::create(img_store, img_spec);
    int64_t task = w->add_task("bench");
    Rng pix(3);
    for (int64_t done_frames = 0; done_frames < frames;) {
      int64_t T = std::min<int64_t>(150, frames - done_frames);
      std::vector<uint8_t> img(size_t(T) * 128 * 128 * 3);
      for (int64_t t = 0; t < T; ++t)
        synthetic_frame(img.data() + size_t(t) * 49152, 128, 0, 0.1 * double(done_frames), t, pix);
      EpisodeData ep(T);
      ep.task = task;
      ep.set("images.zstd", img);
      ep.set("images.blosc", img);
      w->append(ep);
      done_frames += T;
    }
    w->commit();
  }
  auto store = EpisodeStore::open(img_store);
  std::vector<uint8_t> all(size_t(frames) * 49152);
  auto decode_rate = [&](const std::string& key, int threads) {
    double best = 0;
    for (int i = 0; i < 3; ++i) {
      double s = now();
      store->array(key).read_rows(0, frames, all.data(), threads);
      best = std::max(best, double(frames) / (now() - s));
    }
    return best;
  };
  double z1 = decode_rate("images.zstd", 1), z2 = decode_rate("images.zstd", 2);
  double b1 = decode_rate("images.blosc", 1), b2 = decode_rate("images.blosc", 2);
  auto peer_decode = run_peer("decode " + img_store + " images.zstd images.blosc");
  uint64_t zstd_bytes = 0, blosc_bytes = 0;
  for (auto& f : std::filesystem::directory_iterator(img_store + "/data/images.zstd")) zstd_bytes += f.file_size();
  for (auto& f : std::filesystem::directory_iterator(img_store + "/data/images.blosc")) blosc_bytes += f.file_size();

  std::printf("\n## episode store benchmark (%u hardware threads)\n\n%s\n\n", std::thread::hardware_concurrency(),
              cli.blas_line().c_str());
  std::printf("| %-58s | %24s |\n|%s|%s|\n", "measure", "value", std::string(60, '-').c_str(),
              std::string(26, '-').c_str());
  row("windows/s, omla, 1 core (C=10, 2x64 f16 + 9 + 7 f32, mask)", fmt("%.0f", ours));
  double np_rate = peer_windows.is_object() ? peer_windows.value("numpy_windows_per_s", 0.0) : 0.0;
  double zr_rate = peer_windows.is_object() ? peer_windows.value("zarr_windows_per_s", 0.0) : 0.0;
  row("windows/s, numpy vectorised gather (batch 1024)", fmt("%.0f", np_rate));
  row("windows/s, zarr-python one window at a time", fmt("%.0f", zr_rate));
  row("omla / numpy", np_rate > 0 ? fmt("%.2fx", ours / np_rate) : "n/a");
  row("omla / zarr-python per window", zr_rate > 0 ? fmt("%.0fx", ours / zr_rate) : "n/a");
  row("memcpy bandwidth, 1 core (GB/s)", fmt("%.2f", bw / 1e9));
  row("memory-bandwidth floor (windows/s)", fmt("%.0f", floor_rate));
  row("omla / floor", fmt("%.2f", ours / floor_rate));
  row("image frames 128x128x3 (zstd:3 ratio)",
      fmt("%.0f", double(frames)) + fmt(" (%.2fx)", double(frames) * 49152 / double(zstd_bytes)));
  row("decode frames/s zstd, omla 1 thread", fmt("%.0f", z1));
  row("decode frames/s zstd, omla 2 threads", fmt("%.0f", z2));
  double pz = peer_decode.is_object() ? peer_decode.value("images.zstd", 0.0) : 0.0;
  double pb = peer_decode.is_object() ? peer_decode.value("images.blosc", 0.0) : 0.0;
  row("decode frames/s zstd, zarr-python", fmt("%.0f", pz));
  row("omla 2 threads / zarr-python (zstd)", pz > 0 ? fmt("%.2fx", z2 / pz) : "n/a");
  row("decode frames/s blosc:zstd:5, omla 1 thread",
      fmt("%.0f", b1) + fmt(" (%.2fx ratio)", double(frames) * 49152 / double(blosc_bytes)));
  row("decode frames/s blosc:zstd:5, omla 2 threads", fmt("%.0f", b2));
  row("decode frames/s blosc:zstd:5, zarr-python", fmt("%.0f", pb));
  row("omla 2 threads / zarr-python (blosc)", pb > 0 ? fmt("%.2fx", b2 / pb) : "n/a");
  std::printf("\ntargets: >= 1,000,000 windows/s and >= 1.5x numpy; decode >= 2x zarr-python with 2 threads\n");
  std::filesystem::remove_all(dir);
  return 0;
}
