// Demo recording: runs the scripted expert on training seeds, keeps the successful episodes and
// writes them as LIBERO-layout HDF5 (one file per task); each kept demo can also be handed to an
// external sink (e.g. the RealSense .bag writer of ingest/).
#pragma once

#include <cstdint>
#include <functional>
#include <nlohmann/json_fwd.hpp>
#include <string>

#include "sim/env.h"
#include "sim/episode.h"
#include "sim/expert.h"

namespace omla::sim {

struct RecordOptions {
  int demos = 50;           // successful demos to keep per task
  uint64_t first_seed = 0;  // training seeds first_seed, first_seed + 1, ... (must stay below kEvalSeedBase)
  int max_failures = 0;     // stop with an error after this many failed attempts (0 = demos / 2 + 10)
  int threads = 0;          // worker threads, one Env each (0 = all cores)
  int gzip = 1;             // gzip level of the image datasets (0 = none; 1 makes files ~8x smaller)
  bool write_hdf5 = true;   // false: only run and hand demos to the sink
  EnvOptions env;           // image size, depth, step limit, ...
  ExpertOptions expert;

  nlohmann::json to_json() const;  // every field, env and expert included (keep it so when adding one)
};

struct RecordStats {
  int task = 0;
  int demos = 0;       // kept (successful) demos
  int attempts = 0;    // seeds tried
  int failures = 0;    // expert failures (not saved)
  int slipped = 0;     // kept demos whose target slipped once and was grasped again (ExpertOptions::slip_rate)
  int64_t steps = 0;   // control steps of the kept demos
  double seconds = 0;  // wall time
  std::string path;    // the HDF5 file written (empty when write_hdf5 is false)
};

// Called once per kept demo, in seed order, from one thread at a time.
using EpisodeSink = std::function<void(const TaskSpec& task, const Episode& episode)>;

// Resets env to (task, seed), runs the expert to the end of the episode and returns every step.
Episode run_expert_episode(Env& env, int task, uint64_t seed, const ExpertOptions& options = {});

// Records `options.demos` successful demos of one task to libero_file_path(out_dir, task).
// Throws omla::Error for an evaluation seed, or when the expert fails more than max_failures times.
RecordStats record_task(const SuiteSpec& suite, int task, const RecordOptions& options, const std::string& out_dir,
                        const EpisodeSink& sink = {});

// The env_args JSON stored in the HDF5 files (image sizes, control rate, physics step, scales).
std::string env_args_json(const SuiteSpec& suite, const EnvOptions& env);

}  // namespace omla::sim
