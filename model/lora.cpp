// LoRA adapters: creation, binding, files and merging.
#include "model/lora.h"

#include <cmath>

#include "core/check.h"
#include "model/checkpoint.h"

namespace omla::model {

namespace {

bool matches(const LoraSlot& s, const std::vector<std::string>& targets) {
  for (const auto& t : targets)
    if (t == s.kind || t == s.name) return true;
  return false;
}

std::vector<int> target_slots(const SequencePolicyImpl& seq, const LoraOptions& o) {
  const auto& slots = seq.slots();
  for (const auto& t : o.targets()) {
    bool any = false;
    for (const auto& s : slots) any = any || t == s.kind || t == s.name;
    OMLA_CHECK(any, "targets", "LoRA target '" << t << "' names no linear of the sequence part; use q, k, v, out, "
                                               "ff1, ff2, head or a slot name like temporal.0.q / head.trunk.0");
  }
  std::vector<int> out;
  for (size_t i = 0; i < slots.size(); ++i)
    if (matches(slots[i], o.targets())) out.push_back(static_cast<int>(i));
  return out;
}

}  // namespace

Adapter Adapter::create(const SequencePolicyImpl& seq, const LoraOptions& options, const std::string& base_checksum,
                        uint64_t seed) {
  options.validate();
  Adapter a;
  a.options_ = options;
  a.base_checksum_ = base_checksum;
  auto cpu = torch::Generator(at::detail::createCPUGenerator(seed));
  const auto opts = seq.tensor_options();
  for (int s : target_slots(seq, options)) {
    const auto& slot = seq.slots()[s];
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

int64_t adapter_size(const SequencePolicyImpl& seq, const LoraOptions& options) {
  options.validate();
  int64_t n = 0;
  for (int s : target_slots(seq, options)) n += options.rank() * (seq.slots()[s].in + seq.slots()[s].out);
  return n;
}

LoraView Adapter::bind(const SequencePolicyImpl& seq, const std::vector<torch::Tensor>* params, bool training) const {
  const auto* p = params ? params : &params_;
  OMLA_CHECK(p->size() == 2 * slots_.size(), "adapter params",
             "expected " << 2 * slots_.size() << " adapter tensors (A, B per slot), got " << p->size());
  LoraView v;
  v.slot_to_param.assign(seq.slots().size(), -1);
  v.params = p;
  v.scaling = options_.scaling();
  v.dropout = options_.dropout();
  v.training = training;
  for (size_t i = 0; i < slots_.size(); ++i) {
    int s = seq.slot_index(slots_[i]);
    OMLA_CHECK(s >= 0, "adapter", "adapter slot " << slots_[i] << " is not in this model");
    const auto& slot = seq.slots()[s];
    const auto& A = (*p)[2 * i];
    const auto& B = (*p)[2 * i + 1];
    // (r, in) and (out, r), or G stacked adapters (G, r, in) and (G, out, r) (modules.h LoraView)
    const bool stacked = A.dim() == 3 && B.dim() == 3 && A.size(0) == B.size(0);
    OMLA_CHECK((stacked || (A.dim() == 2 && B.dim() == 2)) && A.size(-1) == slot.in && B.size(-2) == slot.out &&
                   A.size(-2) == B.size(-1),
               "adapter", "adapter tensors of " << slots_[i] << " are A " << shape_str(A) << ", B " << shape_str(B)
                                                << "; the slot is " << slot.in << " -> " << slot.out);
    v.slot_to_param[s] = static_cast<int>(2 * i);
  }
  return v;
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
  OMLA_CHECK(f.tensors.size() == names.size(), path, "adapter file has " << f.tensors.size() << " tensors, its slots need "
                                                                         << names.size());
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

SequencePolicy merge_adapter(const SequencePolicyImpl& seq, const Adapter& adapter) {
  auto merged = std::dynamic_pointer_cast<SequencePolicyImpl>(seq.clone());
  OMLA_CHECK(merged, "adapter", "could not copy the sequence part");
  auto view = adapter.bind(*merged);
  torch::NoGradGuard ng;
  for (size_t s = 0; s < view.slot_to_param.size(); ++s) {
    int i = view.slot_to_param[s];
    if (i < 0) continue;
    auto lin = merged->slot_linear(static_cast<int>(s));
    const auto& A = adapter.params()[i];
    const auto& B = adapter.params()[i + 1];
    lin->weight.add_(torch::matmul(B, A).to(lin->weight.options()) * view.scaling);
  }
  return SequencePolicy(merged);
}

}  // namespace omla::model
