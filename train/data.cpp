#include "train/data.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <sstream>

#include "core/check.h"
#include "model/augment.h"

namespace omla::train {

void check_camera_columns(const std::vector<std::string>& cameras, const model::PolicyConfig& config) {
  OMLA_CHECK(
      int(cameras.size()) == config.cameras, "--cameras",
      "the policy takes " << config.cameras << " camera columns (agent view, eye in hand), got " << cameras.size());
}

std::vector<int64_t> task_episodes(const formats::EpisodeStore& store, int64_t task, int64_t n) {
  OMLA_CHECK(task >= 0 && task < int64_t(store.tasks().size()), "--tasks",
             "task " << task + 1 << " is not in the store (it has " << store.tasks().size() << " tasks)");
  std::vector<int64_t> eps = store.episodes_of_task(task);
  auto sets = store.attrs().value("episode_sets", nlohmann::json::object());
  if (sets.contains("train")) {
    auto train = store.episode_set("train");
    std::vector<int64_t> keep;
    std::sort(train.begin(), train.end());
    for (auto e : eps)
      if (std::binary_search(train.begin(), train.end(), e)) keep.push_back(e);
    eps = keep;
  }
  std::sort(eps.begin(), eps.end());
  if (n > 0) {
    OMLA_CHECK(
        int64_t(eps.size()) >= n, "--demos",
        "task " << task + 1 << " has " << eps.size() << " training episodes, fewer than the " << n << " asked for");
    eps.resize(size_t(n));
  }
  OMLA_CHECK(!eps.empty(), "--tasks", "task " << task + 1 << " has no training episodes in " << store.path());
  return eps;
}

formats::WindowSpec training_window_spec(int history) {
  formats::WindowSpec s;
  s.length = history;
  s.pad_before = 0;
  s.pad_after = history - 1;
  return s;
}

std::vector<formats::Window> replay_buffer(const formats::EpisodeStore& store,
                                           const std::map<int64_t, std::vector<int64_t>>& tasks, int history,
                                           int64_t per_task) {
  std::vector<formats::Window> out;
  for (auto& [t, eps] : tasks) {
    formats::WindowSampler ts(training_window_spec(history), store.episode_ends(), eps);
    for (int64_t i = 0; i < std::min(per_task, ts.num_windows()); ++i) out.push_back(ts.window(i));
  }
  return out;
}

int64_t Batch::real_steps() const {
  return pad.defined() ? pad.sum().item<int64_t>() : tokens.size(0) * tokens.size(1);
}

model::TextEncoderOptions cache_text_encoder(const features::FeatureCache& cache) {
  auto pre = cache.attrs.value("preprocessing", nlohmann::json::object());
  OMLA_CHECK(pre.contains("text_encoder"), "features/" + cache.encoder_id,
             "the cache does not record its text encoder");
  return model::TextEncoderOptions::from_json(pre["text_encoder"]);
}

torch::Tensor store_task_embeddings(const formats::EpisodeStore& store, const model::TextEncoderOptions& text) {
  model::TaskEmbeddings emb(model::make_text_encoder(text));
  OMLA_CHECK(!store.tasks().empty(), store.path(), "the store has no tasks");
  return emb.batch(store.tasks()).contiguous();
}

namespace {

std::vector<float> read_floats(const formats::EpisodeStore& store, const std::string& key, int64_t* dim) {
  const auto* f = store.spec().find(key);
  OMLA_CHECK(f != nullptr, store.path(), "the store has no column '" << key << "'");
  OMLA_CHECK(f->dtype == formats::dtype_f32() && f->shape.size() == 1, key, "expected a float32 (n,) column");
  *dim = f->shape[0];
  return store.array(key).read_all_as<float>(2);
}

// the store's actions as chunking targets (steps, chunk * A); *dim = chunk * A
std::vector<float> chunked_actions(const formats::EpisodeStore& store, int chunk, int64_t* dim) {
  int64_t A = 0;
  auto steps = read_floats(store, "action", &A);
  auto actions = model::chunk_actions(steps, A, store.episode_ends(), chunk);
  *dim = A * chunk;
  return actions;
}

}  // namespace

model::ActionSpec find_action_spec(const formats::EpisodeStore& store, const std::vector<int64_t>& episodes) {
  int64_t A = 0;
  auto actions = read_floats(store, "action", &A);
  std::vector<float> selected;
  for (auto e : episodes)
    selected.insert(selected.end(), actions.begin() + store.episode_start(e) * A,
                    actions.begin() + (store.episode_start(e) + store.episode_length(e)) * A);
  return model::ActionSpec::measure(selected, A);
}

CachedData::CachedData(const formats::EpisodeStore& store, features::FeatureCache cache, torch::Tensor task_embeddings,
                       int history, int chunk, torch::Dtype dtype, torch::Device device)
    : store_(store),
      cache_(std::move(cache)),
      all_(training_window_spec(history), store.episode_ends()),
      task_embeddings_(std::move(task_embeddings)),
      dtype_(dtype),
      device_(device) {
  actions_ = chunked_actions(store, chunk, &action_dim_);
  OMLA_CHECK(int64_t(cache_.tokens.size()) == store.num_steps() * cache_.frame_tokens * cache_.embed,
             "features/" + cache_.encoder_id, "the cache does not cover every store step");
  for (int64_t e = 0; e < store.num_episodes(); ++e) episode_task_.push_back(store.episode_task(e));
}

Batch CachedData::batch(const std::vector<formats::Window>& windows) const {
  return batch(windows.data(), int64_t(windows.size()));
}

Batch CachedData::batch(const formats::Window* w, int64_t n) const {
  const int64_t C = all_.spec().length, T = cache_.frame_tokens, D = cache_.embed;
  Batch b;
  auto tokens = torch::empty({n, C, T, D}, torch::kFloat32);
  auto actions = torch::empty({n, C, action_dim_}, torch::kFloat32);
  auto pad = torch::empty({n, C}, torch::kUInt8);
  formats::MemoryRows tok_rows(cache_.tokens.data(), size_t(T * D) * 4, store_.num_steps());
  formats::MemoryRows act_rows(actions_.data(), size_t(action_dim_) * 4, store_.num_steps());
  all_.gather(w, n, tok_rows, static_cast<uint8_t*>(tokens.data_ptr()));
  all_.gather(w, n, act_rows, static_cast<uint8_t*>(actions.data_ptr()));
  all_.pad_mask(w, n, pad.data_ptr<uint8_t>());
  auto idx = torch::empty({n}, torch::kInt64);
  for (int64_t i = 0; i < n; ++i) idx[i] = episode_task_[size_t(w[i].episode)];
  auto opts = torch::TensorOptions().dtype(dtype_).device(device_);
  b.tokens = tokens.to(opts);
  b.actions = actions.to(opts);
  b.pad = pad.to(torch::kBool).to(device_);
  b.task = task_embeddings_.index_select(0, idx).to(opts);
  return b;
}

ImageData::ImageData(const formats::EpisodeStore& store, std::vector<std::string> cameras,
                     std::vector<std::string> proprio, torch::Tensor task_embeddings, int history, int chunk,
                     int image_size, int proprio_dim)
    : store_(store),
      cameras_(std::move(cameras)),
      all_(training_window_spec(history), store.episode_ends()),
      image_size_(image_size),
      task_embeddings_(std::move(task_embeddings)) {
  for (auto& cam : cameras_) {
    const auto* f = store.spec().find(cam);
    OMLA_CHECK(f != nullptr, store.path(), "the store has no camera column '" << cam << "'");
    OMLA_CHECK(f->dtype == formats::dtype_u8() && f->shape.size() == 3 && f->shape[0] == image_size &&
                   f->shape[1] == image_size && f->shape[2] == 3,
               cam, "a camera column must be uint8 (" << image_size << ", " << image_size << ", 3) for this policy");
  }
  // proprio columns concatenated per step (their width checked before any is read)
  proprio_dim_ = formats::proprio_width(store, proprio);
  OMLA_CHECK(proprio_dim_ == proprio_dim, "--proprio",
             "the proprio columns give " << proprio_dim_ << " values per step but the policy expects " << proprio_dim);
  std::vector<std::vector<float>> cols;
  std::vector<int64_t> dims;
  for (auto& key : proprio) {
    int64_t d = 0;
    cols.push_back(read_floats(store, key, &d));
    dims.push_back(d);
  }
  const int64_t N = store.num_steps();
  proprio_.resize(size_t(N * proprio_dim_));
  for (int64_t r = 0; r < N; ++r) {
    int64_t off = 0;
    for (size_t c = 0; c < cols.size(); ++c) {
      std::copy_n(cols[c].data() + r * dims[c], dims[c], proprio_.data() + r * proprio_dim_ + off);
      off += dims[c];
    }
  }
  actions_ = chunked_actions(store, chunk, &action_dim_);
  chunk_ = chunk;
}

std::pair<std::vector<float>, std::vector<float>> ImageData::proprio_stats(const std::vector<int64_t>& episodes) const {
  const size_t P = size_t(proprio_dim_);
  std::vector<double> sum(P, 0.0), sq(P, 0.0);
  int64_t n = 0;
  for (auto e : episodes)
    for (int64_t r = store_.episode_start(e), end = r + store_.episode_length(e); r < end; ++r, ++n)
      for (size_t k = 0; k < P; ++k) {
        double v = proprio_[size_t(r) * P + k];
        sum[k] += v;
        sq[k] += v * v;
      }
  std::vector<float> mean(P, 0.f), sd(P, 1.f);
  for (size_t k = 0; k < P && n > 0; ++k) {
    double m = sum[k] / double(n);
    mean[k] = float(m);
    sd[k] = float(std::sqrt(std::max(0.0, sq[k] / double(n) - m * m)));
  }
  return {mean, sd};
}

namespace {

// The mean and 1 / std (the std floored at 1e-3) of each of 3 axes over the valid entries of `episodes`' steps,
// `per_step` entries a step: entry i is values[i * stride + 0..2], counted where valid[i]. Returns their number.
int64_t measure_axes(const formats::EpisodeStore& store, const std::vector<int64_t>& episodes, int64_t per_step,
                     const float* values, int64_t stride, const uint8_t* valid, float mean[3], float inv_std[3]) {
  double sum[3] = {0, 0, 0}, sq[3] = {0, 0, 0};
  int64_t count = 0;
  for (auto e : episodes)
    for (int64_t i = store.episode_start(e) * per_step,
                 end = (store.episode_start(e) + store.episode_length(e)) * per_step;
         i < end; ++i) {
      if (!valid[i]) continue;
      for (int k = 0; k < 3; ++k) {
        const double v = values[i * stride + k];
        sum[k] += v;
        sq[k] += v * v;
      }
      ++count;
    }
  for (int k = 0; k < 3 && count > 0; ++k) {
    mean[k] = float(sum[k] / double(count));
    inv_std[k] =
        float(1.0 / std::max(1e-3, std::sqrt(std::max(0.0, sq[k] / double(count) - double(mean[k]) * mean[k]))));
  }
  return count;
}

}  // namespace

int64_t ImageData::use_grasp_goals(const std::string& position_key, int gripper_dim,
                                   const std::vector<int64_t>& episodes, const std::string& objects_key) {
  int64_t pd = 0;
  auto pos = read_floats(store_, position_key, &pd);
  OMLA_CHECK(pd >= 3, position_key,
             "the grasp goals need a position column of at least 3 values per step, it has " << pd);
  int64_t width = 0;
  const auto states = objects_key.empty() ? std::vector<float>() : read_floats(store_, objects_key, &width);
  OMLA_CHECK(objects_key.empty() || (width >= 4 && width % 4 == 0), objects_key,
             "object states need 4 values per object and step (x, y, z, in the scene), the column has " << width);
  goal_object_.assign(objects_key.empty() ? 0 : size_t(store_.num_steps()), -1);
  // the object in the scene nearest the grasp point at the grasp (objects lie still until then)
  auto grasped_object = [&](int64_t step) {
    int64_t best = -1;
    double best_d = 0;
    for (int64_t o = 0; o < width / 4; ++o) {
      const float* st = states.data() + (step * (width / 4) + o) * 4;
      if (st[3] <= 0.5f) continue;
      const double d = std::hypot(st[0] - pos[size_t(step * pd)], st[1] - pos[size_t(step * pd + 1)]);
      if (best < 0 || d < best_d) best = o, best_d = d;
    }
    return best;
  };
  OMLA_CHECK(gripper_dim >= 0 && gripper_dim < action_dim_ / chunk_, "action",
             "no gripper dimension " << gripper_dim << " in the actions");
  const int64_t N = store_.num_steps();
  goals_.assign(size_t(N * 3), 0.f);
  goal_valid_.assign(size_t(N), 0);
  for (int64_t e = 0; e < store_.num_episodes(); ++e) {
    const int64_t s0 = store_.episode_start(e), len = store_.episode_length(e);
    int64_t grasp = -1;
    for (int64_t t = 0; t < len && grasp < 0; ++t)
      if (actions_[size_t((s0 + t) * action_dim_ + gripper_dim)] > 0) grasp = t;
    if (grasp < 0) continue;  // never closes: nothing to point at
    const int64_t object = goal_object_.empty() ? -1 : grasped_object(s0 + grasp);
    for (int64_t t = 0; t <= grasp; ++t) {
      std::copy_n(pos.data() + (s0 + grasp) * pd, 3, goals_.data() + (s0 + t) * 3);
      goal_valid_[size_t(s0 + t)] = 1;
      if (!goal_object_.empty()) goal_object_[size_t(s0 + t)] = object;
    }
  }
  // standardised over the training episodes' labelled frames
  float mean[3], inv_std[3];
  const int64_t count = measure_axes(store_, episodes, 1, goals_.data(), 3, goal_valid_.data(), mean, inv_std);
  OMLA_CHECK(count > 0, "--goal-loss", "no training frame comes before a grasp (action[" << gripper_dim << "] > 0)");
  for (int64_t r = 0; r < N; ++r)
    for (int k = 0; k < 3; ++k) goals_[size_t(r * 3 + k)] = (goals_[size_t(r * 3 + k)] - mean[k]) * inv_std[k];
  return count;
}

int64_t ImageData::use_object_positions(const std::string& objects_key, const std::vector<int64_t>& episodes) {
  int64_t width = 0;
  auto states = read_floats(store_, objects_key, &width);
  OMLA_CHECK(width >= 4 && width % 4 == 0, objects_key,
             "object states need 4 values per object and step (x, y, z, in the scene), the column has " << width);
  const int64_t N = store_.num_steps(), O = width / 4;
  objects_valid_.assign(size_t(N * O), 0);  // entry i = step * O + object
  for (int64_t i = 0; i < N * O; ++i) objects_valid_[size_t(i)] = states[size_t(i * 4 + 3)] > 0.5f;
  // one mean and scale per axis over every object: the objects keep their places relative to each other
  float mean[3], inv_std[3];
  const int64_t count = measure_axes(store_, episodes, O, states.data(), 4, objects_valid_.data(), mean, inv_std);
  OMLA_CHECK(count > 0, objects_key, "no object is in the scene of any training frame");
  objects_.assign(size_t(N * O * 3), 0.f);
  for (int64_t i = 0; i < N * O; ++i)
    if (objects_valid_[size_t(i)])
      for (int k = 0; k < 3; ++k) objects_[size_t(i * 3 + k)] = (states[size_t(i * 4 + k)] - mean[k]) * inv_std[k];
  object_count_ = O;
  return O;
}

ImageBatch ImageData::batch(const formats::Window* w, int64_t n) const {
  const int64_t C = all_.spec().length, S = image_size_;
  ImageBatch b;
  b.windows = n;
  b.steps = C;
  // distinct rows, sorted, and the map window step -> distinct frame
  std::vector<int64_t> rows(size_t(n * C));
  for (int64_t i = 0; i < n; ++i)
    for (int64_t t = 0; t < C; ++t) rows[size_t(i * C + t)] = all_.row(w[i], int(t));
  std::vector<int64_t> uniq = rows;
  std::sort(uniq.begin(), uniq.end());
  uniq.erase(std::unique(uniq.begin(), uniq.end()), uniq.end());
  const int64_t N = int64_t(uniq.size());
  b.frame_index = torch::empty({n * C}, torch::kInt64);
  auto* fi = b.frame_index.data_ptr<int64_t>();
  for (size_t k = 0; k < rows.size(); ++k) fi[k] = std::lower_bound(uniq.begin(), uniq.end(), rows[k]) - uniq.begin();
  // images: consecutive runs of distinct rows are read at once
  for (auto& cam : cameras_) {
    auto img = torch::empty({N, S, S, 3}, torch::kUInt8);
    auto* dst = img.data_ptr<uint8_t>();
    const size_t row_bytes = size_t(S * S * 3);
    for (int64_t k = 0; k < N;) {
      int64_t e = k + 1;
      while (e < N && uniq[size_t(e)] == uniq[size_t(e - 1)] + 1) ++e;
      store_.array(cam).read_rows(uniq[size_t(k)], e - k, dst + size_t(k) * row_bytes);
      k = e;
    }
    b.images.push_back(img);
  }
  b.proprio = torch::empty({N, proprio_dim_}, torch::kFloat32);
  auto frame_task_idx = torch::empty({N}, torch::kInt64);
  std::map<int64_t, int64_t> row_task;  // rows -> task via the episode of the window that has it
  for (int64_t i = 0; i < n; ++i)
    for (int64_t t = 0; t < C; ++t) row_task[rows[size_t(i * C + t)]] = store_.episode_task(w[i].episode);
  for (int64_t k = 0; k < N; ++k) {
    std::copy_n(proprio_.data() + uniq[size_t(k)] * proprio_dim_, proprio_dim_,
                b.proprio.data_ptr<float>() + k * proprio_dim_);
    frame_task_idx[k] = row_task[uniq[size_t(k)]];
  }
  b.frame_task = task_embeddings_.index_select(0, frame_task_idx);
  if (!goals_.empty()) {
    b.goal = torch::empty({N, 3}, torch::kFloat32);
    b.goal_valid = torch::empty({N}, torch::kBool);
    for (int64_t k = 0; k < N; ++k) {
      std::copy_n(goals_.data() + uniq[size_t(k)] * 3, 3, b.goal.data_ptr<float>() + k * 3);
      b.goal_valid.data_ptr<bool>()[k] = goal_valid_[size_t(uniq[size_t(k)])] != 0;
    }
  }
  if (!goal_object_.empty()) {
    b.goal_object = torch::empty({N}, torch::kInt64);
    for (int64_t k = 0; k < N; ++k) b.goal_object.data_ptr<int64_t>()[k] = goal_object_[size_t(uniq[size_t(k)])];
  }
  if (!objects_.empty()) {
    const int64_t O = object_count_;
    b.objects = torch::empty({N, O, 3}, torch::kFloat32);
    b.objects_valid = torch::empty({N, O}, torch::kBool);
    for (int64_t k = 0; k < N; ++k) {
      std::copy_n(objects_.data() + uniq[size_t(k)] * O * 3, O * 3, b.objects.data_ptr<float>() + k * O * 3);
      for (int64_t o = 0; o < O; ++o)
        b.objects_valid.data_ptr<bool>()[k * O + o] = objects_valid_[size_t(uniq[size_t(k)] * O + o)] != 0;
    }
  }
  b.actions = torch::empty({n, C, action_dim_}, torch::kFloat32);
  formats::MemoryRows act_rows(actions_.data(), size_t(action_dim_) * 4, store_.num_steps());
  all_.gather(w, n, act_rows, static_cast<uint8_t*>(b.actions.data_ptr()));
  auto pad = torch::empty({n, C}, torch::kUInt8);
  all_.pad_mask(w, n, pad.data_ptr<uint8_t>());
  b.pad = pad.to(torch::kBool);
  auto task_idx = torch::empty({n}, torch::kInt64);
  for (int64_t i = 0; i < n; ++i) task_idx[i] = store_.episode_task(w[i].episode);
  b.task = task_embeddings_.index_select(0, task_idx);
  return b;
}

features::FeatureCache encode_episodes(model::Policy& policy, const formats::EpisodeStore& store,
                                       const ImageData& frames, const std::vector<int64_t>& episodes, int64_t batch) {
  OMLA_CHECK(frames.windows().spec().length == 1, "frames", "encode_episodes reads single frames (history 1)");
  OMLA_CHECK(batch > 0, "batch", "batch must be positive");
  const auto& cfg = policy.config();
  features::FeatureCache cache;
  cache.encoder_id = "in-memory";
  cache.group = store.path() + " (in memory)";
  cache.frame_tokens = cfg.frame_tokens();
  cache.embed = cfg.embed;
  cache.visual_dim = cfg.visual_dim();
  cache.episodes_done = store.num_episodes();
  const int64_t row = cache.frame_tokens * cache.embed;
  cache.tokens.assign(size_t(store.num_steps() * row), 0.f);
  torch::NoGradGuard no_grad;
  const bool was_training = policy.frame()->is_training();
  policy.frame()->eval();
  auto opts = policy.frame()->tensor_options();
  std::vector<formats::Window> w;
  auto flush = [&] {
    if (w.empty()) return;
    auto b = frames.batch(w.data(), int64_t(w.size()));
    std::vector<torch::Tensor> cams;
    for (size_t c = 0; c < b.images.size(); ++c)
      cams.push_back(model::prepare_images(b.images[c], cfg.image_size, opts, "camera " + std::to_string(c)));
    auto tok = policy.encode_frames(cams, b.proprio.to(opts), b.frame_task.to(opts))
                   .tokens.to(torch::kCPU, torch::kFloat32)
                   .contiguous();
    // distinct frames come sorted by row: window k's frame is frame_index[k]
    const int64_t* fi = b.frame_index.data_ptr<int64_t>();
    for (size_t k = 0; k < w.size(); ++k)
      std::copy_n(tok.data_ptr<float>() + fi[k] * row, row,
                  cache.tokens.data() + (store.episode_start(w[k].episode) + w[k].start) * row);
    w.clear();
  };
  for (auto e : episodes)
    for (int64_t t = 0; t < store.episode_length(e); ++t) {
      w.push_back({e, t});
      if (int64_t(w.size()) == batch) flush();
    }
  flush();
  policy.frame()->train(was_training);
  return cache;
}

model::GmmParams forward_images(model::Policy& policy, const ImageBatch& b, const model::AugmentOptions* augment,
                                Rng& rng, model::FrameFeatures* frames, const model::Adapter* adapter) {
  const auto& cfg = policy.config();
  auto opts = policy.frame()->tensor_options();
  std::vector<torch::Tensor> cams;
  for (size_t c = 0; c < b.images.size(); ++c) {
    auto x = model::prepare_images(b.images[c], cfg.image_size, opts, "camera " + std::to_string(c));
    if (augment) x = model::augment_images(x, *augment, rng);
    cams.push_back(x);
  }
  auto f = adapter ? policy.encode_frames(cams, b.proprio.to(opts), b.frame_task.to(opts), *adapter, adapter->params())
                   : policy.encode_frames(cams, b.proprio.to(opts), b.frame_task.to(opts));
  if (frames) *frames = f;
  auto tokens = f.tokens.index_select(0, b.frame_index.to(opts.device()))
                    .view({b.windows, b.steps, cfg.frame_tokens(), cfg.embed});
  if (adapter)
    return policy.forward_tokens(tokens, b.task.to(opts), b.pad.to(opts.device()), *adapter, adapter->params());
  return policy.sequence()->forward(tokens, b.task.to(opts), b.pad.to(opts.device()), nullptr);
}

int64_t enable_grasp_goals(ImageData& data, const formats::EpisodeStore& store, const model::ActionSpec& spec,
                           const std::string& goal_key, const std::vector<int64_t>& episodes,
                           const std::string& objects_key) {
  // the visual features learn where the instructed object lies from where each demo grasped: a dense,
  // noiseless target at every frame of the approach, where the actions say only which way to move
  auto binary = spec.dims(model::ActionSpec::kBinary);
  OMLA_CHECK(!binary.empty(), "--goal-loss",
             "the grasp points need a gripper action (a binary dimension); the actions have none");
  OMLA_CHECK(store.spec().find(goal_key) != nullptr, "--goal-key",
             "the store has no column '" << goal_key << "' for the grasp points (use --goal-loss 0)");
  const bool named = !objects_key.empty() && store.spec().find(objects_key) != nullptr;
  return data.use_grasp_goals(goal_key, int(binary.back()), episodes, named ? objects_key : "");
}

torch::Tensor grasp_point_loss(model::Policy& policy, const ImageBatch& batch, const model::FrameFeatures& frames) {
  if (!batch.goal_valid.defined() || !batch.goal_valid.any().item<bool>()) return {};
  const auto device = frames.visual.device();
  auto valid = batch.goal_valid.to(device);
  // goal_select: the forward picked it from the objects already
  auto goal = frames.goal.defined() ? frames.goal.index({valid})
                                    : policy.frame()->predict_goal(frames.visual.index({valid}),
                                                                   batch.frame_task.to(device).index({valid}));
  auto loss = (goal - batch.goal.to(device).index({valid})).pow(2).mean();
  if (!frames.choice.defined() || !batch.goal_object.defined()) return loss;
  // which object the instruction names, where the demos say: a word's object is learned from its class, not only
  // from a regression through positions the object head may confuse
  auto named = valid & (batch.goal_object.to(device) >= 0);
  if (!named.any().item<bool>()) return loss;
  auto target = batch.goal_object.to(device).index({named}).unsqueeze(1);
  return loss - frames.choice.index({named}).gather(1, target).clamp_min(1e-12).log().mean();
}

torch::Tensor object_position_loss(model::Policy& policy, const ImageBatch& batch, const torch::Tensor& object_input) {
  if (!batch.objects_valid.defined() || !batch.objects_valid.any().item<bool>()) return {};
  const auto device = object_input.device();
  auto valid = batch.objects_valid.to(device);
  auto predicted = policy.frame()->predict_objects(object_input);  // (N, O, 3)
  OMLA_CHECK(
      predicted.size(1) == batch.objects.size(1), "object_head",
      "the policy's object head predicts " << predicted.size(1) << " objects, the store has " << batch.objects.size(1));
  return (predicted.index({valid}) - batch.objects.to(device).index({valid})).pow(2).mean();
}

torch::Tensor image_batch_loss(model::Policy& policy, const ImageBatch& batch, const model::AugmentOptions& augment,
                               Rng& rng, AuxiliaryLosses& aux, const model::Adapter* adapter) {
  model::FrameFeatures frames;  // of the batch's distinct frames
  const bool want_frames = aux.goal_weight > 0 || aux.object_weight > 0;
  auto g = forward_images(policy, batch, &augment, rng, want_frames ? &frames : nullptr, adapter);
  const auto device = policy.frame()->tensor_options().device();
  auto loss = model::bc_loss(g, batch.actions.to(device), batch.pad.to(device));
  aux.goal_mse = aux.object_mse = 0;
  if (auto goal = aux.goal_weight > 0 ? grasp_point_loss(policy, batch, frames) : torch::Tensor(); goal.defined()) {
    aux.goal_mse = goal.item<double>();
    loss = loss + aux.goal_weight * goal;
  }
  if (auto objects = aux.object_weight > 0 ? object_position_loss(policy, batch, frames.object_input) : torch::Tensor();
      objects.defined()) {
    aux.object_mse = objects.item<double>();
    loss = loss + aux.object_weight * objects;
  }
  return loss;
}

}  // namespace omla::train
