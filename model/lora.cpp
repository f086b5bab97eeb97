// LoRA adapters: creation, binding, files and merging.
#include "model/lora.h"

#include <cmath>
#include <functional>

#include "core/check.h"
#include "model/checkpoint.h"

namespace omla::model {

namespace {

bool matches(const LoraSlot& s, const std::vector<std::string>& targets) {
  for (const auto& t : targets)
    if (t == s.kind || t == s.name) return true;
  return false;
}

bool is_frame_slot(const std::string& name) { return name.rfind("frame.", 0) == 0; }

// The slots of one part that `o` targets.
std::vector<int> part_slots(const std::vector<LoraSlot>& slots, const LoraOptions& o) {
  std::vector<int> out;
  for (size_t i = 0; i < slots.size(); ++i)
    if (matches(slots[i], o.targets())) out.push_back(static_cast<int>(i));
  return out;
}

// every target names a slot of the sequence part or (when given) of the per-frame part
void check_targets(const SequencePolicyImpl& seq, const PerFrameEncoderImpl* frame, const LoraOptions& o) {
  for (const auto& t : o.targets()) {
    bool any = false;
    for (const auto& s : seq.slots()) any = any || matches(s, {t});
    for (size_t i = 0; frame && i < frame->slots().size(); ++i) any = any || matches(frame->slots()[i], {t});
    OMLA_CHECK(any, "targets",
               "LoRA target '" << t << "' names no linear of the " << (frame ? "policy" : "sequence part")
                               << "; use q, k, v, out, ff1, ff2, head, a slot name like temporal.0.q / "
                                  "head.trunk.0, or (adapting the per-frame part) film, visual_out");
  }
}

// Binds `names` (those of one part) to `slots`: the shared half of bind and bind_frame.
LoraView bind_slots(const std::vector<LoraSlot>& slots, const std::function<int(const std::string&)>& index_of,
                    const std::vector<std::string>& names, bool frame_part, const std::vector<torch::Tensor>* p,
                    const LoraOptions& options, bool training) {
  LoraView v;
  v.slot_to_param.assign(slots.size(), -1);
  v.params = p;
  v.scaling = options.scaling();
  v.dropout = options.dropout();
  v.training = training;
  for (size_t i = 0; i < names.size(); ++i) {
    if (is_frame_slot(names[i]) != frame_part) continue;
    int s = index_of(names[i]);
    OMLA_CHECK(s >= 0, "adapter", "adapter slot " << names[i] << " is not in this model");
    const auto& slot = slots[size_t(s)];
    const auto& A = (*p)[2 * i];
    const auto& B = (*p)[2 * i + 1];
    // (r, in) and (out, r), or G stacked adapters (G, r, in) and (G, out, r) (modules.h LoraView)
    const bool stacked = A.dim() == 3 && B.dim() == 3 && A.size(0) == B.size(0);
    OMLA_CHECK((stacked || (A.dim() == 2 && B.dim() == 2)) && A.size(-1) == slot.in && B.size(-2) == slot.out &&
                   A.size(-2) == B.size(-1),
               "adapter",
               "adapter tensors of " << names[i] << " are A " << shape_str(A) << ", B " << shape_str(B)
                                     << "; the slot is " << slot.in << " -> " << slot.out);
    v.slot_to_param[size_t(s)] = static_cast<int>(2 * i);
  }
  return v;
}

}  // namespace

Adapter Adapter::create(const SequencePolicyImpl& seq, const LoraOptions& options, const std::string& base_checksum,
                        uint64_t seed, const PerFrameEncoderImpl* frame) {
  options.validate();
  check_targets(seq, frame, options);
  Adapter a;
  a.options_ = options;
  a.base_checksum_ = base_checksum;
  auto cpu = torch::Generator(at::detail::createCPUGenerator(seed));
  const auto opts = seq.tensor_options();
  std::vector<LoraSlot> slots;
  for (int s : part_slots(seq.slots(), options)) slots.push_back(seq.slots()[size_t(s)]);
  if (frame)
    for (int s : part_slots(frame->slots(), options)) slots.push_back(frame->slots()[size_t(s)]);
  for (const auto& slot : slots) {
    a.slots_.push_back(slot.name);
    // kaiming_uniform(a = sqrt 5) on (r, in): bound = sqrt(6 / ((1 + a^2) fan_in)) = 1 / sqrt(in)
    const double bound = 1.0 / std::sqrt(static_cast<double>(slot.in));
    auto A = torch::rand({options.rank(), slot.in}, cpu, torch::kFloat64).mul_(2 * bound).sub_(bound);
    a.params_.push_back(A.to(opts).set_requires_grad(true));
    a.params_.push_back(torch::zeros({slot.out, options.rank()}, opts).set_requires_grad(true));
  }
  return a;
}

std::vector<std::string> Adapter::tensor_names() const {
  std::vector<std::string> n;
  for (const auto& s : slots_) {
    n.push_back(s + ".lora_A");
    n.push_back(s + ".lora_B");
  }
  return n;
}

int64_t Adapter::num_parameters() const {
  int64_t n = 0;
  for (const auto& p : params_) n += p.numel();
  return n;
}

bool Adapter::adapts_frame() const {
  for (const auto& s : slots_)
    if (is_frame_slot(s)) return true;
  return false;
}

std::vector<size_t> Adapter::sequence_param_indices() const {
  std::vector<size_t> idx;
  for (size_t i = 0; i < slots_.size(); ++i)
    if (!is_frame_slot(slots_[i])) idx.insert(idx.end(), {2 * i, 2 * i + 1});
  return idx;
}

Adapter Adapter::sequence_part() const {
  Adapter a = *this;
  a.slots_.clear();
  a.params_.clear();
  const auto idx = sequence_param_indices();
  for (size_t k = 0; k < idx.size(); k += 2) {
    a.slots_.push_back(slots_[idx[k] / 2]);
    a.params_.insert(a.params_.end(), {params_[idx[k]], params_[idx[k + 1]]});
  }
  return a;
}

int64_t adapter_size(const SequencePolicyImpl& seq, const LoraOptions& options, const PerFrameEncoderImpl* frame) {
  options.validate();
  check_targets(seq, frame, options);
  int64_t n = 0;
  for (int s : part_slots(seq.slots(), options))
    n += options.rank() * (seq.slots()[size_t(s)].in + seq.slots()[size_t(s)].out);
  if (frame)
    for (int s : part_slots(frame->slots(), options))
      n += options.rank() * (frame->slots()[size_t(s)].in + frame->slots()[size_t(s)].out);
  return n;
}

LoraView Adapter::bind(const SequencePolicyImpl& seq, const std::vector<torch::Tensor>* params, bool training) const {
  const auto* p = params ? params : &params_;
  OMLA_CHECK(p->size() == 2 * slots_.size(), "adapter params",
             "expected " << 2 * slots_.size() << " adapter tensors (A, B per slot), got " << p->size());
  return bind_slots(
      seq.slots(), [&](const std::string& n) { return seq.slot_index(n); }, slots_, false, p, options_, training);
}

LoraView Adapter::bind_frame(const PerFrameEncoderImpl& frame, const std::vector<torch::Tensor>* params,
                             bool training) const {
  const auto* p = params ? params : &params_;
  OMLA_CHECK(p->size() == 2 * slots_.size(), "adapter params",
             "expected " << 2 * slots_.size() << " adapter tensors (A, B per slot), got " << p->size());
  return bind_slots(
      frame.slots(), [&](const std::string& n) { return frame.slot_index(n); }, slots_, true, p, options_, training);
}

void Adapter::save(const std::string& path, const nlohmann::json& policy_config, const std::string& note_in) const {
  NamedTensors t;
  auto names = tensor_names();
  for (size_t i = 0; i < params_.size(); ++i) t.emplace_back(names[i], params_[i]);
  std::map<std::string, std::string> meta = {{"format", "omla-adapter"},
                                             {"version", "1"},
                                             {"base_sha256", base_checksum_},
                                             {"lora", options_.to_json().dump()},
                                             {"slots", nlohmann::json(slots_).dump()},
                                             {"policy_config", policy_config.dump()},
                                             {"note", note_in.empty() ? note : note_in}};
  write_tensor_file(path, t, meta);
}

Adapter Adapter::load(const std::string& path, const std::string& expected_base, const torch::Device& device) {
  auto f = read_tensor_file(path);
  auto get = [&](const char* k) {
    auto it = f.metadata.find(k);
    OMLA_CHECK(it != f.metadata.end(), path, "not an OMLA adapter file: no '" << k << "' in its metadata");
    return it->second;
  };
  OMLA_CHECK(get("format") == "omla-adapter", path, "not an adapter file (format '" << get("format") << "')");
  OMLA_CHECK(get("version") == "1", path, "adapter file version " << get("version") << " is not supported (want 1)");
  Adapter a;
  a.base_checksum_ = get("base_sha256");
  if (!expected_base.empty())
    OMLA_CHECK(a.base_checksum_ == expected_base, path,
               "adapter was made for base model " << a.base_checksum_.substr(0, 12) << ", but this base is "
                                                  << expected_base.substr(0, 12)
                                                  << "; load it onto the base checkpoint it was trained with");
  try {
    a.options_ = LoraOptions::from_json(nlohmann::json::parse(get("lora")));
    a.slots_ = nlohmann::json::parse(get("slots")).get<std::vector<std::string>>();
  } catch (const nlohmann::json::exception& e) {
    OMLA_FAIL(path, "bad adapter metadata (" << e.what() << ")");
  }
  a.note = f.metadata.count("note") ? f.metadata["note"] : "";
  auto names = a.tensor_names();
  OMLA_CHECK(f.tensors.size() == names.size(), path,
             "adapter file has " << f.tensors.size() << " tensors, its slots need " << names.size());
  std::map<std::string, torch::Tensor> byname(f.tensors.begin(), f.tensors.end());
  for (const auto& n : names) {
    auto it = byname.find(n);
    OMLA_CHECK(it != byname.end(), path, "adapter file lacks tensor " << n);
    a.params_.push_back(it->second.to(device).set_requires_grad(true));
  }
  return a;
}

Adapter Adapter::clone() const {
  Adapter a = *this;
  for (auto& p : a.params_) {
    bool rg = p.requires_grad();
    p = p.detach().clone().set_requires_grad(rg);
  }
  return a;
}

void Adapter::to(const torch::Device& device, torch::Dtype dtype) {
  for (auto& p : params_) {
    bool rg = p.requires_grad();
    p = p.detach().to(device, dtype).set_requires_grad(rg);
  }
}

void Adapter::set_requires_grad(bool on) {
  for (auto& p : params_) p.requires_grad_(on);
}

namespace {
// W += (alpha / r) B A for every slot `view` binds; slot_linear(s) is the copy's linear of slot s
template <class Part>
void add_bound_slots(Part& part, const LoraView& view, const Adapter& adapter) {
  torch::NoGradGuard ng;
  for (size_t s = 0; s < view.slot_to_param.size(); ++s) {
    const int i = view.slot_to_param[s];
    if (i < 0) continue;
    auto lin = part.slot_linear(static_cast<int>(s));
    const auto& A = adapter.params()[size_t(i)];
    const auto& B = adapter.params()[size_t(i) + 1];
    lin->weight.add_(torch::matmul(B, A).to(lin->weight.options()) * view.scaling);
  }
}
}  // namespace

SequencePolicy merge_adapter(const SequencePolicyImpl& seq, const Adapter& adapter) {
  auto merged = std::dynamic_pointer_cast<SequencePolicyImpl>(seq.clone());
  OMLA_CHECK(merged, "adapter", "could not copy the sequence part");
  add_bound_slots(*merged, adapter.bind(*merged), adapter);
  return SequencePolicy(merged);
}

PerFrameEncoder merge_frame_adapter(const PerFrameEncoderImpl& frame, const Adapter& adapter) {
  auto merged = std::dynamic_pointer_cast<PerFrameEncoderImpl>(frame.clone());
  OMLA_CHECK(merged, "adapter", "could not copy the per-frame part");
  add_bound_slots(*merged, adapter.bind_frame(*merged), adapter);
  return PerFrameEncoder(merged);
}

}  // namespace omla::model
