// omla pretrain --store S --out BASE and omla adapt --method M --store S --base BASE --out DIR.
#include <filesystem>
#include <iostream>
#include <optional>

#include "core/check.h"
#include "core/file_io.h"
#include "core/progress.h"
#include "core/run_folder.h"
#include "eval/continual.h"
#include "eval/rollout.h"
#include "formats/episode_store.h"
#include "model/policy.h"
#include "tools/cli.h"
#include "train/distributed.h"
#include "train/train.h"

namespace {

void add_run_flags(CLI::App* v, omla::train::RunOptions& r) {
  v->add_option("--seed", r.seed, "seed of every random draw (same seed, same run on CPU with --threads 1)");
  v->add_option("--threads", r.threads, "torch intra-op threads (0 = all cores; measured default, docs/train.md)")
      ->check(omla::cli::AtLeast(0));
  v->add_option("--device", r.device, "cpu or cuda[:n]");
  v->add_option("--log-every", r.log_every, "optimizer steps between metrics lines")->check(omla::cli::AtLeast(1));
  v->add_option("--checkpoint-every", r.checkpoint_every, "optimizer steps between resume checkpoints (also every epoch)")
      ->check(omla::cli::AtLeast(1));
  v->add_option("--explode-grad-norm", r.explode_grad_norm, "stop when the gradient norm exceeds this");
}

void add_optim_flags(CLI::App* v, omla::train::OptimOptions& o, const char* lr_help) {
  // checked here, in words, before libtorch sees them (it rejects a bad rate with a backtrace)
  v->add_option("--lr", o.lr, lr_help)->check(omla::cli::AtLeast(0));
  v->add_option("--lr-min", o.lr_min, "end of the cosine schedule (at most --lr)")->check(omla::cli::AtLeast(0));
  omla::cli::add_bool_flag(v, "cosine", o.cosine, "cosine learning-rate schedule");
  v->add_option("--weight-decay", o.weight_decay, "AdamW weight decay")->check(omla::cli::AtLeast(0));
  v->add_option("--batch", o.batch, "windows per step (global over ranks)")->check(omla::cli::AtLeast(1));
  v->add_option("--grad-clip", o.grad_clip, "max gradient norm (0 = none)")->check(omla::cli::AtLeast(0));
}

// settings a resumed run may change: how fast and how often it logs, not what it computes
const std::vector<std::string> kResumeMayChange = {"threads", "meta-threads", "log-every", "checkpoint-every", "device",
                                                   "overwrite", "config"};

}  // namespace

OMLA_VERB(pretrain, 60) {
  auto* cmd = app.add_subcommand("pretrain", "multitask behaviour cloning of the whole policy from images -> base checkpoint");
  auto o = std::make_shared<omla::train::PretrainOptions>();
  cmd->add_option("--store", o->store, "episode store")->required();
  cmd->add_option("--out", o->out, "base checkpoint to write (run files in <out>.run/)")->required();
  cmd->add_option("--preset", o->preset, "policy sizes")->check(CLI::IsMember({"small", "paper"}));
  cmd->add_option("--encoder", o->encoder, "visual encoder")->check(CLI::IsMember({"A0", "A1"}));
  omla::cli::add_bool_flag(cmd, "text-film", o->text_film, "A0: FiLM of the patch tokens by the task");
  cmd->add_option("--history", o->history, "steps of history the policy sees (0 = the preset's)")->check(omla::cli::AtLeast(0));
  cmd->add_option("--gmm-modes", o->gmm_modes, "mixture components of the action head (0 = the preset's)")
      ->check(omla::cli::AtLeast(0));
  // tasks as users number them (1-based); the options hold store indices
  auto tasks = std::make_shared<std::vector<std::string>>(std::vector<std::string>{"1-5"});
  cmd->add_option("--tasks", *tasks, "pretraining tasks, numbered from 1 as `omla info` lists them: 1 2 3 or 1-5");
  cmd->add_option("--demos", o->demos, "episodes per task (0 = all)")->check(omla::cli::AtLeast(0));
  cmd->add_option("--steps", o->steps, "phase 1: optimizer steps end to end from images")->check(omla::cli::AtLeast(1));
  cmd->add_option("--window", o->window, "phase 1: steps per window (0 = the policy's history, 1 = frame-level)")
      ->check(omla::cli::AtLeast(0));
  add_optim_flags(cmd, o->optim, "AdamW learning rate");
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
  cmd->add_option("--eval-scenes", curve->scenes, "scenes per task at each point of the curve")->check(omla::cli::AtLeast(1));
  cmd->add_option("--eval-max-steps", curve->max_steps, "episode step limit of the curve's evaluation")
      ->check(omla::cli::AtLeast(1));
  cmd->add_option("--jitter", o->jitter, "colour jitter (brightness, contrast, saturation)")->check(omla::cli::Between(0, 1));
  cmd->add_option("--shift", o->shift, "random shift in pixels (pad + crop; below the image size)")->check(omla::cli::AtLeast(0));
  cmd->add_option("--cameras", o->cameras, "camera columns, in the policy's camera order");
  cmd->add_option("--proprio", o->proprio, "proprio columns, concatenated");
  cmd->add_option("--text-encoder", o->text.kind, "task embeddings: hashed or torchscript");
  cmd->add_option("--text-encoder-path", o->text.path, "TorchScript text encoder");
  cmd->add_option("--text-seed", o->text.seed, "seed of the hashed text encoder");
  cmd->add_option("--save-every", o->save_every, "also write <out>.step_<n>.safetensors every n steps (0 = no)");
  auto overwrite = std::make_shared<bool>(false);
  cmd->add_flag("--overwrite", *overwrite, "start afresh: delete the run in <out>.run/ (another run's settings) and the base at --out");
  add_run_flags(cmd, o->run);
  omla::cli::add_config_flag(cmd);
  cmd->callback([o, cmd, curve, overwrite, tasks] {
    o->tasks = omla::cli::task_indices(*tasks, "--tasks");
    omla::cli::print_resolved_config(cmd);
    // outputs checked before any work: a folder at --out, or a file another run wrote, fails now, not after training
    OMLA_CHECK(!std::filesystem::is_directory(o->out), "--out", o->out << " is a folder; --out names the base checkpoint file to write");
    omla::check_can_create(o->out, "the base checkpoint");
    auto layout = omla::train::pretrain_layout(o->out);
    // rank 0 (or a run alone) owns the folder: the other ranks of a data-parallel run write nothing there
    std::optional<omla::RunFolder> folder;
    if (omla::train::Distributed::lead_from_env()) {
      folder.emplace(layout.dir(), "config.toml", omla::cli::resolved_config(cmd), *overwrite, kResumeMayChange,
                     std::vector<std::string>{o->out}, omla::cli::given_settings(cmd));
      OMLA_CHECK(folder->resumed() || !omla::path_exists(o->out), "--out",
                 o->out << " exists and was not written by this run: choose another --out, or --overwrite to replace it");
    }
    omla::train::PretrainHooks hooks;
    if (o->eval_every > 0) {
      // the store's pretraining tasks as suite tasks, matched by instruction once
      auto store = omla::formats::EpisodeStore::open(o->store);
      std::vector<int> tasks;
      for (auto t : o->tasks) {
        OMLA_CHECK(t < int64_t(store->tasks().size()), "--tasks", "task " << t + 1 << " is not in the store (it has " << store->tasks().size() << ")");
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
              << "steps    : " << r.steps << " in " << omla::humanize_seconds(r.seconds) << ", final loss " << r.final_loss << "\n"
              << "frames   : " << r.frames << " distinct frames encoded (" << (r.seconds > 0 ? r.frames / r.seconds : 0)
              << " frames/s), " << r.window_steps << " window steps\n";
  });
}

OMLA_VERB(adapt, 61) {
  auto* cmd = app.add_subcommand("adapt", "continual adaptation over a task sequence: omla, lora, er or seqft");
  auto o = std::make_shared<omla::train::AdaptOptions>();
  struct Lora {
    int rank = 32;
    double alpha = 32, dropout = 0;
    std::vector<std::string> targets = {"q", "v", "ff1", "ff2"};
    bool paper = false;
  };
  auto l = std::make_shared<Lora>();
  cmd->add_option("--method", o->method, "omla | lora | er | seqft")->check(CLI::IsMember({"omla", "lora", "er", "seqft"}));
  cmd->add_option("--store", o->store, "episode store (with the base's feature cache)")->required();
  cmd->add_option("--base", o->base, "base checkpoint")->required();
  cmd->add_option("--out", o->out, "run folder (docs/train.md: layout)")->required();
  cmd->add_option("--features-id", o->encoder, "feature cache id (default: the cache made by --base)");
  omla::cli::add_renamed_flag(cmd, "--encoder", "--features-id (the feature cache's id; --encoder is the A0/A1 architecture of pretrain and model)");
  // tasks as users number them (1-based); the options hold store indices
  auto tasks = std::make_shared<std::vector<std::string>>(std::vector<std::string>{"6-10"});
  auto pretrain_tasks = std::make_shared<std::vector<std::string>>(std::vector<std::string>{"1-5"});
  cmd->add_option("--tasks", *tasks, "adaptation order, tasks numbered from 1 as `omla info` lists them: 6 7 8 or 6-10");
  cmd->add_option("--pretrain-tasks", *pretrain_tasks, "pretraining tasks (numbered from 1): the first D of meta-learning and replay");
  cmd->add_option("--demos", o->demos, "episodes per adaptation task (5, 10, 20)")->check(omla::cli::AtLeast(1));
  cmd->add_option("--pretrain-demos", o->pretrain_demos, "episodes per pretraining task in D (0 = all)");
  cmd->add_option("--meta-tasks", o->meta_tasks, "all (D grows with each task) or pretrain (S2)")
      ->check(CLI::IsMember({"all", "pretrain"}));
  cmd->add_option("--scope", o->scope, "er/seqft: sequence (from the cache) or all (visual encoders too, from images)")
      ->check(CLI::IsMember({"sequence", "all"}));
  cmd->add_option("--rank", l->rank, "LoRA rank")->check(omla::cli::AtLeast(1));
  cmd->add_option("--alpha", l->alpha, "LoRA alpha (scaling alpha / rank)");
  cmd->add_option("--lora-dropout", l->dropout, "dropout on the LoRA branch input");
  cmd->add_option("--targets", l->targets, "LoRA targets: q k v out ff1 ff2 head or slot names");
  cmd->add_option("--epochs", o->epochs, "fine-tuning epochs per task")->check(omla::cli::AtLeast(1));
  cmd->add_option("--save-every", o->save_every, "epochs between epoch files (the last is always written)");
  add_optim_flags(cmd, o->optim, "fine-tune AdamW learning rate (0 = 3e-4 for adapters, 1e-4 for the whole model)");
  cmd->add_option("--meta-iters", o->meta.iterations, "omla: meta iterations per task");
  cmd->add_option("--meta-batch", o->meta.meta_batch, "omla: meta tasks per iteration")->check(omla::cli::AtLeast(1));
  cmd->add_option("--meta-support", o->meta.support, "omla: b, meta-train windows per meta task")->check(omla::cli::AtLeast(1));
  cmd->add_option("--meta-half-window", o->meta.half_window, "omla: s, meta-train windows start in [m - s, m + s]");
  cmd->add_option("--inner-steps", o->meta.inner_steps, "omla: inner SGD steps")->check(omla::cli::AtLeast(1));
  cmd->add_option("--inner-lr", o->meta.inner_lr, "omla: inner learning rate alpha (initial value)");
  omla::cli::add_bool_flag(cmd, "learn-inner-lr", o->meta.learn_inner_lr, "omla: one learnable alpha per adapter tensor");
  omla::cli::add_renamed_flag(cmd, "--fixed-inner-lr", "--no-learn-inner-lr");
  cmd->add_flag("--first-order", o->meta.first_order, "omla: first-order meta-gradient (no gradient through the inner step)");
  cmd->add_option("--meta-anchor", o->meta.anchor, "omla: feature (nearest f_ve frame, the paper) or index (same step)")
      ->check(CLI::IsMember({"feature", "index"}));
  cmd->add_option("--meta-train-data", o->meta.train_data, "omla: anchor (b windows around m) or trajectory (all of episode i)")
      ->check(CLI::IsMember({"anchor", "trajectory"}));
  cmd->add_option("--outer-lr", o->meta.outer_lr, "omla: outer AdamW learning rate");
  cmd->add_option("--meta-threads", o->meta.threads, "omla: threads running one iteration's meta tasks in parallel")
      ->check(omla::cli::AtLeast(1));
  cmd->add_option("--replay-windows", o->replay_windows, "er: first windows kept per earlier task");
  cmd->add_option("--replay-batch", o->replay_batch, "er: replay windows per step");
  cmd->add_option("--cameras", o->cameras, "--scope all: camera columns");
  cmd->add_option("--proprio", o->proprio, "--scope all: proprio columns");
  cmd->add_flag("--paper", l->paper, "the paper's values: 50 epochs, 10,000 meta iterations, 20 demos (unless given)");
  auto overwrite = std::make_shared<bool>(false);
  cmd->add_flag("--overwrite", *overwrite, "start afresh: delete the run in --out (another run's settings)");
  add_run_flags(cmd, o->run);
  omla::cli::add_config_flag(cmd);
  cmd->callback([o, l, cmd, overwrite, tasks, pretrain_tasks] {
    o->tasks = omla::cli::task_indices(*tasks, "--tasks");
    o->pretrain_tasks = omla::cli::task_indices(*pretrain_tasks, "--pretrain-tasks");
    if (l->paper) {
      if (cmd->count("--epochs") == 0) o->epochs = 50;
      if (cmd->count("--meta-iters") == 0) o->meta.iterations = 10000;
      if (cmd->count("--demos") == 0) o->demos = 20;
    }
    o->lora = omla::model::LoraOptions().rank(l->rank).alpha(l->alpha).dropout(l->dropout).targets(l->targets);
    omla::cli::print_resolved_config(cmd);
    std::optional<omla::RunFolder> folder;
    if (omla::train::Distributed::lead_from_env())
      folder.emplace(o->out, "config.toml", omla::cli::resolved_config(cmd), *overwrite, kResumeMayChange,
                     std::vector<std::string>{}, omla::cli::given_settings(cmd));
    auto r = omla::train::adapt(*o);
    std::cout << "run      : " << o->out << " (" << o->method << ")\n"
              << "tasks    : " << r.tasks_done.size() << " of " << o->tasks.size() << " done\n"
              << "steps    : " << r.steps << " in " << omla::humanize_seconds(r.seconds) << " (meta "
              << omla::humanize_seconds(r.meta_seconds) << ", fine-tune " << omla::humanize_seconds(r.finetune_seconds) << ")\n";
  });
}
