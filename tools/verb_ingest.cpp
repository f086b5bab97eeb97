// omla ingest libero|realsense|zarr: raw recordings (and stores written by others) into the episode store.
#include <filesystem>
#include <iostream>
#include <sstream>

#include "core/check.h"
#include "core/file_io.h"
#include "ingest/libero_ingest.h"
#include "ingest/realsense_ingest.h"
#include "ingest/zarr_ingest.h"
#include "tools/cli.h"

namespace {

// <store>/.omla/ingest-<kind>-<n>.toml: one resolved config per ingest run, numbered.
void save_config(const CLI::App* verb, const std::string& store, const std::string& kind) {
  std::string dir = store + "/.omla";
  int n = 1;
  while (std::filesystem::exists(dir + "/ingest-" + kind + "-" + std::to_string(n) + ".toml")) ++n;
  omla::cli::save_resolved_config(verb, dir, "ingest-" + kind + "-" + std::to_string(n) + ".toml");
}

}  // namespace

OMLA_VERB(ingest, 20) {
  auto* ingest = app.add_subcommand(
      "ingest",
      "convert raw recordings (LIBERO/robomimic HDF5, RealSense .bag, diffusion_policy zarr) into an episode store");
  ingest->require_subcommand(1);

  // --- libero ---
  auto* lib =
      ingest->add_subcommand("libero", "LIBERO / robomimic HDF5 demo files (or folders of them) into the store");
  struct LiberoArgs {
    std::vector<std::string> inputs;
    std::string out;
    std::string order_file;
    omla::ingest::LiberoOptions o;
  };
  auto la = std::make_shared<LiberoArgs>();
  lib->add_option("inputs", la->inputs, "task files (<task>_demo.hdf5) or suite folders")->required();
  lib->add_option("--out", la->out, "episode store folder (created if missing, else appended to)")->required();
  lib->add_flag("--keep-convention", la->o.keep_convention,
                "keep images as stored (LIBERO: upside down, OpenGL) instead of flipping them upright");
  lib->add_option("--image-size", la->o.image_size, "resize images to N x N with area interpolation (0 = keep)")
      ->capture_default_str();
  lib->add_option("--keys", la->o.keys,
                  "store keys to keep, e.g. observation.images.agentview,action (empty = all known)")
      ->delimiter(',');
  lib->add_option("--demos", la->o.demos, "demos to ingest: 0-9,12 or demo_3,demo_7 (empty = all)");
  lib->add_option("--filter-keys", la->o.filter_keys,
                  "robomimic mask/<key> lists kept as episode sets (empty = all present)")
      ->delimiter(',');
  lib->add_option("--order", la->o.order, "task order: file names or stems first, the rest by name")->delimiter(',');
  lib->add_option("--order-file", la->order_file,
                  "a text file with one task file name or stem per line (appended to --order)");
  lib->add_option("--image-codec", la->o.image_codec, "codec of the image arrays")->capture_default_str();
  lib->add_option("--lowdim-codec", la->o.lowdim_codec, "codec of the low-dim arrays")->capture_default_str();
  lib->add_option("--fps", la->o.fps, "control rate of the demos")->capture_default_str();
  omla::cli::add_bool_flag(lib, "depth", la->o.depth, "ingest *_depth observations when present");
  lib->add_option("--threads", la->o.threads,
                  "1 = sequential (one thread, the source hash included); 2 = a reader thread overlaps HDF5 reads with "
                  "store writes, the hash and the chunks' compression run beside")
      ->capture_default_str()
      ->check(omla::cli::Between(1, 2));
  lib->add_option("--max-abs", la->o.max_abs,
                  "a low-dim value beyond this magnitude is garbage, like NaN/Inf (0 = no limit)")
      ->capture_default_str()
      ->check(omla::cli::AtLeast(0));
  lib->add_flag("--skip-bad-demos", la->o.skip_bad_demos,
                "leave out (and report) demos with NaN/Inf or garbage values instead of failing");
  omla::cli::add_config_flag(lib);
  lib->callback([la, lib] {
    omla::cli::print_resolved_config(lib);
    if (!la->order_file.empty()) {
      std::istringstream in(omla::read_text_file(la->order_file));
      for (std::string line; std::getline(in, line);)
        if (!line.empty() && line[0] != '#') la->o.order.push_back(line);
    }
    auto r = omla::ingest::ingest_libero(la->inputs, la->out, la->o);
    save_config(lib, la->out, "libero");
    for (auto& f : r.files) {
      std::cout << (f.skipped ? "skipped (already in the store): " : "ingested: ") << f.path << "  task \"" << f.task
                << "\""
                << (f.skipped ? ""
                              : "  " + std::to_string(f.episodes) + " episodes, " + std::to_string(f.steps) + " steps")
                << "\n";
      for (auto& bad : f.bad_demos) std::cout << "  left out (--skip-bad-demos): " << bad << "\n";
    }
    std::cout << "added " << r.episodes << " episodes, " << r.steps << " steps to " << la->out << " in " << r.seconds
              << " s\n";
  });

  // --- realsense ---
  auto* rs =
      ingest->add_subcommand("realsense", "RealSense .bag recordings + robot logs into episodes at the control rate");
  struct RsArgs {
    std::vector<std::string> bags, logs;
    std::string out, mapping_file, log_timestamp, log_joint, log_gripper, log_action, log_ee;
    std::vector<float> crop;
    omla::ingest::RealSenseOptions o;
  };
  auto ra = std::make_shared<RsArgs>();
  ra->crop.assign(ra->o.crop.begin(), ra->o.crop.end());
  rs->add_option("bags", ra->bags,
                 ".bag files (one per episode, or the cameras of one episode with a single --robot-log)")
      ->required();
  rs->add_option("--robot-log", ra->logs, "robot log per episode (.csv or .jsonl), repeatable")->required();
  rs->add_option("--out", ra->out, "episode store folder")->required();
  rs->add_option("--task", ra->o.task, "language instruction of the episodes")->required();
  rs->add_option("--cameras", ra->o.cameras,
                 "store camera names, one per (bag, device) in order (default agentview, cam1, ...)")
      ->delimiter(',');
  rs->add_option("--image-width", ra->o.image_width, "training resolution width")->capture_default_str();
  rs->add_option("--image-height", ra->o.image_height, "training resolution height")->capture_default_str();
  omla::cli::add_bool_flag(rs, "depth", ra->o.depth, "store depth aligned to colour (uint16 depth units)");
  omla::cli::add_bool_flag(rs, "point-cloud", ra->o.point_cloud,
                           "store a cropped, voxel-downsampled point cloud per step (PCL)");
  rs->add_option("--voxel", ra->o.voxel, "voxel-grid leaf size in metres")->capture_default_str();
  rs->add_option("--crop", ra->crop, "workspace box in the colour camera frame: xmin,ymin,zmin,xmax,ymax,zmax (m)")
      ->delimiter(',')
      ->expected(6)
      ->capture_default_str();
  rs->add_option("--tolerance", ra->o.tolerance, "max seconds between a step and its camera frame")
      ->capture_default_str();
  rs->add_option("--clock", ra->o.clock, "frame time: stamp (image header), system (host time metadata) or bag")
      ->capture_default_str();
  rs->add_option("--time-offset", ra->o.time_offset, "seconds added to the robot log timestamps")
      ->capture_default_str();
  rs->add_flag("--invert-extrinsics", ra->o.invert_extrinsics, "read tf/<ref> as reference -> stream");
  rs->add_option("--fps", ra->o.fps, "store control rate (0 = the robot log's median rate)")->capture_default_str();
  rs->add_option("--image-codec", ra->o.image_codec, "codec of image and depth arrays")->capture_default_str();
  rs->add_option("--lowdim-codec", ra->o.lowdim_codec, "codec of low-dim and point-cloud arrays")
      ->capture_default_str();
  rs->add_option("--log-mapping", ra->mapping_file,
                 "JSON mapping of log columns ({\"timestamp\": ..., \"joint\": ..., ...})");
  rs->add_option("--log-timestamp", ra->log_timestamp, "timestamp column (default timestamp)");
  rs->add_option("--log-joint", ra->log_joint, "joint columns: names, a glob (q_*) or a prefix (joint)");
  rs->add_option("--log-gripper", ra->log_gripper, "gripper columns");
  rs->add_option("--log-action", ra->log_action, "action columns");
  rs->add_option("--log-ee", ra->log_ee, "end-effector state columns (optional)");
  rs->add_option("--log-time-scale", ra->o.mapping.time_scale, "log timestamp units to seconds (0.001 for ms)")
      ->capture_default_str();
  rs->add_option("--threads", ra->o.threads, "threads decoding/aligning steps")
      ->capture_default_str()
      ->check(omla::cli::Between(1, 256));
  omla::cli::add_config_flag(rs);
  rs->callback([ra, rs] {
    omla::cli::print_resolved_config(rs);
    double scale = ra->o.mapping.time_scale;
    if (!ra->mapping_file.empty()) {
      ra->o.mapping = omla::record::RobotLogMapping::from_file(ra->mapping_file);
      if (scale != 1.0) ra->o.mapping.time_scale = scale;
    }
    auto split = [](const std::string& s) {
      std::vector<std::string> v;
      std::istringstream in(s);
      for (std::string x; std::getline(in, x, ',');) v.push_back(x);
      return v;
    };
    if (!ra->log_timestamp.empty()) ra->o.mapping.timestamp = ra->log_timestamp;
    if (!ra->log_joint.empty()) ra->o.mapping.joint = split(ra->log_joint);
    if (!ra->log_gripper.empty()) ra->o.mapping.gripper = split(ra->log_gripper);
    if (!ra->log_action.empty()) ra->o.mapping.action = split(ra->log_action);
    if (!ra->log_ee.empty()) ra->o.mapping.ee = split(ra->log_ee);
    OMLA_CHECK(ra->crop.size() == 6, "--crop", "needs 6 numbers");
    std::copy(ra->crop.begin(), ra->crop.end(), ra->o.crop.begin());
    auto r = omla::ingest::ingest_realsense(ra->bags, ra->logs, ra->out, ra->o);
    save_config(rs, ra->out, "realsense");
    for (auto& e : r.episodes) {
      std::cout << (e.skipped ? "skipped (already in the store): " : "ingested: ") << e.bag << " + " << e.log;
      if (!e.skipped) {
        std::cout << "  " << e.steps << " steps, max gap " << e.max_gap << " s";
        for (size_t c = 0; c < e.dropped.size(); ++c)
          std::cout << "; camera " << c << ": dropped " << e.dropped[c] << ", repeated " << e.repeated[c] << ", unused "
                    << e.unused[c];
      }
      std::cout << "\n";
    }
    auto& t = r.timings;
    std::cout << "frames " << t.frames << ": read " << t.read << " s, decode " << t.decode << " s, align " << t.align
              << " s, resize " << t.resize << " s, point cloud " << t.point_cloud << " s, write " << t.write
              << " s (decode..point cloud summed over threads)\n";
  });
  // --- zarr ---
  auto* zr = ingest->add_subcommand(
      "zarr", "a zarr in diffusion_policy's ReplayBuffer layout (data/<key> + meta/episode_ends) into a full store");
  struct ZarrArgs {
    std::string src, out;
    std::vector<std::string> map;
    omla::ingest::ZarrIngestOptions o;
  };
  auto za = std::make_shared<ZarrArgs>();
  zr->add_option("src", za->src, "the replay-buffer zarr folder")->required();
  zr->add_option("--out", za->out, "episode store folder (created if missing, else appended to)")->required();
  zr->add_option("--task", za->o.foreign.task, "language instruction of its episodes (default: the folder name)");
  zr->add_option(
        "--map", za->map,
        "ARRAY=ROLE (camera[:name], depth[:name], proprio[:name], lowdim[:name], action, ignore or a store key), "
        "or a TOML/JSON file of such pairs; other arrays are inferred")
      ->delimiter(',');
  zr->add_option("--fps", za->o.foreign.fps, "control rate of the recordings (the zarr does not record it)")
      ->check(omla::cli::AtLeast(0.001));
  zr->add_option("--image-codec", za->o.image_codec, "codec of camera and depth arrays")->capture_default_str();
  zr->add_option("--lowdim-codec", za->o.lowdim_codec, "codec of the low-dim arrays")->capture_default_str();
  omla::cli::add_config_flag(zr);
  zr->callback([za, zr] {
    omla::cli::print_resolved_config(zr);
    za->o.foreign.map = omla::formats::parse_foreign_map(za->map);
    auto r = omla::ingest::ingest_zarr(za->src, za->out, za->o);
    save_config(zr, za->out, "zarr");
    if (r.skipped) {
      std::cout << "skipped (already in the store): " << r.source << "  task \"" << r.task << "\"\n";
      return;
    }
    std::cout << "ingested: " << r.source << "  task \"" << r.task << "\"  " << r.episodes << " episodes, " << r.steps
              << " steps in " << r.seconds << " s\n";
  });
}
