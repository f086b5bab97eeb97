#include "train/options.h"

#include <algorithm>

#include "model/encoders.h"

namespace omla::train {

nlohmann::json OptimOptions::to_json() const {
  return {{"lr", lr},       {"lr_min", lr_min},       {"cosine", cosine}, {"weight_decay", weight_decay},
          {"batch", batch}, {"grad_clip", grad_clip}, {"ema", ema}};
}

nlohmann::json RunOptions::to_json() const {
  return {{"seed", seed},
          {"threads", threads},
          {"device", device},
          {"log_every", log_every},
          {"checkpoint_every", checkpoint_every},
          {"explode_grad_norm", explode_grad_norm}};
}

nlohmann::json PretrainOptions::to_json() const {
  return {{"store", store},
          {"out", out},
          {"preset", preset},
          {"encoder", encoder},
          {"text_film", text_film},
          {"resnet_film", resnet_film},
          {"task_token", task_token},
          {"resnet_stride", resnet_stride},
          {"resnet_width", resnet_width},
          {"history", history},
          {"gmm_modes", gmm_modes},
          {"image_size", image_size},
          {"chunk", chunk},
          {"tasks", tasks},
          {"demos", demos},
          {"steps", steps},
          {"window", window},
          {"optim", optim.to_json()},
          {"sequence_epochs", sequence_epochs},
          {"sequence_batch", sequence_batch},
          {"sequence_lr", sequence_lr},
          {"eval_every", eval_every},
          {"goal_loss", goal_loss},
          {"goal_key", goal_key},
          {"object_loss", object_loss},
          {"object_key", object_key},
          {"object_keypoints", object_keypoints},
          {"object_cameras", object_cameras},
          {"goal_select", goal_select},
          {"init", init},
          {"train_only", train_only},
          {"jitter", jitter},
          {"shift", shift},
          {"cameras", cameras},
          {"proprio", proprio},
          {"text", text.to_json()},
          {"save_every", save_every},
          {"run", run.to_json()}};
}

nlohmann::json MetaOptions::to_json() const {
  return {{"iterations", iterations},         {"meta_batch", meta_batch},   {"support", support},
          {"half_window", half_window},       {"inner_steps", inner_steps}, {"inner_lr", inner_lr},
          {"learn_inner_lr", learn_inner_lr}, {"first_order", first_order}, {"anchor", anchor},
          {"train_data", train_data},         {"outer_lr", outer_lr},       {"outer_weight_decay", outer_weight_decay},
          {"grad_clip", grad_clip},           {"threads", threads},         {"batch_tasks", batch_tasks}};
}

nlohmann::json AdaptOptions::to_json() const {
  return {{"method", method},
          {"store", store},
          {"base", base},
          {"out", out},
          {"encoder", encoder},
          {"tasks", tasks},
          {"pretrain_tasks", pretrain_tasks},
          {"demos", demos},
          {"pretrain_demos", pretrain_demos},
          {"meta_tasks", meta_tasks},
          {"scope", scope},
          {"lora", lora.to_json()},
          {"epochs", epochs},
          {"save_every", save_every},
          {"optim", optim.to_json()},
          {"meta", meta.to_json()},
          {"replay_windows", replay_windows},
          {"replay_batch", replay_batch},
          {"goal_loss", goal_loss},
          {"goal_key", goal_key},
          {"object_key", object_key},
          {"cameras", cameras},
          {"proprio", proprio},
          {"run", run.to_json()}};
}

model::LoraOptions adapter_lora_options(const AdaptOptions& o, const model::PerFrameEncoderImpl& frame) {
  auto targets = o.lora.targets();
  bool names_frame = false;
  for (const auto& t : targets)
    for (const auto& s : frame.slots()) names_frame = names_frame || t == s.kind || t == s.name;
  if (o.scope != "all" || names_frame) return o.lora;
  // from images the new task's words can steer the visual features: the FiLM generators and the visual readout
  // (and, with goal_select, which object the grasp point is)
  for (const char* kind : {"film", "visual_out", "select"}) {
    bool has = false;
    for (const auto& s : frame.slots()) has = has || s.kind == kind;
    if (has) targets.push_back(kind);
  }
  return model::LoraOptions(o.lora).targets(targets);
}

void apply_paper_values(AdaptOptions& o, const std::vector<std::string>& keep) {
  auto given = [&](const char* field) { return std::find(keep.begin(), keep.end(), field) != keep.end(); };
  const PaperValues paper;
  if (!given("demos")) o.demos = paper.demos;
  if (!given("epochs")) o.epochs = paper.epochs;
  if (!given("save_every")) o.save_every = paper.save_every;
  if (!given("meta_iterations")) o.meta.iterations = paper.meta_iterations;
  if (!given("lora")) o.lora.rank(paper.lora_rank).alpha(paper.lora_rank);
}

}  // namespace omla::train
