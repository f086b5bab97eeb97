// The frozen per-frame part: visual encoders (A0 ViLT-style, A1 ResNet-18-style) and the proprio MLP.
#pragma once

#include <torch/torch.h>

#include <string>
#include <vector>

#include "model/config.h"
#include "model/modules.h"

namespace omla::model {

// What the per-frame part gives for N frames; everything depends only on one frame and its task.
struct FrameFeatures {
  torch::Tensor tokens;  // (N, frame_tokens, D): image tokens, then the proprio token (the sequence part's input)
  torch::Tensor visual;  // (N, F = visual_dim): f_ve, the image tokens flattened (nearest-neighbour anchors)
  torch::Tensor object_input;  // (N, object_input_dim): what the object head reads (f_ve, or its own keypoints)
  torch::Tensor goal;    // (N, 3): the standardised grasp point the proprio token read (goal_select), else undefined
  torch::Tensor choice;  // (N, O): the weight the task gives each object (goal_select), else undefined
};

// One camera's images as the network's input: uint8 (N, H, W, 3) RGB 0..255 (the store's layout) becomes
// float (N, 3, H, W) / 255; floating (N, 3, H, W) in [0, 1] is taken as is. Cast to `options` (dtype,
// device). H = W = image_size, else omla::Error naming `what`.
torch::Tensor prepare_images(const torch::Tensor& images, int image_size, const torch::TensorOptions& options,
                             const std::string& what);

// A0 patch encoder: Conv7x7 s2 + BN + ReLU, Conv k=p s=p + BN. (N, 3, H, W) -> (N, P, spatial_embed).
class PatchEncoderImpl : public torch::nn::Cloneable<PatchEncoderImpl> {
 public:
  explicit PatchEncoderImpl(const PolicyConfig& c);
  void reset() override;
  torch::Tensor forward(const torch::Tensor& x);
  PolicyConfig config;
  torch::nn::Conv2d conv1{nullptr}, conv2{nullptr};
  torch::nn::BatchNorm2d bn1{nullptr}, bn2{nullptr};
};
TORCH_MODULE(PatchEncoder);

// A0: patch encoders (one per camera) and a spatial transformer over [SPATIAL, patches of every camera,
// text], with learned patch positions and modality embeddings; the SPATIAL output -> Linear to D.
class ViltEncoderImpl : public torch::nn::Cloneable<ViltEncoderImpl> {
 public:
  explicit ViltEncoderImpl(const PolicyConfig& c);
  void reset() override;
  // images: one (N, 3, H, W) float per camera; task (N, E). Returns image tokens (N, 1, D). `lora` adapts
  // film (slot slot_base) and out (slot_base + 1).
  torch::Tensor forward(const std::vector<torch::Tensor>& images, const torch::Tensor& task,
                        const LoraView* lora = nullptr, int slot_base = -1);
  PolicyConfig config;
  torch::nn::ModuleList patches{nullptr};  // of PatchEncoder, one per camera
  torch::nn::Linear text_proj{nullptr};    // E -> spatial_embed
  torch::nn::Linear film{nullptr};         // E -> 2 spatial_embed: (gamma, beta) of every patch (config.text_film)
  torch::Tensor spatial_token;             // (spatial_embed)
  torch::Tensor patch_pos;                 // (cameras, P, spatial_embed)
  torch::Tensor modality;                  // (cameras + 2, spatial_embed): spatial, cameras..., text
  torch::nn::ModuleList layers{nullptr};   // of TransformerLayer
  torch::nn::LayerNorm ln{nullptr};
  torch::nn::Linear out{nullptr};  // spatial_embed -> D
};
TORCH_MODULE(ViltEncoder);

// A ResNet basic block (two 3x3 convs with BN, identity or 1x1 s2 shortcut).
class BasicBlockImpl : public torch::nn::Cloneable<BasicBlockImpl> {
 public:
  BasicBlockImpl(int64_t in, int64_t out, int64_t stride);
  void reset() override;
  torch::Tensor forward(const torch::Tensor& x);  // (N, in, H, W) -> (N, out, H/stride, W/stride)
  int64_t in_, out_, stride_;
  torch::nn::Conv2d conv1{nullptr}, conv2{nullptr}, down{nullptr};
  torch::nn::BatchNorm2d bn1{nullptr}, bn2{nullptr}, down_bn{nullptr};
};
TORCH_MODULE(BasicBlock);

// A1, one camera: ResNet-18 stem + layer1 (width) + layer2 (2 width), FiLM h = (1 + gamma) h + beta from the
// task embedding after each of the 4 blocks, 1x1 conv to `width` keypoints, spatial softmax, Linear to D.
class ResNetFilmEncoderImpl : public torch::nn::Cloneable<ResNetFilmEncoderImpl> {
 public:
  // `object_points`: this camera has the object keypoints (config.object_keypoints > 0) that the object head reads
  explicit ResNetFilmEncoderImpl(const PolicyConfig& c, bool object_points = true);
  void reset() override;
  // (N,3,H,W), (N,E) -> (N, D); `lora` adapts the FiLM generators (slots slot_base + 0..3) and out (+ 4).
  // `object_points`, when given and this camera has object keypoints, receives them (N, 2 K_o).
  torch::Tensor forward(const torch::Tensor& image, const torch::Tensor& task, const LoraView* lora = nullptr,
                        int slot_base = -1, torch::Tensor* object_points = nullptr);
  PolicyConfig config;
  bool with_object_points;
  torch::nn::Conv2d conv1{nullptr}, keypoints{nullptr};
  torch::nn::Conv2d object_keypoints{nullptr};  // 2 width -> K_o: the object head's own (config.object_keypoints)
  torch::nn::BatchNorm2d bn1{nullptr};
  torch::nn::ModuleList blocks{nullptr};  // of BasicBlock (4)
  torch::nn::ModuleList film{nullptr};    // of Linear E -> 2 * channels (4)
  torch::nn::Linear out{nullptr};         // 2 * keypoints -> D
};
TORCH_MODULE(ResNetFilmEncoder);

// The per-frame part: the visual encoder chosen by config.encoder and the proprio MLP (hidden proprio_hidden).
class PerFrameEncoderImpl : public torch::nn::Cloneable<PerFrameEncoderImpl> {
 public:
  explicit PerFrameEncoderImpl(const PolicyConfig& c);
  void reset() override;
  // images: one per camera (see prepare_images; uint8 (N,H,W,3) or float (N,3,H,W)); proprio (N, proprio_dim);
  // task (N, E) or (E) for all frames. Inputs are moved to this module's device. Returns FrameFeatures.
  // `lora` (bound by Adapter::bind_frame) adapts the slots below.
  FrameFeatures forward(const std::vector<torch::Tensor>& images, const torch::Tensor& proprio,
                        const torch::Tensor& task, const LoraView* lora = nullptr);
  // The adaptable linears, in slot order: per A1 camera c its FiLM generators "frame.resnets.<c>.film.<i>"
  // (kind film, i = 0..3) and its output "frame.resnets.<c>.out" (kind visual_out); A0 "frame.vilt.film"
  // (when text_film) and "frame.vilt.out"; with goal_select last "frame.select" (kind select). Adapting them from
  // images lets a new task's words steer the visual features, which a frozen per-frame part (the feature cache)
  // cannot.
  const std::vector<LoraSlot>& slots() const { return slots_; }
  int slot_index(const std::string& name) const;  // -1 when there is no such slot
  torch::nn::Linear slot_linear(int slot);        // the base linear of a slot
  torch::TensorOptions tensor_options() const;    // the dtype and device of this module's parameters
  // The standardised grasp point (N, 3) from f_ve (N, F) and the raw task embedding (N, E) (config.goal_head;
  // with goal_select FrameFeatures::goal holds it).
  torch::Tensor predict_goal(const torch::Tensor& visual, const torch::Tensor& task);
  // goal_select: the weights (N, object_head) the raw task embeddings (N, E) give each object (the base's choice).
  torch::Tensor object_choice(const torch::Tensor& task);
  // Every object's standardised position (N, object_head, 3) from FrameFeatures::object_input (config.object_head).
  torch::Tensor predict_objects(const torch::Tensor& object_input);

  PolicyConfig config;
  ViltEncoder vilt{nullptr};               // A0
  torch::nn::ModuleList resnets{nullptr};  // A1: of ResNetFilmEncoder, one per camera
  Mlp proprio{nullptr};                    // proprio_dim -> proprio_hidden -> D
  torch::nn::Linear goal{nullptr};  // F -> 3: the standardised grasp point from f_ve (config.goal_head; training only);
                                    // goal_select: 3 -> 3, from the picked object's position to the grasp point
  torch::nn::Linear select{nullptr};  // E -> object_head: which object the task names, softmax weights (goal_select)
  Mlp goal_mlp{nullptr};       // F + E -> 3: the same from f_ve and the task, when f_ve is task-agnostic (!resnet_film)
  torch::nn::Linear objects{nullptr};  // object_input_dim -> object_head * 3: every object's position (training only)
  torch::Tensor proprio_mean;  // (proprio_dim,) subtracted before the MLP (buffer; the demos' mean)
  torch::Tensor proprio_std;   // (proprio_dim,) divided by after it (buffer; the demos' std, floored)
  torch::Tensor task_mean;     // (text_dim,) subtracted from the task embedding (buffer; see standardize_task)
  torch::Tensor task_scale;    // (1,) divided by after it (buffer)

 private:
  std::vector<LoraSlot> slots_;
  struct SlotPlace {
    int camera;  // A1's camera, -1 = A0's spatial transformer, kSelect = the goal's object selection
    int film;    // its FiLM generator, -1 = its out
  };
  torch::Tensor choice_of(const torch::Tensor& task, const LoraView* lora);  // standardised task (N, E) -> (N, O)
  static constexpr int kSelect = -2;
  static constexpr double kSelectSharpness = 2.5;  // goal_select: the standardised logits' scale
  std::vector<SlotPlace> slot_places_;  // (slots,) where each slot's base linear is
  std::vector<int> camera_slot_base_;   // A1: each camera's first slot
  int select_slot_ = -1;                // goal_select: the selection's slot
};
TORCH_MODULE(PerFrameEncoder);

}  // namespace omla::model
