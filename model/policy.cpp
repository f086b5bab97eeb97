// The Policy (both parts, active adapter), base checkpoints, devices and parameter reports.
#include "model/policy.h"

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <map>
#include <sstream>

#include "core/check.h"
#include "core/file_io.h"
#include "model/info.h"

namespace omla::model {

namespace {

// Restores the global CPU generator after seeding construction, so building a policy has no side effect.
class SeedScope {
 public:
  explicit SeedScope(uint64_t seed) : gen_(at::detail::getDefaultCPUGenerator()) {
    std::lock_guard<std::mutex> lock(gen_.mutex());
    state_ = gen_.get_state();
    gen_.set_current_seed(seed);
  }
  ~SeedScope() {
    std::lock_guard<std::mutex> lock(gen_.mutex());
    gen_.set_state(state_);
  }

 private:
  at::Generator gen_;
  at::Tensor state_;
};

std::string meta_get(const TensorFile& f, const std::string& key, const std::string& path) {
  auto it = f.metadata.find(key);
  OMLA_CHECK(it != f.metadata.end(), path, "not an OMLA policy checkpoint: no '" << key << "' in its metadata");
  return it->second;
}

}  // namespace

torch::Device parse_device(const std::string& name) {
  std::unique_ptr<torch::Device> d;
  try {
    d = std::make_unique<torch::Device>(name);
  } catch (const c10::Error&) {
    OMLA_FAIL("device", "unknown device '" << name << "'; use cpu, cuda or cuda:N");
  }
  if (d->is_cuda())
    OMLA_CHECK(torch::cuda::is_available(), "device",
               "device " << name << " asked for, but this libtorch has no CUDA or no GPU is visible");
  return *d;
}

Policy::Policy(const PolicyConfig& config, const torch::Device& device, torch::Dtype dtype, uint64_t seed)
    : config_(config) {
  config_.validate();
  {
    SeedScope scope(seed);
    frame_ = PerFrameEncoder(config_);
    sequence_ = SequencePolicy(config_);
  }
  to(device, dtype);
}

torch::Device Policy::device() const { return sequence_->act_token.device(); }
torch::Dtype Policy::dtype() const { return sequence_->act_token.scalar_type(); }

void Policy::to(const torch::Device& device, torch::Dtype dtype) {
  frame_->to(device, dtype);
  sequence_->to(device, dtype);
  if (adapter_) {
    auto a = std::make_shared<Adapter>(adapter_->clone());
    a->to(device, dtype);
    adapter_ = a;
  }
}

void Policy::train(bool on) {
  frame_->train(on);
  sequence_->train(on);
}

FrameFeatures Policy::encode_frames(const std::vector<torch::Tensor>& images, const torch::Tensor& proprio,
                                    const torch::Tensor& task) {
  if (!adapter_ || !adapter_->adapts_frame()) return frame_->forward(images, proprio, task);
  auto view = adapter_->bind_frame(*frame_, nullptr, frame_->is_training());
  return frame_->forward(images, proprio, task, &view);
}

FrameFeatures Policy::encode_frames(const std::vector<torch::Tensor>& images, const torch::Tensor& proprio,
                                    const torch::Tensor& task, const Adapter& adapter,
                                    const std::vector<torch::Tensor>& params) {
  if (!adapter.adapts_frame()) return frame_->forward(images, proprio, task);
  auto view = adapter.bind_frame(*frame_, &params, frame_->is_training());
  return frame_->forward(images, proprio, task, &view);
}

GmmParams Policy::forward_tokens(const torch::Tensor& tokens, const torch::Tensor& task, const torch::Tensor& pad) {
  if (!adapter_) return sequence_->forward(tokens, task, pad, nullptr);
  auto view = adapter_->bind(*sequence_, nullptr, sequence_->is_training());
  return sequence_->forward(tokens, task, pad, &view);
}

GmmParams Policy::forward_tokens(const torch::Tensor& tokens, const torch::Tensor& task, const torch::Tensor& pad,
                                 const Adapter& adapter, const std::vector<torch::Tensor>& params) {
  auto view = adapter.bind(*sequence_, &params, sequence_->is_training());
  return sequence_->forward(tokens, task, pad, &view);
}

GmmParams Policy::forward(const std::vector<torch::Tensor>& images, const torch::Tensor& proprio,
                          const torch::Tensor& task, const torch::Tensor& pad) {
  OMLA_CHECK(proprio.defined() && proprio.dim() == 3 && proprio.size(2) == config_.proprio_dim, "proprio",
             "proprio must be (B, C, " << config_.proprio_dim << "), got " << shape_str(proprio));
  const int64_t b = proprio.size(0), c = proprio.size(1);
  std::vector<torch::Tensor> flat;
  for (size_t i = 0; i < images.size(); ++i) {
    const auto& im = images[i];
    OMLA_CHECK(
        im.defined() && im.dim() == 5 && im.size(0) == b && im.size(1) == c, "images",
        "camera " << i << " images must be (B=" << b << ", C=" << c << ", ...) like proprio, got " << shape_str(im));
    flat.push_back(im.flatten(0, 1));
  }
  torch::Tensor task_f = task;
  if (task.defined() && task.dim() == 2) {
    OMLA_CHECK(task.size(0) == b, "task", "task embedding must be (B=" << b << ", E) or (E), got " << shape_str(task));
    task_f = task.repeat_interleave(c, 0);
  }
  auto f = encode_frames(flat, proprio.flatten(0, 1), task_f);
  auto tokens = f.tokens.view({b, c, config_.frame_tokens(), config_.embed});
  return forward_tokens(tokens, task, pad);
}

torch::Tensor Policy::loss(const std::vector<torch::Tensor>& images, const torch::Tensor& proprio,
                           const torch::Tensor& task, const torch::Tensor& actions, const torch::Tensor& pad) {
  return bc_loss(forward(images, proprio, task, pad), actions, pad);
}

Adapter Policy::new_adapter(const LoraOptions& options, uint64_t seed) const {
  return Adapter::create(*sequence_, options, checksum(), seed, frame_.get());
}

Adapter Policy::load_adapter(const std::string& path) const {
  auto a = Adapter::load(path, checksum(), device());
  a.to(device(), dtype());
  a.bind(*sequence_);  // throws if its slots or shapes do not fit
  a.bind_frame(*frame_);
  return a;
}

void Policy::save_adapter(const Adapter& adapter, const std::string& path) const {
  OMLA_CHECK(adapter.base_checksum() == checksum(), path,
             "adapter was made for base " << adapter.base_checksum().substr(0, 12) << ", not this base "
                                          << checksum().substr(0, 12));
  adapter.save(path, config_.to_json());
}

void Policy::set_adapter(std::shared_ptr<const Adapter> adapter) {
  if (adapter) {  // shape check now rather than at the first forward
    adapter->bind(*sequence_);
    adapter->bind_frame(*frame_);
  }
  adapter_ = std::move(adapter);
}

Policy Policy::merged(const Adapter& adapter) const {
  Policy p;
  p.config_ = config_;
  p.frame_ = adapter.adapts_frame() ? merge_frame_adapter(*frame_, adapter) : frame_;
  p.sequence_ = merge_adapter(*sequence_, adapter);
  return p;
}

Policy Policy::clone() const {
  Policy p;
  p.config_ = config_;
  p.frame_ = PerFrameEncoder(std::dynamic_pointer_cast<PerFrameEncoderImpl>(frame_->clone()));
  p.sequence_ = SequencePolicy(std::dynamic_pointer_cast<SequencePolicyImpl>(sequence_->clone()));
  return p;
}

void Policy::set_action_spec(const ActionSpec& spec) {
  spec.validate(config_.action_dim);
  torch::NoGradGuard no_grad;
  auto& head = *sequence_->head;
  // the head predicts a chunk of actions, each with the same spec
  const ActionSpec chunk = spec.tiled(config_.chunk);
  std::vector<float> kind(chunk.kind.begin(), chunk.kind.end());
  head.action_kind.copy_(torch::tensor(kind).to(head.action_kind.device(), head.action_kind.dtype()));
  head.action_low.copy_(torch::tensor(chunk.low).to(head.action_low.device(), head.action_low.dtype()));
  head.action_high.copy_(torch::tensor(chunk.high).to(head.action_high.device(), head.action_high.dtype()));
  checksum_cache_.clear();
}

void Policy::set_proprio_stats(const std::vector<float>& mean, const std::vector<float>& std) {
  const size_t P = size_t(config_.proprio_dim);
  OMLA_CHECK(mean.size() == P && std.size() == P, "proprio", "proprio statistics need " << P << " values each");
  std::vector<float> floored(std);
  for (size_t k = 0; k < P; ++k) {
    OMLA_CHECK(std::isfinite(mean[k]) && std::isfinite(std[k]) && std[k] >= 0, "proprio",
               "proprio statistics of dimension " << k << " are not finite");
    floored[k] = std::max(floored[k], 1e-3f);
  }
  torch::NoGradGuard no_grad;
  auto& f = *frame_;
  f.proprio_mean.copy_(torch::tensor(mean).to(f.proprio_mean.device(), f.proprio_mean.dtype()));
  f.proprio_std.copy_(torch::tensor(floored).to(f.proprio_std.device(), f.proprio_std.dtype()));
  checksum_cache_.clear();
}

void Policy::set_task_stats(const torch::Tensor& embeddings) {
  OMLA_CHECK(embeddings.defined() && embeddings.dim() == 2 && embeddings.size(1) == config_.text_dim, "task",
             "task statistics need (T, " << config_.text_dim << ") embeddings, got " << shape_str(embeddings));
  auto e = embeddings.to(torch::kCPU, torch::kFloat64);
  OMLA_CHECK(torch::isfinite(e).all().item<bool>(), "task", "a task embedding is not finite");
  auto mean = torch::zeros({config_.text_dim}, torch::kFloat64);
  auto scale = torch::ones({1}, torch::kFloat64);
  if (e.size(0) >= 2) {
    auto centred = e - e.mean(0, true);
    double rms = centred.pow(2).mean().sqrt().item<double>();
    // identical embeddings carry no task information to scale up: keep them as they are
    if (rms > 1e-6) {
      mean = e.mean(0);
      scale.fill_(rms);
    }
  }
  torch::NoGradGuard no_grad;
  for (auto* m : {&frame_->task_mean, &sequence_->task_mean}) m->copy_(mean.to(m->device(), m->scalar_type()));
  for (auto* s : {&frame_->task_scale, &sequence_->task_scale}) s->copy_(scale.to(s->device(), s->scalar_type()));
  checksum_cache_.clear();
}

ActionSpec Policy::action_spec() const {
  auto& head = *sequence_->head;
  auto read = [](const torch::Tensor& t) {
    auto c = t.to(torch::kCPU, torch::kFloat32).contiguous();
    return std::vector<float>(c.data_ptr<float>(), c.data_ptr<float>() + c.numel());
  };
  ActionSpec s;
  for (float k : read(head.action_kind)) s.kind.push_back(int(std::lround(k)));
  s.low = read(head.action_low);
  s.high = read(head.action_high);
  // the first action of the chunk (every one has the same spec)
  const size_t A = size_t(config_.action_dim);
  s.kind.resize(A);
  s.low.resize(A);
  s.high.resize(A);
  return s;
}

NamedTensors Policy::state() const {
  auto s = module_state(*frame_, "frame.");
  for (auto& t : module_state(*sequence_, "sequence.")) s.push_back(std::move(t));
  return s;
}

std::string Policy::checksum() const {
  // floating tensors are hashed as float32, so a double copy of a base has the base's checksum
  auto s = state();
  for (auto& nt : s)
    if (nt.second.is_floating_point()) nt.second = nt.second.to(torch::kFloat32);
  return tensors_checksum(s);
}

void Policy::save(const std::string& path) const {
  std::map<std::string, std::string> meta = {
      {"format", "omla-policy"}, {"version", "1"}, {"config", config_.to_json().dump()}, {"base_sha256", checksum()}};
  write_tensor_file(path, state(), meta);
}

Policy Policy::load(const std::string& path, const torch::Device& device, torch::Dtype dtype) {
  auto f = read_tensor_file(path);  // verifies content_sha256
  OMLA_CHECK(meta_get(f, "format", path) == "omla-policy", path,
             "not a policy checkpoint (format '" << meta_get(f, "format", path) << "')");
  OMLA_CHECK(meta_get(f, "version", path) == "1", path,
             "policy checkpoint version " << meta_get(f, "version", path) << " is not supported (want 1)");
  PolicyConfig c;
  try {
    c = PolicyConfig::from_json(nlohmann::json::parse(meta_get(f, "config", path)));
  } catch (const nlohmann::json::exception& e) {
    OMLA_FAIL(path, "bad config in checkpoint (" << e.what() << ")");
  } catch (const Error& e) {
    OMLA_FAIL(path, "bad config in checkpoint: " << e.message());
  }
  Policy p(c, torch::kCPU, torch::kFloat32, 0);
  load_into_module(*p.frame_, f.tensors, "frame.", path);
  load_into_module(*p.sequence_, f.tensors, "sequence.", path);
  auto want = meta_get(f, "base_sha256", path);
  OMLA_CHECK(p.checksum() == want, path, "checkpoint weights do not match its recorded base checksum");
  p.to(device, dtype);
  return p;
}

// ---- info.h -------------------------------------------------------------------------------------

namespace {

std::string part_of(const std::string& name) {
  auto starts = [&](const char* p) { return name.rfind(p, 0) == 0; };
  if (starts("frame.vilt.patches.")) return "A0 patch encoders (all cameras)";
  if (starts("frame.vilt.")) return "A0 spatial transformer (+ tokens, positions, text proj, out)";
  if (starts("frame.resnets.") && name.find(".film.") != std::string::npos) return "A1 FiLM layers (all cameras)";
  if (starts("frame.resnets.")) return "A1 ResNet encoders (all cameras, + keypoints, out)";
  if (starts("frame.proprio.")) return "proprio MLP";
  if (starts("sequence.task_proj.") || name == "sequence.act_token") return "task projection + [ACT] token";
  if (starts("sequence.layers.") || starts("sequence.ln.")) return "temporal transformer (+ final LN)";
  if (starts("sequence.head.")) return "GMM head";
  return "other";
}

}  // namespace

ParameterCounts count_policy_parameters(const PolicyConfig& config, const LoraOptions& lora) {
  Policy p(config);
  ParameterCounts c;
  std::map<std::string, size_t> index;
  auto add = [&](const std::string& prefix, const torch::nn::Module& m) {
    for (const auto& kv : m.named_parameters(true)) {
      auto part = part_of(prefix + kv.key());
      if (!index.count(part)) {
        index[part] = c.parts.size();
        c.parts.emplace_back(part, 0);
      }
      c.parts[index[part]].second += kv.value().numel();
      c.total += kv.value().numel();
    }
  };
  add("frame.", *p.frame());
  add("sequence.", *p.sequence());
  auto a = Adapter::create(*p.sequence(), lora, "", 0);
  c.adapter = a.num_parameters();
  for (size_t i = 0; i < a.slot_names().size(); ++i)
    c.adapter_slots.emplace_back(a.slot_names()[i], a.params()[2 * i].numel() + a.params()[2 * i + 1].numel());
  return c;
}

std::string parameter_report(const PolicyConfig& config, const LoraOptions& lora) {
  auto c = count_policy_parameters(config, lora);
  std::ostringstream o;
  auto m = [](int64_t n) {
    std::ostringstream s;
    s << std::fixed << std::setprecision(3) << n / 1e6 << "M";
    return s.str();
  };
  o << "policy: preset " << config.preset << ", encoder " << encoder_name(config.encoder) << ", image "
    << config.image_size << "x" << config.image_size << " x " << config.cameras << " cameras, D " << config.embed
    << ", C " << config.history << ", frame tokens " << config.frame_tokens() << ", f_ve " << config.visual_dim()
    << "\n\n";
  o << "| part | parameters | share |\n|---|---:|---:|\n";
  for (const auto& [name, n] : c.parts)
    o << "| " << name << " | " << n << " (" << m(n) << ") | " << std::fixed << std::setprecision(1)
      << 100.0 * n / c.total << "% |\n";
  o << "| **total** | " << c.total << " (" << m(c.total) << ") | 100% |\n\n";
  std::map<std::string, int64_t> per_kind;
  std::vector<std::string> kinds;
  for (const auto& [slot, n] : c.adapter_slots) {
    auto kind = slot.rfind("head.", 0) == 0 ? slot : slot.substr(slot.rfind('.') + 1);
    if (!per_kind.count(kind)) kinds.push_back(kind);
    per_kind[kind] += n;
  }
  o << "adapter: rank " << lora.rank() << ", alpha " << lora.alpha() << ", targets";
  for (const auto& t : lora.targets()) o << " " << t;
  o << "\n\n| adapted linears | slots | parameters |\n|---|---:|---:|\n";
  for (const auto& k : kinds) {
    int slots = 0;
    for (const auto& [slot, n] : c.adapter_slots)
      if ((slot.rfind("head.", 0) == 0 ? slot : slot.substr(slot.rfind('.') + 1)) == k) ++slots;
    o << "| " << k << " | " << slots << " | " << per_kind[k] << " |\n";
  }
  o << "| **adapter total** | " << c.adapter_slots.size() << " | " << c.adapter << " (" << m(c.adapter) << ", "
    << std::setprecision(2) << 100.0 * c.adapter / c.total << "% of the policy) |\n";
  if (config.preset == "paper")
    o << "\npaper: policy 16.5M parameters, one rank-32 adapter 0.23M (BERT not counted; see docs/model.md)\n";
  return o.str();
}

std::string write_random_checkpoint(const PolicyConfig& config, uint64_t seed, const std::string& path) {
  Policy p(config, torch::kCPU, torch::kFloat32, seed);
  p.save(path);
  return p.checksum();
}

std::string describe_checkpoint(const std::string& path) {
  auto p = Policy::load(path);
  std::ostringstream o;
  o << path << ": preset " << p.config().preset << ", encoder " << encoder_name(p.config().encoder) << ", "
    << count_parameters(*p.frame()) + count_parameters(*p.sequence()) << " parameters, checksum " << p.checksum();
  return o.str();
}

}  // namespace omla::model
