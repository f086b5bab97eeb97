// A0 (patch encoder + spatial transformer) and A1 (ResNet-18 + FiLM + spatial softmax) visual encoders.
#include "model/encoders.h"

#include "core/check.h"

namespace omla::model {

namespace {
torch::Tensor conv(torch::nn::Conv2d& c, const torch::Tensor& x) {
  auto y = c(x);
  const auto& w = c->weight;  // (out, in, kh, kw)
  flops_add(2 * y.numel() * w.size(1) * w.size(2) * w.size(3));
  return y;
}
torch::nn::Conv2dOptions conv_opts(int64_t in, int64_t out, int64_t k, int64_t s, int64_t p) {
  return torch::nn::Conv2dOptions(in, out, k).stride(s).padding(p).bias(false);
}
}  // namespace

torch::Tensor prepare_images(const torch::Tensor& images, int size, const torch::TensorOptions& options,
                             const std::string& what) {
  OMLA_CHECK(images.defined(), what, "missing images");
  if (images.scalar_type() == torch::kUInt8) {
    OMLA_CHECK(images.dim() == 4 && images.size(3) == 3 && images.size(1) == size && images.size(2) == size, what,
               "uint8 images must be (N, " << size << ", " << size << ", 3) RGB, got " << shape_str(images));
    return images.to(options.device()).permute({0, 3, 1, 2}).to(options.dtype()).div(255.0).contiguous();
  }
  OMLA_CHECK(images.is_floating_point(), what, "images must be uint8 (N,H,W,3) or floating (N,3,H,W)");
  OMLA_CHECK(images.dim() == 4 && images.size(1) == 3 && images.size(2) == size && images.size(3) == size, what,
             "float images must be (N, 3, " << size << ", " << size << ") in [0, 1], got " << shape_str(images));
  return images.to(options);
}

// ---- A0 -----------------------------------------------------------------------------------------

PatchEncoderImpl::PatchEncoderImpl(const PolicyConfig& c) : config(c) { reset(); }
void PatchEncoderImpl::reset() {
  const int64_t s = config.patch_stem_channels, e = config.spatial_embed, p = config.patch_size;
  conv1 = register_module("conv1", torch::nn::Conv2d(conv_opts(3, s, 7, 2, 3)));
  bn1 = register_module("bn1", torch::nn::BatchNorm2d(s));
  conv2 = register_module("conv2", torch::nn::Conv2d(torch::nn::Conv2dOptions(s, e, p).stride(p)));
  bn2 = register_module("bn2", torch::nn::BatchNorm2d(e));
}
torch::Tensor PatchEncoderImpl::forward(const torch::Tensor& x) {
  auto h = torch::relu(bn1(conv(conv1, x)));
  h = bn2(conv(conv2, h));              // (N, E, s, s)
  return h.flatten(2).transpose(1, 2);  // (N, P, E)
}

ViltEncoderImpl::ViltEncoderImpl(const PolicyConfig& c) : config(c) { reset(); }
void ViltEncoderImpl::reset() {
  const int64_t e = config.spatial_embed, cams = config.cameras, p = config.patches_per_camera();
  patches = register_module("patches", torch::nn::ModuleList());
  for (int64_t i = 0; i < cams; ++i) patches->push_back(PatchEncoder(config));
  text_proj = register_module("text_proj", torch::nn::Linear(config.text_dim, e));
  if (config.text_film) {
    // starts as the identity: the patches are conditioned only as far as training finds it pays
    film = register_module("film", torch::nn::Linear(config.text_dim, 2 * e));
    torch::NoGradGuard no_grad;
    film->weight.zero_();
    film->bias.zero_();
  } else {
    film = nullptr;
  }
  spatial_token = register_parameter("spatial_token", torch::randn({e}) * 0.02);
  patch_pos = register_parameter("patch_pos", torch::randn({cams, p, e}) * 0.02);
  modality = register_parameter("modality", torch::randn({cams + 2, e}) * 0.02);
  layers = register_module("layers", torch::nn::ModuleList());
  for (int i = 0; i < config.spatial_layers; ++i)
    layers->push_back(
        TransformerLayer(TransformerLayerOptions(e, config.spatial_heads, config.spatial_head_dim, config.spatial_mlp)
                             .dropout(config.dropout)));
  ln = register_module("ln", torch::nn::LayerNorm(torch::nn::LayerNormOptions({e})));
  out = register_module("out", torch::nn::Linear(e, config.embed));
}
torch::Tensor ViltEncoderImpl::forward(const std::vector<torch::Tensor>& images, const torch::Tensor& task,
                                       const LoraView* lora, int slot_base) {
  auto slot = [&](int i) { return slot_base < 0 ? -1 : slot_base + i; };
  const int64_t n = task.size(0), e = config.spatial_embed, cams = config.cameras;
  std::vector<torch::Tensor> seq;
  seq.push_back((spatial_token + modality[0]).expand({n, 1, e}));
  torch::Tensor gamma, beta;  // (N, 1, E) each
  if (film) {
    auto gb = lora_linear(task, film, slot(0), lora).unsqueeze(1).chunk(2, 2);
    gamma = gb[0];
    beta = gb[1];
  }
  for (int64_t c = 0; c < cams; ++c) {
    auto p = patches[c]->as<PatchEncoderImpl>()->forward(images[c]);  // (N, P, E)
    if (film) p = p * (1 + gamma) + beta;
    seq.push_back(p + patch_pos[c] + modality[1 + c]);
  }
  seq.push_back((lora_linear(task, text_proj, -1, nullptr) + modality[cams + 1]).unsqueeze(1));
  auto x = torch::cat(seq, 1);  // (N, 2 + cams * P, E)
  torch::Tensor none;
  for (size_t i = 0; i < layers->size(); ++i) x = layers[i]->as<TransformerLayerImpl>()->forward(x, none);
  auto s = ln(x.select(1, 0));                                        // (N, E)
  return lora_linear(s, out, slot(film ? 1 : 0), lora).unsqueeze(1);  // (N, 1, D)
}

// ---- A1 -----------------------------------------------------------------------------------------

BasicBlockImpl::BasicBlockImpl(int64_t in, int64_t out, int64_t stride) : in_(in), out_(out), stride_(stride) {
  reset();
}
void BasicBlockImpl::reset() {
  conv1 = register_module("conv1", torch::nn::Conv2d(conv_opts(in_, out_, 3, stride_, 1)));
  bn1 = register_module("bn1", torch::nn::BatchNorm2d(out_));
  conv2 = register_module("conv2", torch::nn::Conv2d(conv_opts(out_, out_, 3, 1, 1)));
  bn2 = register_module("bn2", torch::nn::BatchNorm2d(out_));
  if (stride_ != 1 || in_ != out_) {
    down = register_module("down", torch::nn::Conv2d(conv_opts(in_, out_, 1, stride_, 0)));
    down_bn = register_module("down_bn", torch::nn::BatchNorm2d(out_));
  } else {
    down = nullptr;
    down_bn = nullptr;
  }
}
torch::Tensor BasicBlockImpl::forward(const torch::Tensor& x) {
  auto h = torch::relu(bn1(conv(conv1, x)));
  h = bn2(conv(conv2, h));
  auto s = down ? down_bn(conv(down, x)) : x;
  return torch::relu(h + s);
}

ResNetFilmEncoderImpl::ResNetFilmEncoderImpl(const PolicyConfig& c, bool object_points)
    : config(c), with_object_points(object_points) {
  reset();
}
void ResNetFilmEncoderImpl::reset() {
  const int64_t w = config.resnet_width;
  // the conv's stride: 1, 2, 2 (then the pool), 4 (then the pool)
  const int64_t conv_stride = config.resnet_stride == 8 ? 4 : std::min(config.resnet_stride, 2);
  conv1 = register_module("conv1", torch::nn::Conv2d(conv_opts(3, w, 7, conv_stride, 3)));
  bn1 = register_module("bn1", torch::nn::BatchNorm2d(w));
  blocks = register_module("blocks", torch::nn::ModuleList());
  blocks->push_back(BasicBlock(w, w, 1));
  blocks->push_back(BasicBlock(w, w, 1));
  blocks->push_back(BasicBlock(w, 2 * w, 2));
  blocks->push_back(BasicBlock(2 * w, 2 * w, 1));
  if (config.resnet_film) {
    film = register_module("film", torch::nn::ModuleList());
    for (int64_t ch : {w, w, 2 * w, 2 * w}) film->push_back(torch::nn::Linear(config.text_dim, 2 * ch));
  } else {
    film = nullptr;
  }
  keypoints = register_module("keypoints", torch::nn::Conv2d(torch::nn::Conv2dOptions(2 * w, w, 1)));
  object_keypoints =
      config.object_keypoints > 0 && with_object_points
          ? register_module("object_keypoints",
                            torch::nn::Conv2d(torch::nn::Conv2dOptions(2 * w, config.object_keypoints, 1)))
          : nullptr;
  out = register_module("out", torch::nn::Linear(2 * w, config.embed));
}

namespace {
// each channel's softmax over the grid, then its expected (x, y) in [-1, 1]: (N, K, h, w) -> (N, 2K)
torch::Tensor spatial_soft_argmax(const torch::Tensor& f) {
  const int64_t n = f.size(0), k = f.size(1), hh = f.size(2), ww = f.size(3);
  auto attn = torch::softmax(f.flatten(2), -1).view({n, k, hh, ww});
  auto ys = torch::linspace(-1, 1, hh, f.options()).view({1, 1, hh, 1});
  auto xs = torch::linspace(-1, 1, ww, f.options()).view({1, 1, 1, ww});
  auto ex = (attn * xs).sum({2, 3}), ey = (attn * ys).sum({2, 3});  // (N, K)
  return torch::stack({ex, ey}, -1).view({n, 2 * k});
}
}  // namespace

torch::Tensor ResNetFilmEncoderImpl::forward(const torch::Tensor& image, const torch::Tensor& task,
                                             const LoraView* lora, int slot_base, torch::Tensor* object_points) {
  auto slot = [&](int i) { return slot_base < 0 ? -1 : slot_base + i; };
  auto h = torch::relu(bn1(conv(conv1, image)));
  if (config.resnet_stride >= 4) h = torch::max_pool2d(h, 3, 2, 1);
  for (size_t i = 0; i < blocks->size(); ++i) {
    h = blocks[i]->as<BasicBlockImpl>()->forward(h);
    if (!film) continue;
    auto gb =
        lora_linear(task, torch::nn::Linear(film->ptr<torch::nn::LinearImpl>(i)), slot(int(i)), lora);  // (N, 2 ch)
    auto parts = gb.chunk(2, 1);
    h = (1 + parts[0].unsqueeze(-1).unsqueeze(-1)) * h + parts[1].unsqueeze(-1).unsqueeze(-1);
  }
  // the object keypoints read the same map; their loss reaches the blocks, not the task's keypoints
  if (object_points && object_keypoints) *object_points = spatial_soft_argmax(conv(object_keypoints, h));
  auto kp = spatial_soft_argmax(conv(keypoints, h));  // (N, 2K)
  return lora_linear(kp, out, slot(4), lora);         // (N, D)
}

// ---- the per-frame part -------------------------------------------------------------------------

PerFrameEncoderImpl::PerFrameEncoderImpl(const PolicyConfig& c) : config(c) {
  config.validate();
  reset();
}
void PerFrameEncoderImpl::reset() {
  if (config.encoder == Encoder::A0) {
    vilt = register_module("vilt", ViltEncoder(config));
    resnets = nullptr;
  } else {
    vilt = nullptr;
    resnets = register_module("resnets", torch::nn::ModuleList());
    for (int c = 0; c < config.cameras; ++c)
      resnets->push_back(ResNetFilmEncoder(config, c < config.object_head_cameras()));
  }
  // with goal_select the proprio token also reads the grasp point: the sequence part learns to move to it
  proprio = register_module(
      "proprio", Mlp(config.proprio_dim + (config.goal_select ? 3 : 0), config.proprio_hidden, config.embed));
  // task-agnostic features hold every object: which one is the target takes the task, and a product (an MLP)
  const bool agnostic = config.encoder == Encoder::A1 && !config.resnet_film && !config.goal_select;
  goal = config.goal_head && !agnostic
             ? register_module("goal", torch::nn::Linear(config.goal_select ? 3 : config.visual_dim(), 3))
             : nullptr;
  goal_mlp = config.goal_head && agnostic
                 ? register_module("goal_mlp", Mlp(config.visual_dim() + config.text_dim, 256, 3))
                 : nullptr;
  // the task picks one of the objects the object head sees: a new task's adapters learn a choice, not a detector
  select =
      config.goal_select ? register_module("select", torch::nn::Linear(config.text_dim, config.object_head)) : nullptr;
  if (select) {
    // the choice starts uniform and the picked position starts as the grasp point (both standardised, alike in x
    // and y): the grasp-point loss then favours the object that lies where the grasp is from the first step,
    // instead of settling early on a random one
    torch::NoGradGuard no_grad;
    select->weight.zero_();
    select->bias.zero_();
    goal->weight.copy_(torch::eye(3));
    goal->bias.zero_();
  }
  // every object, not only the instructed one: features that keep the objects a task does not name are what a
  // new task's adapters can select from
  objects = config.object_head > 0
                ? register_module("objects", torch::nn::Linear(config.object_input_dim(), 3 * config.object_head))
                : nullptr;
  proprio_mean = register_buffer("proprio_mean", torch::zeros({config.proprio_dim}));
  proprio_std = register_buffer("proprio_std", torch::ones({config.proprio_dim}));
  task_mean = register_buffer("task_mean", torch::zeros({config.text_dim}));
  task_scale = register_buffer("task_scale", torch::ones({1}));
  // the slot layout, once: each slot's name and where its base linear is (A1: per camera its FiLM generators,
  // then out). Where, not the linear itself: clone() replaces the modules of a ModuleList after reset()
  slots_.clear();
  slot_places_.clear();
  camera_slot_base_.clear();
  auto add_slot = [&](const std::string& name, const char* kind, int camera, int film) {
    slot_places_.push_back({camera, film});
    auto linear = slot_linear(int(slot_places_.size()) - 1);
    slots_.push_back({name, kind, linear->weight.size(1), linear->weight.size(0)});
  };
  if (vilt) {
    if (vilt->film) add_slot("frame.vilt.film", "film", -1, 0);
    add_slot("frame.vilt.out", "visual_out", -1, -1);
  } else {
    for (int c = 0; c < config.cameras; ++c) {
      auto* r = resnets[c]->as<ResNetFilmEncoderImpl>();
      const std::string p = "frame.resnets." + std::to_string(c) + ".";
      camera_slot_base_.push_back(int(slots_.size()));
      for (size_t i = 0; r->film && i < r->film->size(); ++i)
        add_slot(p + "film." + std::to_string(i), "film", c, int(i));
      add_slot(p + "out", "visual_out", c, -1);
    }
  }
  select_slot_ = -1;
  if (select) {
    add_slot("frame.select", "select", kSelect, -1);
    select_slot_ = int(slots_.size()) - 1;
  }
}

int PerFrameEncoderImpl::slot_index(const std::string& name) const {
  for (size_t i = 0; i < slots_.size(); ++i)
    if (slots_[i].name == name) return static_cast<int>(i);
  return -1;
}

torch::nn::Linear PerFrameEncoderImpl::slot_linear(int slot) {
  OMLA_CHECK(slot >= 0 && slot < static_cast<int>(slot_places_.size()), "slot", "no per-frame slot " << slot);
  const SlotPlace& at = slot_places_[size_t(slot)];
  if (at.camera == kSelect) return select;
  if (at.camera < 0) return at.film >= 0 ? vilt->film : vilt->out;
  auto* r = resnets[at.camera]->as<ResNetFilmEncoderImpl>();
  return at.film >= 0 ? torch::nn::Linear(r->film->ptr<torch::nn::LinearImpl>(size_t(at.film))) : r->out;
}

torch::TensorOptions PerFrameEncoderImpl::tensor_options() const {
  const auto& p = proprio->fc1->weight;
  return torch::TensorOptions().dtype(p.dtype()).device(p.device());
}

torch::Tensor PerFrameEncoderImpl::predict_objects(const torch::Tensor& object_input) {
  OMLA_CHECK(objects, "object_head", "this policy has no object-position head (pretrain with --object-loss)");
  OMLA_CHECK(object_input.dim() == 2 && object_input.size(1) == config.object_input_dim(), "object_head",
             "the object head reads (N, " << config.object_input_dim() << "), got " << shape_str(object_input));
  return objects(object_input).view({object_input.size(0), config.object_head, 3});
}

torch::Tensor PerFrameEncoderImpl::predict_goal(const torch::Tensor& visual, const torch::Tensor& task_in) {
  OMLA_CHECK(goal || goal_mlp, "goal_head", "this policy has no grasp-point head (pretrain with --goal-loss)");
  OMLA_CHECK(!select, "goal_head", "with goal_select the grasp point is FrameFeatures::goal (it reads the objects)");
  if (goal) return goal(visual);
  auto task = standardize_task(task_in.to(tensor_options()), task_mean, task_scale);
  return goal_mlp(torch::cat({visual, task}, 1));
}

torch::Tensor PerFrameEncoderImpl::choice_of(const torch::Tensor& task, const LoraView* lora) {
  // the logits centred and divided by sqrt(their variance across the objects + 1): small ones (a fresh head) stay
  // as they are, so the choice starts near uniform; large ones are bounded (at most 0.998 on one object), so that
  // a new task's choice (near a pretraining task's) never saturates and its gradient lives
  auto logits = lora_linear(task, select, select_slot_, lora);  // (N, O)
  return torch::softmax(kSelectSharpness * torch::layer_norm(logits, {logits.size(1)}, {}, {}, 1.0), 1);
}

torch::Tensor PerFrameEncoderImpl::object_choice(const torch::Tensor& task_in) {
  OMLA_CHECK(select, "goal_select", "this policy picks no object (pretrain with --goal-select)");
  OMLA_CHECK(task_in.dim() == 2 && task_in.size(1) == config.text_dim, "task",
             "task embeddings must be (N, " << config.text_dim << "), got " << shape_str(task_in));
  return choice_of(standardize_task(task_in.to(tensor_options()), task_mean, task_scale), nullptr);
}

FrameFeatures PerFrameEncoderImpl::forward(const std::vector<torch::Tensor>& images, const torch::Tensor& proprio_in,
                                           const torch::Tensor& task_in, const LoraView* lora) {
  const auto opts = tensor_options();
  OMLA_CHECK(static_cast<int>(images.size()) == config.cameras, "images",
             "expected " << config.cameras << " camera image tensors, got " << images.size());
  OMLA_CHECK(proprio_in.defined() && proprio_in.dim() == 2 && proprio_in.size(1) == config.proprio_dim, "proprio",
             "proprio must be (N, " << config.proprio_dim << "), got " << shape_str(proprio_in));
  const int64_t n = proprio_in.size(0);
  OMLA_CHECK(n > 0, "proprio", "no frames");
  std::vector<torch::Tensor> imgs;
  for (int c = 0; c < config.cameras; ++c) {
    imgs.push_back(prepare_images(images[c], config.image_size, opts, "images[" + std::to_string(c) + "]"));
    OMLA_CHECK(imgs.back().size(0) == n, "images",
               "camera " << c << " has " << imgs.back().size(0) << " frames, proprio has " << n);
  }
  OMLA_CHECK(task_in.defined() && ((task_in.dim() == 1 && task_in.size(0) == config.text_dim) ||
                                   (task_in.dim() == 2 && task_in.size(0) == n && task_in.size(1) == config.text_dim)),
             "task",
             "task embedding must be (" << config.text_dim << ") or (N=" << n << ", " << config.text_dim << "), got "
                                        << shape_str(task_in));
  auto task = standardize_task(task_in.to(opts), task_mean, task_scale);
  if (task.dim() == 1) task = task.unsqueeze(0).expand({n, config.text_dim});
  // standardised like the demos: positions of a few cm and finger gaps of mm become unit-scale inputs
  auto prop = (proprio_in.to(opts) - proprio_mean) / proprio_std;

  if (lora)
    OMLA_CHECK(lora->slot_to_param.size() == slots_.size() && lora->params, "adapter",
               "adapter binding does not belong to this per-frame part");
  torch::Tensor img_tokens;    // (N, image_tokens, D)
  torch::Tensor object_input;  // (N, object_input_dim) where the object head reads other than all of f_ve
  if (config.encoder == Encoder::A0) {
    img_tokens = vilt->forward(imgs, task, lora, 0);
  } else {
    std::vector<torch::Tensor> per_cam, object_points(size_t(config.cameras));
    for (int c = 0; c < config.cameras; ++c)
      per_cam.push_back(resnets[c]->as<ResNetFilmEncoderImpl>()->forward(
          imgs[c], task, lora, camera_slot_base_[size_t(c)], objects ? &object_points[size_t(c)] : nullptr));
    img_tokens = torch::stack(per_cam, 1);
    // the object head's cameras: the first object_head_cameras()
    const int64_t seen = config.object_head_cameras();
    if (objects && config.object_keypoints > 0)
      object_input = torch::cat(std::vector<torch::Tensor>(object_points.begin(), object_points.begin() + seen), 1);
    else if (objects && seen < config.cameras) object_input = img_tokens.narrow(1, 0, seen).flatten(1);
  }
  FrameFeatures f;
  f.visual = img_tokens.flatten(1);
  f.object_input = object_input.defined() ? object_input : f.visual;
  if (select) {
    // the objects weighted by the task's choice, then mapped to a grasp point. The objects enter detached: the
    // grasp-point loss trains the choice, and cannot make an object the scene lacks (its position unsupervised)
    // into a second grasp-point head. The proprio token reads the grasp point detached too: the actions learn to
    // go there, and leave where it is to the grasp-point loss
    f.choice = choice_of(task, lora);                                                         // (N, O)
    auto picked = (f.choice.unsqueeze(2) * predict_objects(f.object_input).detach()).sum(1);  // (N, 3)
    f.goal = goal(picked);                                                                  // (N, 3)
    prop = torch::cat({prop, f.goal.detach()}, 1);
  }
  f.tokens = torch::cat({img_tokens, proprio->forward(prop).unsqueeze(1)}, 1);
  return f;
}

}  // namespace omla::model
