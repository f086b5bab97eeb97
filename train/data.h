// Training data in memory: episode selection, window batches from the feature cache, and window batches
// from images with each distinct frame once (pretraining, --scope all).
#pragma once

#include <torch/torch.h>

#include <map>
#include <memory>
#include <string>
#include <vector>

#include "features/cache_reader.h"
#include "formats/episode_store.h"
#include "formats/window_sampler.h"
#include "model/augment.h"
#include "model/policy.h"

namespace omla::train {

// The first `n` episodes (0 = all) of `task`, taken from the store's "train" episode set when it has one.
std::vector<int64_t> task_episodes(const formats::EpisodeStore& store, int64_t task, int64_t n);

// The kind and range of every action dimension over the steps of `episodes` (model::ActionSpec::measure).
model::ActionSpec find_action_spec(const formats::EpisodeStore& store, const std::vector<int64_t>& episodes);

// `--cameras` names one store column for each of the policy's cameras (evaluation and serving render those, in
// order); throws omla::Error naming the flag otherwise.
void check_camera_columns(const std::vector<std::string>& cameras, const model::PolicyConfig& config);

// The window spec of training: C = history steps, no padding before the start, C - 1 after the end.
formats::WindowSpec training_window_spec(int history);

// ER's replay memory: the first `per_task` windows (in the sampler's (episode, start) order) of each task's
// episodes, tasks in map order.
std::vector<formats::Window> replay_buffer(const formats::EpisodeStore& store,
                                           const std::map<int64_t, std::vector<int64_t>>& tasks, int history,
                                           int64_t per_task);

// A batch of windows for the sequence part.
struct Batch {
  torch::Tensor tokens;   // (B, C, frame_tokens, D)
  torch::Tensor task;     // (B, E) task embeddings
  torch::Tensor actions;  // (B, C, chunk * A)
  torch::Tensor pad;      // (B, C) bool, true = real step
  int64_t size() const { return tokens.defined() ? tokens.size(0) : 0; }
  int64_t real_steps() const;  // number of true entries of pad
};

// Task embeddings of every store task, with the text encoder recorded in a feature cache (or given).
torch::Tensor store_task_embeddings(const formats::EpisodeStore& store,
                                    const model::TextEncoderOptions& text);  // (tasks, E)
model::TextEncoderOptions cache_text_encoder(const features::FeatureCache& cache);

// The cache's tokens, the store's actions and the task embeddings, in memory; windows -> batches.
class CachedData {
 public:
  // `chunk`: each step's target is its action and the next chunk - 1 of its episode (model::chunk_actions)
  CachedData(const formats::EpisodeStore& store, features::FeatureCache cache, torch::Tensor task_embeddings,
             int history, int chunk, torch::Dtype dtype, torch::Device device);
  const formats::WindowSampler& windows() const { return all_; }  // every store episode (for gather)
  const features::FeatureCache& cache() const { return cache_; }
  // The batch of `windows` on the device, in the model's dtype.
  Batch batch(const std::vector<formats::Window>& windows) const;
  Batch batch(const formats::Window* windows, int64_t n) const;
  torch::Tensor task_embedding(int64_t task) const { return task_embeddings_[task]; }  // (E)

 private:
  const formats::EpisodeStore& store_;
  features::FeatureCache cache_;
  formats::WindowSampler all_;
  std::vector<float> actions_;         // (steps, chunk * A)
  std::vector<int64_t> episode_task_;  // (episodes,)
  int64_t action_dim_ = 0;
  torch::Tensor task_embeddings_;  // (tasks, E)
  torch::Dtype dtype_;
  torch::Device device_;
};

// A batch of windows from images: each distinct frame of the windows appears once.
struct ImageBatch {
  std::vector<torch::Tensor> images;  // per camera uint8 (N, H, W, 3), N distinct frames
  torch::Tensor proprio;              // (N, P)
  torch::Tensor frame_task;           // (N, E)
  torch::Tensor frame_index;          // (B * C) int64: window step -> distinct frame
  torch::Tensor task;                 // (B, E)
  torch::Tensor actions;              // (B, C, chunk * A)
  torch::Tensor pad;                  // (B, C) bool
  torch::Tensor goal;                 // (N, 3) standardised grasp point of each frame's episode (with use_grasp_goals)
  torch::Tensor goal_valid;           // (N,) bool: the frame comes before the grasp (the target is still where it lies)
  torch::Tensor goal_object;          // (N,) int64: the object the frame's episode grasps, -1 unknown (use_grasp_goals)
  torch::Tensor objects;              // (N, O, 3) standardised position of every object (with use_object_positions)
  torch::Tensor objects_valid;        // (N, O) bool: the object is in the frame's scene
  int64_t windows = 0, steps = 0;     // B, C
  int64_t frames() const { return proprio.size(0); }
};

class ImageData {
 public:
  ImageData(const formats::EpisodeStore& store, std::vector<std::string> cameras, std::vector<std::string> proprio,
            torch::Tensor task_embeddings, int history, int chunk, int image_size, int proprio_dim);
  const formats::WindowSampler& windows() const { return all_; }
  ImageBatch batch(const formats::Window* windows, int64_t n) const;  // CPU tensors (float32 / uint8)
  // The mean and std (P,) of the proprio over every step of `episodes`.
  std::pair<std::vector<float>, std::vector<float>> proprio_stats(const std::vector<int64_t>& episodes) const;
  // Labels every frame before its episode's first grasp (action[gripper_dim] > 0) with the gripper's position
  // at that grasp (the first 3 values of `position_key`), standardised over `episodes`: where the demo went to
  // pick the target, an auxiliary target for the visual encoder. With `objects_key` (O x 4 values per step, as
  // use_object_positions reads) it also names the object each episode grasps: the one in the scene nearest (in x
  // and y) to the grasp point at the grasp. Returns the frames labelled.
  int64_t use_grasp_goals(const std::string& position_key, int gripper_dim, const std::vector<int64_t>& episodes,
                          const std::string& objects_key = "");
  // Labels every frame with the positions (O, 3) of `objects_key` (O x 4 values per step: x, y, z and 1 where the
  // object is in the scene, 0 where not), each axis standardised over `episodes`: where every object lies, the one
  // a task names and the others, an auxiliary target for the visual encoder. Returns O.
  int64_t use_object_positions(const std::string& objects_key, const std::vector<int64_t>& episodes);

 private:
  const formats::EpisodeStore& store_;
  std::vector<std::string> cameras_;
  formats::WindowSampler all_;
  std::vector<float> proprio_;                // (steps, P)
  std::vector<float> actions_;                // (steps, chunk * A): a step's own action first
  std::vector<float> goals_;                  // (steps, 3) standardised grasp points, empty without use_grasp_goals
  std::vector<uint8_t> goal_valid_;           // (steps,)
  std::vector<int64_t> goal_object_;          // (steps,) the grasped object, -1 unknown; empty without objects_key
  std::vector<float> objects_;                // (steps, O, 3) standardised, 0 where not valid; empty without
  std::vector<uint8_t> objects_valid_;        // (steps, O)
  int64_t object_count_ = 0;                  // O
  int64_t proprio_dim_ = 0, action_dim_ = 0;  // action_dim_: chunk * A
  int64_t chunk_ = 1;
  int image_size_;
  torch::Tensor task_embeddings_;  // (tasks, E)
};

// The per-frame part's tokens of every step of `episodes` (eval mode, no augmentation), as an in-memory cache
// covering the whole store (other rows zero): what phase 2 of pretraining trains the sequence part on.
// `frames` must be built with history 1.
features::FeatureCache encode_episodes(model::Policy& policy, const formats::EpisodeStore& store,
                                       const ImageData& frames, const std::vector<int64_t>& episodes, int64_t batch);

// The whole policy on an image batch: augment (when `augment`), encode the distinct frames once, then the
// sequence part on the windows. Returns GMM params (B, C, K, A); `frames`, when given, receives the distinct
// frames' per-frame features (f_ve, the object head's input). With `adapter`, both parts run adapted by its own
// params() (trainable).
model::GmmParams forward_images(model::Policy& policy, const ImageBatch& batch, const model::AugmentOptions* augment,
                                Rng& rng, model::FrameFeatures* frames = nullptr,
                                const model::Adapter* adapter = nullptr);

// Turns on the grasp-point labels of `data` (ImageData::use_grasp_goals) for the `--goal-loss` of pretrain and
// adapt: the gripper is the last binary dimension of `spec`; `episodes` give the standardisation. Checks the
// store has `goal_key`, naming `flag`. With `objects_key` and a store that has it, the frames also name the object
// their episode grasps (for a goal_select policy's choice). Returns the number of labelled frames.
int64_t enable_grasp_goals(ImageData& data, const formats::EpisodeStore& store, const model::ActionSpec& spec,
                           const std::string& goal_key, const std::vector<int64_t>& episodes,
                           const std::string& objects_key = "");

// The object-position loss: the MSE of the policy's object head on the batch's frames' FrameFeatures::object_input
// (N, object_input_dim) against every object's standardised position, over the objects in each frame's scene;
// undefined when none is.
torch::Tensor object_position_loss(model::Policy& policy, const ImageBatch& batch, const torch::Tensor& object_input);

// The grasp-point loss: the MSE of the policy's grasp-point head (on the batch's frames' f_ve, or their
// FrameFeatures::goal with goal_select) against their standardised grasp points, over the frames before a grasp;
// with goal_select and known grasped objects (ImageBatch::goal_object) plus the choice's negative log-likelihood
// of that object. Undefined when the batch has no frame before a grasp.
torch::Tensor grasp_point_loss(model::Policy& policy, const ImageBatch& batch, const model::FrameFeatures& frames);

// The weights of the auxiliary losses on f_ve (0 = off), and the values they took on the last batch.
struct AuxiliaryLosses {
  double goal_weight = 0;    // grasp_point_loss
  double object_weight = 0;  // object_position_loss
  double goal_mse = 0;       // (output) 0 when off or unlabelled; with goal_select it includes the choice's NLL
  double object_mse = 0;     // (output)
};

// The loss of an image batch, pretraining's and fine-tuning's: the BC NLL of forward_images (augmented) plus each
// auxiliary loss of `aux` whose weight is positive, on the frames the batch labels; their values go to `aux`.
torch::Tensor image_batch_loss(model::Policy& policy, const ImageBatch& batch, const model::AugmentOptions& augment,
                               Rng& rng, AuxiliaryLosses& aux, const model::Adapter* adapter = nullptr);

}  // namespace omla::train
