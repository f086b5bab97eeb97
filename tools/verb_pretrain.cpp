// omla pretrain --store S --out BASE: multitask behaviour cloning of the whole policy -> the base checkpoint.
#include <filesystem>
#include <iostream>
#include <optional>

#include "core/check.h"
#include "core/file_io.h"
#include "core/progress.h"
#include "core/run_folder.h"
#include "core/task_split.h"
#include "eval/continual.h"
#include "eval/rollout.h"
#include "formats/episode_store.h"
#include "model/policy.h"
#include "tools/cli.h"
#include "tools/train_flags.h"
#include "train/distributed.h"
#include "train/train.h"

OMLA_VERB(pretrain, 60) {
  auto* cmd =
      app.add_subcommand("pretrain", "multitask behaviour cloning of the whole policy from images -> base checkpoint");
  auto o = std::make_shared<omla::train::PretrainOptions>();
  cmd->add_option("--store", o->store, "episode store")->required();
  cmd->add_option("--out", o->out, "base checkpoint to write (run files in <out>.run/)")->required();
  cmd->add_option("--preset", o->preset, "policy sizes")->check(CLI::IsMember({"small", "paper"}));
  cmd->add_option("--encoder", o->encoder, "visual encoder")->check(CLI::IsMember({"A0", "A1"}));
  omla::cli::add_bool_flag(cmd, "text-film", o->text_film, "A0: FiLM of the patch tokens by the task");
  omla::cli::add_bool_flag(
      cmd, "resnet-film", o->resnet_film,
      "A1: FiLM of the ResNet blocks by the task (--no-resnet-film: task-agnostic visual features)");
  omla::cli::add_bool_flag(cmd, "task-token", o->task_token,
                           "the sequence part reads the task as a token (--no-task-token: a constant token; the task "
                           "enters through FiLM or --goal-select only)");
  cmd->add_option("--resnet-stride", o->resnet_stride,
                  "A1: the stem's downsampling: 4 = conv stride 2 + max-pool (ResNet's), 2 = no pool, 1 = stride 1, "
                  "8 = conv stride 4 + max-pool (for twice the image size at 4's cost)")
      ->check(CLI::IsMember({1, 2, 4, 8}));
  cmd->add_option(
         "--resnet-width", o->resnet_width,
         "A1: layer 1's channels (layer 2 has twice, the keypoints as many; 0 = the preset's: 16 small, 64 paper)")
      ->check(omla::cli::AtLeast(0));
  cmd->add_option("--history", o->history, "steps of history the policy sees (0 = the preset's)")
      ->check(omla::cli::AtLeast(0));
  cmd->add_option("--goal-loss", o->goal_loss,
                  "phase 1: weight of the auxiliary grasp-point loss on the visual features (0 = none)")
      ->check(omla::cli::AtLeast(0.0));
  cmd->add_option("--goal-key", o->goal_key, "gripper position column the grasp points are read from");
  cmd->add_option("--object-loss", o->object_loss,
                  "phase 1: weight of the auxiliary loss on every object's position from the visual features (0 = "
                  "none; needs --object-key)")
      ->check(omla::cli::AtLeast(0.0));
  cmd->add_option("--object-key", o->object_key,
                  "column of every object's position and presence (objects x (x, y, z, 1 in the scene or 0) per step; "
                  "our simulator's demos hold it)");
  cmd->add_option("--object-keypoints", o->object_keypoints,
                  "A1: the object-position head reads this many keypoints of its own a camera from the ResNet's last "
                  "map, so the task's keypoints need not follow every object (0 = it reads the visual features)")
      ->check(omla::cli::AtLeast(0));
  cmd->add_option("--object-cameras", o->object_cameras,
                  "A1: the object-position head reads the first this many cameras only (0 = all; 1 = the agent view, "
                  "not the eye in hand, which sees few of the objects)")
      ->check(omla::cli::AtLeast(0));
  cmd->add_flag("--goal-select", o->goal_select,
                "the grasp point is one of the object head's objects, picked by the task, and the proprio token reads "
                "it: a new task's adapters then learn which object (needs --goal-loss and --object-loss)");
  cmd->add_option("--init", o->init,
                  "start from this checkpoint: its sizes, weights and statistics (--preset/--encoder are ignored)");
  cmd->add_option("--train-only", o->train_only,
                  "phase 1 trains only parameters whose name contains one of these (e.g. film goal)");
  cmd->add_option("--gmm-modes", o->gmm_modes, "mixture components of the action head (0 = the preset's)")
      ->check(omla::cli::AtLeast(0));
  cmd->add_option(
         "--image-size", o->image_size,
         "camera images' side in pixels (0 = the preset's; the store's images must have it: ingest --image-size)")
      ->check(omla::cli::AtLeast(0));
  cmd->add_option("--chunk", o->chunk,
                  "actions predicted per step (ACT chunking); control executes their temporal ensemble")
      ->check(omla::cli::AtLeast(1));
  // tasks as users number them (1-based); the options hold store indices
  auto tasks = std::make_shared<std::vector<std::string>>(std::vector<std::string>{omla::pretrain_task_numbers()});
  cmd->add_option("--tasks", *tasks, "pretraining tasks, numbered from 1 as `omla info` lists them: 1 2 3 or 1-5");
  cmd->add_option("--demos", o->demos, "episodes per task (0 = all)")->check(omla::cli::AtLeast(0));
  cmd->add_option("--steps", o->steps, "phase 1: optimizer steps end to end from images")->check(omla::cli::AtLeast(1));
  cmd->add_option("--window", o->window, "phase 1: steps per window (0 = the policy's history, 1 = frame-level)")
      ->check(omla::cli::AtLeast(0));
  omla::cli::add_optim_flags(cmd, o->optim, "AdamW learning rate");
  cmd->add_option("--sequence-epochs", o->sequence_epochs,
                  "phase 2: epochs of the sequence part on the frozen per-frame part's tokens (0 = no phase 2)")
      ->check(omla::cli::AtLeast(0));
  cmd->add_option("--sequence-batch", o->sequence_batch, "phase 2: windows per step")->check(omla::cli::AtLeast(1));
  cmd->add_option("--sequence-lr", o->sequence_lr, "phase 2: AdamW learning rate, cosine to a tenth (0 = --lr)")
      ->check(omla::cli::AtLeast(0));
  struct Curve {
    std::string suite = "tabletop-object";
    int scenes = 4;
    int max_steps = 300;
  };
  auto curve = std::make_shared<Curve>();
  cmd->add_option("--eval-every", o->eval_every,
                  "the learning curve: closed-loop success of the base on its tasks every n steps (0 = none)")
      ->check(omla::cli::AtLeast(0));
  cmd->add_option("--eval-suite", curve->suite, "simulator suite of the learning curve's evaluation");
  cmd->add_option("--eval-scenes", curve->scenes, "scenes per task at each point of the curve")
      ->check(omla::cli::AtLeast(1));
  cmd->add_option("--eval-max-steps", curve->max_steps, "episode step limit of the curve's evaluation")
      ->check(omla::cli::AtLeast(1));
  cmd->add_option("--jitter", o->jitter, "colour jitter (brightness, contrast, saturation)")
      ->check(omla::cli::Between(0, 1));
  cmd->add_option("--shift", o->shift, "random shift in pixels (pad + crop; below the image size)")
      ->check(omla::cli::AtLeast(0));
  cmd->add_option("--cameras", o->cameras, "camera columns, in the policy's camera order");
  cmd->add_option("--proprio", o->proprio, "proprio columns, concatenated (recorded in the base)");
  cmd->add_option("--text-encoder", o->text.kind, "task embeddings: hashed or torchscript");
  cmd->add_option("--text-encoder-path", o->text.path, "TorchScript text encoder");
  cmd->add_option("--text-seed", o->text.seed, "seed of the hashed text encoder");
  cmd->add_option("--save-every", o->save_every, "also write <out>.step_<n>.safetensors every n steps (0 = no)");
  auto overwrite = std::make_shared<bool>(false);
  cmd->add_flag("--overwrite", *overwrite,
                "start afresh: delete the run in <out>.run/ (another run's settings) and the base at --out");
  omla::cli::add_run_flags(cmd, o->run);
  omla::cli::add_config_flag(cmd);
  cmd->callback([o, cmd, curve, overwrite, tasks] {
    o->tasks = omla::cli::task_indices(*tasks, "--tasks");
    omla::cli::print_resolved_config(cmd);
    // outputs checked before any work: a folder at --out, or a file another run wrote, fails now, not after training
    OMLA_CHECK(!std::filesystem::is_directory(o->out), "--out",
               o->out << " is a folder; --out names the base checkpoint file to write");
    omla::check_can_create(o->out, "the base checkpoint");
    auto layout = omla::pretrain_layout(o->out);
    // rank 0 (or a run alone) owns the folder: the other ranks of a data-parallel run write nothing there
    std::optional<omla::RunFolder> folder;
    if (omla::train::Distributed::lead_from_env()) {
      folder.emplace(layout.dir(), "config.toml", omla::cli::resolved_config(cmd), *overwrite,
                     omla::cli::kResumeMayChange, std::vector<std::string>{o->out}, omla::cli::given_settings(cmd));
      OMLA_CHECK(
          folder->resumed() || !omla::path_exists(o->out), "--out",
          o->out << " exists and was not written by this run: choose another --out, or --overwrite to replace it");
    }
    omla::train::PretrainHooks hooks;
    if (o->eval_every > 0) {
      // the store's pretraining tasks as suite tasks, matched by instruction once
      auto store = omla::formats::EpisodeStore::open(o->store);
      std::vector<int> tasks;
      for (auto t : o->tasks) {
        OMLA_CHECK(t < int64_t(store->tasks().size()), "--tasks",
                   "task " << t + 1 << " is not in the store (it has " << store->tasks().size() << ")");
        tasks.push_back(omla::eval::suite_task_of(curve->suite, store->tasks()[size_t(t)]));
      }
      omla::eval::RolloutOptions ro;
      ro.suite = curve->suite;
      ro.scenes = curve->scenes;
      ro.seeds = {0};
      ro.max_steps = curve->max_steps;
      ro.text = o->text;
      hooks.evaluate = [tasks, ro](const omla::model::Policy& policy) {
        auto summary = omla::eval::summarize(omla::eval::evaluate_tasks(policy, tasks, ro));
        std::cerr << "pretrain: closed loop: " << omla::eval::describe_summary(summary) << "\n";
        return summary;
      };
    }
    auto r = omla::train::pretrain(*o, hooks);
    if (r.already_done) {
      std::cout << "pretrain : " << o->out << " is already complete (" << r.checksum.substr(0, 12) << ")\n";
      return;
    }
    std::cout << "base     : " << o->out << " (" << r.checksum.substr(0, 12) << ")\n"
              << "steps    : " << r.steps << " in " << omla::humanize_seconds(r.seconds) << ", final loss "
              << r.final_loss << "\n"
              << "frames   : " << r.frames << " distinct frames encoded (" << (r.seconds > 0 ? r.frames / r.seconds : 0)
              << " frames/s), " << r.window_steps << " window steps\n";
  });
}
