// omla model: parameter counts of the policy and its adapters; random base checkpoints for later stages.
#include <filesystem>
#include <iostream>

#include "core/check.h"
#include "core/file_io.h"
#include "model/config.h"
#include "model/info.h"
#include "model/policy.h"
#include "tools/cli.h"
#include "tools/train_flags.h"

namespace {

struct ModelArgs {
  std::string preset = "paper";
  std::string encoder = "A0";
  omla::cli::LoraFlags lora;  // --rank --alpha --targets of `model info`
  uint64_t seed = 0;
  std::string out;
  std::string base;
};

omla::model::PolicyConfig make_config(const ModelArgs& a) {
  return omla::model::PolicyConfig::make(a.preset, omla::model::parse_encoder(a.encoder));
}

void add_common(CLI::App* v, ModelArgs& a) {
  v->add_option("--preset", a.preset, "policy sizes: paper (the paper's, ~8M here) or small (CPU-friendly)")
      ->check(CLI::IsMember({"paper", "small"}));
  v->add_option("--encoder", a.encoder,
                "visual encoder: A0 (ViT-style patches + spatial transformer) or A1 (ResNet-18 + FiLM)")
      ->check(CLI::IsMember({"A0", "A1"}));
}

}  // namespace

OMLA_VERB(model, 40) {
  auto* model = app.add_subcommand("model", "the vision-language policy: parameter counts, random base checkpoints");
  model->require_subcommand(1);
  static ModelArgs args;

  auto* info = model->add_subcommand("info", "print the parameters per part of the policy and per adapter (markdown)");
  add_common(info, args);
  info->add_option("--rank", args.lora.rank, "LoRA rank of the adapter to count")->check(omla::cli::AtLeast(1));
  info->add_option("--alpha", args.lora.alpha, "LoRA alpha (scaling alpha / rank; does not change the count)");
  info->add_option("--targets", args.lora.targets,
                   "LoRA targets: q k v out ff1 ff2 head, or slot names like head.trunk.0 (paper's 0.23M: q v ff1 ff2 "
                   "head.trunk.0)");
  info->add_option("--base", args.base,
                   "also verify and describe this base checkpoint; its sizes are counted unless "
                   "--preset or --encoder is given");
  omla::cli::add_renamed_flag(info, "--checkpoint", "--base (the base checkpoint, as in every verb)");
  omla::cli::add_config_flag(info);
  info->callback([info] {
    omla::cli::print_resolved_config(info);
    // a base's own sizes, unless the user asked for a preset or an encoder
    const bool base_sizes = !args.base.empty() && info->count("--preset") == 0 && info->count("--encoder") == 0;
    const auto config = base_sizes ? omla::model::Policy::load(args.base).config() : make_config(args);
    std::cout << omla::model::parameter_report(config, args.lora.options());
    if (!args.base.empty()) std::cout << "\n" << omla::model::describe_checkpoint(args.base) << "\n";
  });

  auto* init = model->add_subcommand("init", "write a randomly initialised base checkpoint (safetensors layout)");
  add_common(init, args);
  init->add_option("--seed", args.seed, "initialisation seed");
  init->add_option("--out", args.out, "checkpoint file to write (atomically)")->required();
  static bool overwrite = false;
  init->add_flag("--overwrite", overwrite, "replace an existing file at --out");
  omla::cli::add_config_flag(init);
  init->callback([init] {
    omla::cli::print_resolved_config(init);
    OMLA_CHECK(!std::filesystem::is_directory(args.out), "--out",
               args.out << " is a folder; --out names the checkpoint file to write");
    OMLA_CHECK(overwrite || !omla::path_exists(args.out), "--out",
               args.out << " exists; choose another --out, or --overwrite to replace it");
    omla::check_can_create(args.out, "the checkpoint");
    auto sum = omla::model::write_random_checkpoint(make_config(args), args.seed, args.out);
    std::cout << args.out << ": base checksum " << sum << "\n";
  });
}
