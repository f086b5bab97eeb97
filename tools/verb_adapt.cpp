// omla adapt --method M --store S --base BASE --out DIR: continual adaptation over a task sequence.
#include <functional>
#include <iostream>
#include <optional>
#include <sstream>

#include "core/check.h"
#include "core/methods.h"
#include "core/progress.h"
#include "core/run_folder.h"
#include "core/task_split.h"
#include "model/config.h"
#include "tools/cli.h"
#include "tools/train_flags.h"
#include "train/distributed.h"
#include "train/train.h"

OMLA_VERB(adapt, 61) {
  auto* cmd = app.add_subcommand("adapt", "continual adaptation over a task sequence: omla, lora, er or seqft");
  auto o = std::make_shared<omla::train::AdaptOptions>();
  struct Lora : omla::cli::LoraFlags {
    bool paper = false;
  };
  auto l = std::make_shared<Lora>();
  cmd->add_option("--method", o->method, omla::method_names_text() + " (core/methods.h)")
      ->check(CLI::IsMember(omla::method_names()));
  cmd->add_option("--store", o->store, "episode store (with the base's feature cache)")->required();
  cmd->add_option("--base", o->base, "base checkpoint")->required();
  cmd->add_option("--out", o->out, "run folder (docs/train.md: layout)")->required();
  cmd->add_option("--features-id", o->encoder, "feature cache id (default: the cache made by --base)");
  omla::cli::add_renamed_flag(
      cmd, "--encoder",
      "--features-id (the feature cache's id; --encoder is the A0/A1 architecture of pretrain and model)");
  // tasks as users number them (1-based); the options hold store indices
  auto tasks = std::make_shared<std::vector<std::string>>(std::vector<std::string>{omla::adapt_task_numbers()});
  auto pretrain_tasks =
      std::make_shared<std::vector<std::string>>(std::vector<std::string>{omla::pretrain_task_numbers()});
  cmd->add_option("--tasks", *tasks,
                  "adaptation order, tasks numbered from 1 as `omla info` lists them: 6 7 8 or 6-10");
  cmd->add_option("--pretrain-tasks", *pretrain_tasks,
                  "pretraining tasks (numbered from 1): the first D of meta-learning and replay");
  cmd->add_option("--demos", o->demos, "episodes per adaptation task (5, 10, 20)")->check(omla::cli::AtLeast(1));
  cmd->add_option("--pretrain-demos", o->pretrain_demos, "episodes per pretraining task in D (0 = all)");
  cmd->add_option("--meta-tasks", o->meta_tasks, "all (D grows with each task) or pretrain (S2)")
      ->check(CLI::IsMember({"all", "pretrain"}));
  cmd->add_option("--scope", o->scope,
                  "sequence (from the feature cache) or all (from images: er/seqft train the visual encoders too, "
                  "lora/omla adapters also cover the per-frame part's film and visual_out linears)")
      ->check(CLI::IsMember({"sequence", "all"}));
  cmd->add_option("--rank", l->rank, "LoRA rank")->check(omla::cli::AtLeast(1));
  cmd->add_option("--alpha", l->alpha, "LoRA alpha (scaling alpha / rank)");
  cmd->add_option("--lora-dropout", l->dropout, "dropout on the LoRA branch input");
  cmd->add_option("--targets", l->targets, "LoRA targets: q k v out ff1 ff2 head or slot names");
  cmd->add_option("--epochs", o->epochs, "fine-tuning epochs per task")->check(omla::cli::AtLeast(1));
  cmd->add_option("--save-every", o->save_every, "epochs between epoch files (the last is always written)");
  omla::cli::add_optim_flags(cmd, o->optim,
                             "fine-tune AdamW learning rate (0 = 3e-4 for adapters, 1e-4 for the whole model)");
  cmd->add_option("--meta-iters", o->meta.iterations, "omla: meta iterations per task");
  cmd->add_option("--meta-batch", o->meta.meta_batch, "omla: meta tasks per iteration")->check(omla::cli::AtLeast(1));
  cmd->add_option("--meta-support", o->meta.support, "omla: b, meta-train windows per meta task")
      ->check(omla::cli::AtLeast(1));
  cmd->add_option("--meta-half-window", o->meta.half_window, "omla: s, meta-train windows start in [m - s, m + s]");
  cmd->add_option("--inner-steps", o->meta.inner_steps, "omla: inner SGD steps")->check(omla::cli::AtLeast(1));
  cmd->add_option("--inner-lr", o->meta.inner_lr, "omla: inner learning rate alpha (initial value)");
  omla::cli::add_bool_flag(cmd, "learn-inner-lr", o->meta.learn_inner_lr,
                           "omla: one learnable alpha per adapter tensor");
  omla::cli::add_renamed_flag(cmd, "--fixed-inner-lr", "--no-learn-inner-lr");
  cmd->add_flag("--first-order", o->meta.first_order,
                "omla: first-order meta-gradient (no gradient through the inner step)");
  cmd->add_option("--meta-anchor", o->meta.anchor, "omla: feature (nearest f_ve frame, the paper) or index (same step)")
      ->check(CLI::IsMember({"feature", "index"}));
  cmd->add_option("--meta-train-data", o->meta.train_data,
                  "omla: anchor (b windows around m) or trajectory (all of episode i)")
      ->check(CLI::IsMember({"anchor", "trajectory"}));
  cmd->add_option("--outer-lr", o->meta.outer_lr, "omla: outer AdamW learning rate");
  cmd->add_option("--meta-threads", o->meta.threads, "omla: threads running one iteration's meta tasks in parallel")
      ->check(omla::cli::AtLeast(1));
  cmd->add_option("--replay-windows", o->replay_windows, "er: first windows kept per earlier task");
  cmd->add_option("--replay-batch", o->replay_batch, "er: replay windows per step");
  cmd->add_option("--goal-loss", o->goal_loss,
                  "--scope all: weight of the grasp-point loss on f_ve (0 = none; the base needs "
                  "its grasp-point head, pretrain --goal-loss)");
  cmd->add_option("--goal-key", o->goal_key, "--scope all: the gripper position column the grasp points come from");
  cmd->add_option("--object-key", o->object_key,
                  "--scope all, a base pretrained with --goal-select: the object states that name the object each demo "
                  "grasps (used where the store has the column)");
  cmd->add_option("--cameras", o->cameras, "--scope all: camera columns");
  cmd->add_option("--proprio", o->proprio, "--scope all: proprio columns (default: the base's)");
  const omla::train::PaperValues paper;
  cmd->add_flag("--paper", l->paper,
                "the paper's values (docs/train.md), unless given: " + std::to_string(paper.demos) + " demos, " +
                    std::to_string(paper.epochs) + " epochs saved every " + std::to_string(paper.save_every) + ", " +
                    std::to_string(paper.meta_iterations) + " meta iterations, LoRA rank and alpha " +
                    std::to_string(paper.lora_rank));
  auto overwrite = std::make_shared<bool>(false);
  cmd->add_flag("--overwrite", *overwrite, "start afresh: delete the run in --out (another run's settings)");
  omla::cli::add_run_flags(cmd, o->run);
  omla::cli::add_config_flag(cmd);
  cmd->callback([o, l, cmd, overwrite, tasks, pretrain_tasks] {
    o->tasks = omla::cli::task_indices(*tasks, "--tasks");
    o->pretrain_tasks = omla::cli::task_indices(*pretrain_tasks, "--pretrain-tasks");
    o->lora = l->options();
    if (l->paper) {
      // each flag the paper sets: the AdaptOptions setting it keeps when given (the flags given win over the
      // paper's values), and that setting's value once applied
      struct PaperFlag {
        const char* flag;
        const char* field;
        std::function<std::string()> value;
      };
      const PaperFlag paper_flags[] = {
          {"--demos", "demos", [o] { return std::to_string(o->demos); }},
          {"--epochs", "epochs", [o] { return std::to_string(o->epochs); }},
          {"--save-every", "save_every", [o] { return std::to_string(o->save_every); }},
          {"--meta-iters", "meta_iterations", [o] { return std::to_string(o->meta.iterations); }},
          {"--rank", "lora", [o] { return std::to_string(o->lora.rank()); }},
          {"--alpha", "lora", [o] {
             std::ostringstream alpha;
             alpha << o->lora.alpha();
             return alpha.str();
           }}};
      std::vector<std::string> given;
      for (const auto& f : paper_flags)
        if (cmd->count(f.flag) > 0) given.push_back(f.field);
      omla::train::apply_paper_values(*o, given);
      // the resolved config shows the values applied (as defaults: the flags given stay given), so the saved
      // file reads as the run it was and re-runs it
      for (const auto& f : paper_flags)
        if (cmd->count(f.flag) == 0) cmd->get_option(f.flag)->default_str(f.value());
    }
    omla::cli::print_resolved_config(cmd);
    std::optional<omla::RunFolder> folder;
    if (omla::train::Distributed::lead_from_env())
      folder.emplace(o->out, "config.toml", omla::cli::resolved_config(cmd), *overwrite, omla::cli::kResumeMayChange,
                     std::vector<std::string>{}, omla::cli::given_settings(cmd));
    auto r = omla::train::adapt(*o);
    std::cout << "run      : " << o->out << " (" << o->method << ")\n"
              << "tasks    : " << r.tasks_done.size() << " of " << o->tasks.size() << " done\n"
              << "steps    : " << r.steps << " in " << omla::humanize_seconds(r.seconds) << " (meta "
              << omla::humanize_seconds(r.meta_seconds) << ", fine-tune " << omla::humanize_seconds(r.finetune_seconds)
              << ")\n";
  });
}
