// Ingest benchmark: LIBERO-layout HDF5 -> store (ours vs a straightforward h5py + zarr-python converter
// on the same files), and the RealSense path's per-stage times at 640x480.
//   ingest_bench [--dir D] [--demos 50] [--steps 150] [--tasks 2] [--rs-frames 60] [--skip-python]   (--help)
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include "bench/bench_cli.h"
#include "core/check.h"
#include "core/progress.h"
#include "core/version.h"
#include "formats/store_info.h"
#include "ingest/libero_ingest.h"
#include "ingest/realsense_ingest.h"
#include "record/libero_synth.h"
#include "record/realsense_bag.h"
#include "record/realsense_bag_writer.h"

namespace fs = std::filesystem;
using namespace omla::ingest;
using namespace omla::record;

namespace {

double now() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

uint64_t dir_bytes(const std::string& d) {
  uint64_t n = 0;
  for (auto& e : fs::recursive_directory_iterator(d))
    if (e.is_regular_file()) n += e.file_size();
  return n;
}

double run_python(const std::string& script, const std::string& out, const std::vector<std::string>& files) {
  std::string cmd = "OMP_NUM_THREADS=1 /usr/bin/python3 " + script + " " + out;
  for (auto& f : files) cmd += " " + f;
  cmd += " 2>&1";
  FILE* p = popen(cmd.c_str(), "r");
  OMLA_CHECK(p != nullptr, script, "cannot run the python converter");
  char buf[4096];
  std::string text;
  while (fgets(buf, sizeof buf, p)) text += buf;
  int rc = pclose(p);
  OMLA_CHECK(rc == 0, script, "python converter failed: " << text);
  auto pos = text.find("seconds ");
  OMLA_CHECK(pos != std::string::npos, script, "unexpected output: " << text);
  return std::atof(text.c_str() + pos + 8);
}

}  // namespace

int main(int argc, char** argv) {
  std::string dir = (fs::temp_directory_path() / "omla-ingest-bench").string();
  int demos = 50, steps = 150, tasks = 2, rs_frames = 60;
  bool skip_python = false, gzip = false;
  omla::bench::Cli cli(argc, argv, "ingest_bench",
                       "LIBERO HDF5 -> store beside an h5py + zarr-python converter; RealSense stages");
  cli.app.add_option("--dir", dir, "scratch folder (removed at the end)");
  cli.app.add_option("--demos", demos, "demos per task file");
  cli.app.add_option("--steps", steps, "steps per demo");
  cli.app.add_option("--tasks", tasks, "task files");
  cli.app.add_option("--rs-frames", rs_frames, "RealSense frames");
  cli.app.add_flag("--skip-python", skip_python, "do not run the Python converter");
  cli.app.add_flag("--gzip", gzip, "gzip the inputs' images (chunked by frame, level 4, as LIBERO's are)");
  cli.parse();
  const bool python = !skip_python;
  try {
    omla::Progress::set_quiet(true);
    fs::remove_all(dir);
    fs::create_directories(dir);
    std::printf("# omla ingest benchmark (omla %s, %s)\n%s\n", omla::version(), omla::git_version(),
                cli.blas_line().c_str());
#ifndef NDEBUG
    std::printf("WARNING: debug build, figures are not representative\n");
#endif
    // --- LIBERO-layout inputs ---
    std::vector<std::string> files;
    double t0 = now();
    for (int t = 0; t < tasks; ++t) {
      SynthLiberoOptions o;
      o.demos = demos;
      o.steps = steps;
      o.image_size = 128;
      o.seed = uint64_t(t + 1);
      o.instruction = "synthetic task " + std::to_string(t);
      o.compress = gzip;
      files.push_back(dir + "/task" + std::to_string(t) + "_demo.hdf5");
      write_synthetic_libero_file(files.back(), o);
    }
    uint64_t in_bytes = 0;
    for (auto& f : files) in_bytes += fs::file_size(f);
    std::printf("inputs            : %d tasks x %d demos x %d steps, two 128x128 cameras, %s HDF5%s (made in %.1f s)\n",
                tasks, demos, steps, omla::humanize_bytes(double(in_bytes)).c_str(), gzip ? ", images gzip'd" : "",
                now() - t0);
    const double total_steps = double(tasks) * demos * steps;
    // warm the page cache the same way for both converters
    for (auto& f : files) {
      std::FILE* fp = std::fopen(f.c_str(), "rb");
      std::vector<char> b(1 << 20);
      while (std::fread(b.data(), 1, b.size(), fp) > 0) {
      }
      std::fclose(fp);
    }
    struct Row {
      std::string name;
      double seconds;
      uint64_t bytes;
    };
    std::vector<Row> rows;
    for (int threads : {1, 2}) {
      std::string out = dir + "/store-omla-" + std::to_string(threads);
      LiberoOptions o;
      o.threads = threads;
      t0 = now();
      auto r = ingest_libero(files, out, o);
      double s = now() - t0;
      OMLA_CHECK(r.steps == int64_t(total_steps), out, "ingested " << r.steps << " steps");
      rows.push_back({"omla ingest libero (threads " + std::to_string(threads) + ")", s, dir_bytes(out)});
    }
    if (python) {
      std::string script = std::string(OMLA_SOURCE_DIR) + "/bench/ingest/python_converter.py";
      std::string out = dir + "/store-python";
      double s = run_python(script, out, files);
      rows.push_back({"python h5py + zarr-python (1 process)", s, dir_bytes(out)});
    }
    std::printf("\n| converter | seconds | steps/s | store size | vs python |\n|---|---|---|---|---|\n");
    double py = python ? rows.back().seconds : 0;
    for (auto& r : rows)
      std::printf("| %s | %.2f | %.0f | %s | %s |\n", r.name.c_str(), r.seconds, total_steps / r.seconds,
                  omla::humanize_bytes(double(r.bytes)).c_str(),
                  python ? (std::to_string(py / r.seconds).substr(0, 4) + "x").c_str() : "-");
    std::printf("(images zstd:3 in both; both flip images upright; same chunking ~256 KiB; page cache warm)\n");

    // --- RealSense 640x480 ---
    const int W = 640, H = 480, fps = 30;
    std::string bag = dir + "/rs.bag", log_path = dir + "/rs.csv";
    {
      RealSenseBagWriter w(bag);
      RsStreamConfig c;
      c.name = "Color";
      c.sensor = 1;
      c.fps = fps;
      c.encoding = "rgb8";
      c.intrinsics = {W, H, 613.2, 613.4, 319.9, 239.2, "Inverse Brown Conrady", {0, 0, 0, 0, 0}};
      c.to_reference.translation = {0.0143, 0.0006, 0.0006};
      RsStreamConfig d = c;
      d.name = "Depth";
      d.sensor = 0;
      d.encoding = "mono16";
      d.intrinsics = {W, H, 390.43, 390.43, 331.39, 242.19, "Brown Conrady", {0, 0, 0, 0, 0}};
      d.to_reference = {};
      d.depth_units = 0.001f;
      int ci = w.add_stream(c), di = w.add_stream(d);
      std::vector<uint8_t> rgb(size_t(W) * H * 3);
      std::vector<uint16_t> depth(size_t(W) * H);
      for (int f = 0; f < rs_frames; ++f) {
        for (int y = 0; y < H; ++y)
          for (int x = 0; x < W; ++x) {
            bool obj = std::hypot(x - 320 - 3 * f, y - 260) < 60;
            depth[size_t(y) * W + x] = uint16_t(obj ? 650 : 900 + y / 2 + ((x * 7 + y * 3 + f) % 5));
            uint8_t* p = &rgb[(size_t(y) * W + x) * 3];
            p[0] = uint8_t(obj ? 200 : 90 + y / 6 + (x + y + f) % 4);
            p[1] = uint8_t(obj ? 50 : 100 + x / 10);
            p[2] = uint8_t(70 + (x * y) % 3);
          }
        w.write_color(ci, 10.0 + double(f) / fps, f, rgb.data());
        w.write_depth(di, 10.0 + double(f) / fps + 0.001, f, depth.data());
      }
      w.close();
      RobotLog log;
      log.joint_dim = 7;
      log.gripper_dim = 1;
      log.action_dim = 7;
      for (int k = 0; k < rs_frames; ++k) {
        log.t.push_back(10.0 + double(k) / fps);
        for (int j = 0; j < 7; ++j) log.joint.push_back(float(std::sin(0.1 * k + j))), log.action.push_back(0.f);
        log.gripper.push_back(0.f);
      }
      write_robot_log_csv(log_path, log);
    }
    RealSenseOptions ro;
    ro.task = "benchmark";
    ro.point_cloud = true;
    ro.voxel = 0.01f;
    ro.crop = {-0.5f, -0.5f, 0.2f, 0.5f, 0.5f, 1.2f};
    ro.threads = 2;
    t0 = now();
    auto rr = ingest_realsense({bag}, {log_path}, dir + "/store-rs", ro);
    double wall = now() - t0;
    auto& t = rr.timings;
    double n = double(t.frames);
    std::printf(
        "\nRealSense 640x480 RGB-D, %d frames, LZ4 bag %s -> 128x128 colour + aligned depth + point cloud (2 "
        "threads)\n",
        rs_frames, omla::humanize_bytes(double(fs::file_size(bag))).c_str());
    std::printf("| stage | ms/frame (one thread's time) |\n|---|---|\n");
    std::printf("| read bag + LZ4 + log | %.2f |\n", 1e3 * t.read / n);
    std::printf("| decode (image message -> pixels) | %.2f |\n", 1e3 * t.decode / n);
    std::printf("| align depth -> colour | %.2f |\n", 1e3 * t.align / n);
    std::printf("| resize (area colour, nearest depth) | %.2f |\n", 1e3 * t.resize / n);
    std::printf("| point cloud (deproject, crop, voxel) | %.2f |\n", 1e3 * t.point_cloud / n);
    std::printf("| store write (zstd, commit) | %.2f |\n", 1e3 * t.write / n);
    std::printf("end to end        : %.1f frames/s (wall %.2f s, 2 threads)\n", n / wall, wall);
    fs::remove_all(dir);
  } catch (const omla::Error& e) {
    std::fprintf(stderr, "ingest_bench: error: %s\n", e.message().c_str());
    return 1;
  }
  return 0;
}
