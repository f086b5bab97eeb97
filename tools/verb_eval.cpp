// omla eval: closed-loop success of a base (+ adapter) in the simulator, or offline metrics on a store.
#include <iostream>

#include "core/check.h"
#include "core/file_io.h"
#include "eval/offline.h"
#include "eval/rollout.h"
#include "features/cache_reader.h"
#include "formats/episode_store.h"
#include "model/policy.h"
#include "tools/cli.h"
#ifdef OMLA_HAVE_SERVE
#include "serve/remote_controller.h"
#endif

namespace {

omla::model::Policy load_policy(const std::string& base, const std::string& adapter, const std::string& device) {
  auto policy = omla::model::Policy::load(base, omla::model::parse_device(device));
  if (adapter.empty()) return policy;
  // merged: the adapted outputs at the base's cost
  return policy.merged(policy.load_adapter(adapter));
}

// --server: the same closed loop, every action from the policy server
template <typename Args>
void eval_through_server(const Args& a, const std::vector<int>& tasks, const omla::eval::RolloutOptions& rollout,
                         const std::string& out_path) {
  OMLA_CHECK(a.base.empty() && a.adapter.empty(), "--server",
             "the server holds the policy and its adapters: drop --base and --adapter");
  OMLA_CHECK(a.store.empty(), "--store", "offline metrics read the policy itself: use --base, not --server");
#ifdef OMLA_HAVE_SERVE
  nlohmann::json out = {{"server", a.server}, {"tasks", nlohmann::json::array()}};
  for (int task : tasks) {
    omla::serve::RemoteUsage usage;
    auto r =
        omla::eval::evaluate_task(omla::serve::remote_controllers(a.server, a.api_key, rollout, &usage), task, rollout);
    std::string adapters;
    for (auto& name : usage.adapters)
      adapters += (adapters.empty() ? "" : ", ") + (name.empty() ? std::string("base") : name);
    std::cout << "task " << task + 1 << "  " << omla::eval::describe_summary(omla::eval::summarize({r})) << "  ("
              << r.successes.size() << " episodes, " << omla::eval::last_steps_per_second()
              << " steps/s, server: " << adapters << ", infer "
              << (usage.requests ? usage.infer_ms / double(usage.requests) : 0.0) << " ms)  " << r.instruction << "\n";
    auto j = r.to_json();
    j["server_adapters"] = std::vector<std::string>(usage.adapters.begin(), usage.adapters.end());
    out["tasks"].push_back(j);
  }
  out["rollout"] = rollout.to_json();
  if (!out_path.empty()) {
    omla::write_file_atomic(out_path, out.dump(2));
    std::cout << "results: " << out_path << "\n";
  }
#else
  OMLA_FAIL("--server", "this omla was built without the serve stage");
#endif
}

}  // namespace

OMLA_VERB(eval, 70) {
  auto* cmd = app.add_subcommand("eval", "closed-loop success in the simulator, or offline metrics on a store");
  struct Args {
    std::string base, adapter, out, device = "cpu";
    std::string server, api_key;  // closed loop through a policy server
    std::vector<std::string> tasks = {"1"};
    omla::eval::RolloutOptions rollout;
    // offline
    std::string store, features_id;
    omla::eval::OfflineOptions offline;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("--base", a->base, "base policy checkpoint (required unless --server)");
  cmd->add_option("--adapter", a->adapter, "adapter file (merged into the base for speed)");
  cmd->add_option("--tasks", a->tasks, "tasks to evaluate, 1-based: 6 7 or 6-10");
  cmd->add_option("--out", a->out, "results JSON (every raw success)");
  cmd->add_option("--device", a->device, "cpu or cuda[:n]");
  cmd->add_option("--server", a->server,
                  "ask the policy server at ws://host:port (omla serve) for every action instead of loading --base");
  cmd->add_option("--api-key", a->api_key, "with --server: the server's api key");
  cmd->add_option("--suite", a->rollout.suite, "simulator suite");
  cmd->add_option("--scenes", a->rollout.scenes, "unseen initial scenes per seed")->check(omla::cli::AtLeast(1));
  cmd->add_option("--seeds", a->rollout.seeds, "evaluation seeds");
  cmd->add_option("--max-steps", a->rollout.max_steps, "step limit per episode")->check(omla::cli::AtLeast(1));
  cmd->add_option("--threads", a->rollout.threads, "parallel episodes (0 = all cores)")->check(omla::cli::AtLeast(0));
  cmd->add_option("--batch", a->rollout.batch,
                  "episodes a worker steps together, one batched policy forward per step (1 = one at a time: "
                  "exactly a policy server's results)")
      ->check(omla::cli::AtLeast(1));
  cmd->add_flag("!--mode", a->rollout.sample, "act with the most likely mode's mean instead of sampling the GMM");
  cmd->add_option("--sim-image-size", a->rollout.sim_image_size, "render size before resizing to the policy's")
      ->check(CLI::Range(16, 1024));
  cmd->add_option("--videos", a->rollout.videos, "episodes per task written as frame strips")
      ->check(omla::cli::AtLeast(0));
  cmd->add_option("--video-dir", a->rollout.video_dir, "folder of the frame strips");
  cmd->add_option("--text-encoder", a->rollout.text.kind, "task embeddings: hashed or torchscript");
  cmd->add_option("--text-encoder-path", a->rollout.text.path, "TorchScript text encoder file");
  cmd->add_option("--text-seed", a->rollout.text.seed, "seed of the hashed text encoder");
  cmd->add_option("--store", a->store, "offline: evaluate on this store's held-out episodes instead of the simulator");
  cmd->add_option("--features-id", a->features_id, "offline: feature cache id (default: the only one)");
  omla::cli::add_renamed_flag(
      cmd, "--encoder",
      "--features-id (the feature cache's id; --encoder is the A0/A1 architecture of pretrain and model)");
  cmd->add_option("--split", a->offline.split, "offline: episode set of held-out episodes");
  cmd->add_option("--holdout", a->offline.holdout_fraction, "offline: held-out fraction of each task without a split")
      ->check(CLI::Range(0.0, 1.0));
  omla::cli::add_config_flag(cmd);
  cmd->callback([a, cmd] {
    omla::cli::print_resolved_config(cmd);
    const auto store_tasks = omla::cli::task_indices(a->tasks, "--tasks");
    const std::vector<int> tasks(store_tasks.begin(), store_tasks.end());
    if (!a->server.empty()) {
      // the server answers each connection's episode on its own: one episode per connection, no batch to form
      OMLA_CHECK(cmd->count("--batch") == 0 || a->rollout.batch == 1, "--batch",
                 "a policy server steps each episode on its own connection: drop --batch with --server");
      a->rollout.batch = 1;
      return eval_through_server(*a, tasks, a->rollout, a->out);
    }
    OMLA_CHECK(!a->base.empty(), "--base", "the base checkpoint to evaluate is required (or --server ws://host:port)");
    auto policy = load_policy(a->base, a->adapter, a->device);
    nlohmann::json out = {{"base", a->base}, {"adapter", a->adapter}, {"tasks", nlohmann::json::array()}};
    if (!a->store.empty()) {
      auto store = omla::formats::EpisodeStore::open(a->store);
      auto cache = omla::features::load_feature_cache(*store, a->features_id, policy.config().embed);
      a->offline.text = a->rollout.text;
      for (auto& r :
           omla::eval::evaluate_offline(policy, *store, omla::eval::frame_tokens_of(cache), store_tasks, a->offline)) {
        std::cout << "task " << r.task + 1 << "  nll " << r.nll << "  action mse " << r.action_mse << "  mae "
                  << r.action_mae << "  instruction " << r.instruction_nats() << " nats"
                  << "  (" << r.windows << " windows, " << r.episodes << " episodes)  " << r.instruction << "\n";
        out["tasks"].push_back(r.to_json());
      }
    } else {
      for (int task : tasks) {
        auto r = omla::eval::evaluate_task(policy, task, a->rollout);
        std::cout << "task " << task + 1 << "  " << omla::eval::describe_summary(omla::eval::summarize({r})) << "  ("
                  << r.successes.size() << " episodes, " << omla::eval::last_steps_per_second() << " steps/s)  "
                  << r.instruction << "\n";
        out["tasks"].push_back(r.to_json());
      }
      out["rollout"] = a->rollout.to_json();
    }
    if (!a->out.empty()) {
      omla::write_file_atomic(a->out, out.dump(2));
      std::cout << "results: " << a->out << "\n";
    }
  });
}
