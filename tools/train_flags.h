// The flags `omla pretrain` and `omla adapt` share: run and optimizer settings, and what a resumed run may change.
#pragma once

#include <string>
#include <vector>

#include "model/config.h"
#include "tools/cli.h"
#include "train/options.h"

namespace omla::cli {

// --seed --threads --device --log-every --checkpoint-every --explode-grad-norm
inline void add_run_flags(CLI::App* v, omla::train::RunOptions& r) {
  v->add_option("--seed", r.seed, "seed of every random draw (same seed, same run on CPU with --threads 1)");
  v->add_option("--threads", r.threads, "torch intra-op threads (0 = all cores; measured default, docs/train.md)")
      ->check(AtLeast(0));
  v->add_option("--device", r.device, "cpu or cuda[:n]");
  v->add_option("--log-every", r.log_every, "optimizer steps between metrics lines")->check(AtLeast(1));
  v->add_option("--checkpoint-every", r.checkpoint_every,
                "optimizer steps between resume checkpoints (also every epoch)")
      ->check(AtLeast(1));
  v->add_option("--explode-grad-norm", r.explode_grad_norm, "stop when the gradient norm exceeds this");
}

// --lr --lr-min --cosine/--no-cosine --weight-decay --batch --grad-clip --ema of one training phase
inline void add_optim_flags(CLI::App* v, omla::train::OptimOptions& o, const char* lr_help) {
  // checked here, in words, before libtorch sees them (it rejects a bad rate with a backtrace)
  v->add_option("--lr", o.lr, lr_help)->check(AtLeast(0));
  v->add_option("--lr-min", o.lr_min, "end of the cosine schedule (at most --lr)")->check(AtLeast(0));
  add_bool_flag(v, "cosine", o.cosine, "cosine learning-rate schedule");
  v->add_option("--weight-decay", o.weight_decay, "AdamW weight decay")->check(AtLeast(0));
  v->add_option("--batch", o.batch, "windows per step (global over ranks)")->check(AtLeast(1));
  v->add_option("--grad-clip", o.grad_clip, "max gradient norm (0 = none)")->check(AtLeast(0));
  v->add_option("--ema", o.ema,
                "evaluate and save the weights' exponential moving average of this decay, e.g. 0.999 (0 = the last "
                "step's weights)")
      ->check(Between(0, 0.999999));
}

// The values of the LoRA flags (--rank --alpha --lora-dropout --targets), defaulting to model::LoraOptions's.
struct LoraFlags {
  int rank = omla::model::LoraOptions().rank();
  double alpha = omla::model::LoraOptions().alpha();
  double dropout = omla::model::LoraOptions().dropout();
  std::vector<std::string> targets = omla::model::LoraOptions().targets();
  omla::model::LoraOptions options() const {
    return omla::model::LoraOptions().rank(rank).alpha(alpha).dropout(dropout).targets(targets);
  }
};

// settings a resumed run may change: how fast and how often it logs, not what it computes
inline const std::vector<std::string> kResumeMayChange = {"threads", "meta-threads", "log-every", "checkpoint-every",
                                                          "device",  "overwrite",    "config"};

}  // namespace omla::cli
