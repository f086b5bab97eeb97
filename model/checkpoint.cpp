// safetensors-layout tensor files with metadata and content checksums; module state in and out.
#include "model/checkpoint.h"

#include <algorithm>
#include <cstring>
#include <nlohmann/json.hpp>
#include <set>

#include "core/check.h"
#include "core/file_io.h"
#include "core/sha256.h"
#include "model/modules.h"

namespace omla::model {

namespace {

std::string dtype_tag(torch::ScalarType t) {
  switch (t) {
    case torch::kFloat32:
      return "F32";
    case torch::kFloat64:
      return "F64";
    case torch::kFloat16:
      return "F16";
    case torch::kBFloat16:
      return "BF16";
    case torch::kInt64:
      return "I64";
    case torch::kInt32:
      return "I32";
    case torch::kUInt8:
      return "U8";
    case torch::kBool:
      return "BOOL";
    default:
      OMLA_FAIL("dtype", "tensor dtype " << t << " cannot be stored");
  }
}

torch::ScalarType parse_dtype(const std::string& s, const std::string& path) {
  if (s == "F32") return torch::kFloat32;
  if (s == "F64") return torch::kFloat64;
  if (s == "F16") return torch::kFloat16;
  if (s == "BF16") return torch::kBFloat16;
  if (s == "I64") return torch::kInt64;
  if (s == "I32") return torch::kInt32;
  if (s == "U8") return torch::kUInt8;
  if (s == "BOOL") return torch::kBool;
  OMLA_FAIL(path, "unsupported tensor dtype '" << s << "'");
}

torch::Tensor cpu_contiguous(const torch::Tensor& t) { return t.detach().to(torch::kCPU).contiguous(); }

bool little_endian() {
  const uint16_t one = 1;
  uint8_t b;
  std::memcpy(&b, &one, 1);
  return b == 1;
}

}  // namespace

std::string tensors_checksum(const NamedTensors& tensors) {
  std::vector<const std::pair<std::string, torch::Tensor>*> order;
  for (const auto& nt : tensors) order.push_back(&nt);
  std::sort(order.begin(), order.end(), [](auto* a, auto* b) { return a->first < b->first; });
  Sha256 h;
  for (const auto* nt : order) {
    auto t = cpu_contiguous(nt->second);
    std::string head = nt->first + '\0' + dtype_tag(t.scalar_type()) + '\0';
    for (int64_t i = 0; i < t.dim(); ++i) head += std::to_string(t.size(i)) + ",";
    head += '\0';
    h.update(head);
    h.update(t.data_ptr(), t.numel() * t.element_size());
  }
  return h.hex_digest();
}

void write_tensor_file(const std::string& path, const NamedTensors& tensors,
                       std::map<std::string, std::string> metadata) {
  OMLA_CHECK(little_endian(), path, "tensor files are little-endian; this host is not");
  metadata["content_sha256"] = tensors_checksum(tensors);
  nlohmann::json header = nlohmann::json::object();
  header["__metadata__"] = metadata;
  std::vector<torch::Tensor> data;
  std::set<std::string> seen;
  uint64_t offset = 0;
  for (const auto& [name, t0] : tensors) {
    OMLA_CHECK(seen.insert(name).second, path, "duplicate tensor name " << name);
    auto t = cpu_contiguous(t0);
    const uint64_t n = t.numel() * t.element_size();
    header[name] = {
        {"dtype", dtype_tag(t.scalar_type())}, {"shape", t.sizes().vec()}, {"data_offsets", {offset, offset + n}}};
    offset += n;
    data.push_back(t);
  }
  std::string hs = header.dump();
  while ((hs.size() + 8) % 8) hs.push_back(' ');
  std::string out;
  out.reserve(8 + hs.size() + offset);
  const uint64_t hl = hs.size();
  out.append(reinterpret_cast<const char*>(&hl), 8);
  out += hs;
  for (const auto& t : data) out.append(static_cast<const char*>(t.data_ptr()), t.numel() * t.element_size());
  write_file_atomic(path, out.data(), out.size());
}

TensorFile read_tensor_file(const std::string& path) {
  OMLA_CHECK(little_endian(), path, "tensor files are little-endian; this host is not");
  auto bytes = read_file(path);
  OMLA_CHECK(bytes.size() >= 8, path,
             "not a tensor file: " << bytes.size() << " bytes, shorter than the 8-byte header length");
  uint64_t hl;
  std::memcpy(&hl, bytes.data(), 8);
  OMLA_CHECK(hl <= bytes.size() - 8, path,
             "truncated tensor file: header says " << hl << " bytes, file has " << bytes.size());
  nlohmann::json header;
  try {
    header = nlohmann::json::parse(bytes.begin() + 8, bytes.begin() + 8 + hl);
  } catch (const nlohmann::json::exception& e) {
    OMLA_FAIL(path, "not a tensor file: bad JSON header (" << e.what() << ")");
  }
  OMLA_CHECK(header.is_object(), path, "not a tensor file: header is not a JSON object");
  const uint8_t* base = bytes.data() + 8 + hl;
  const uint64_t avail = bytes.size() - 8 - hl;
  TensorFile f;
  struct Entry {
    uint64_t begin;
    std::string name;
    torch::Tensor t;
  };
  std::vector<Entry> entries;
  try {
    for (auto it = header.begin(); it != header.end(); ++it) {
      if (it.key() == "__metadata__") {
        for (auto m = it->begin(); m != it->end(); ++m) f.metadata[m.key()] = m->get<std::string>();
        continue;
      }
      auto dtype = parse_dtype(it->at("dtype").get<std::string>(), path);
      auto shape = it->at("shape").get<std::vector<int64_t>>();
      auto offs = it->at("data_offsets").get<std::vector<uint64_t>>();
      OMLA_CHECK(offs.size() == 2 && offs[0] <= offs[1] && offs[1] <= avail, path,
                 "tensor " << it.key() << " lies outside the file (" << avail << " data bytes): truncated?");
      auto t = torch::empty(shape, torch::TensorOptions().dtype(dtype));
      const uint64_t n = t.numel() * t.element_size();
      OMLA_CHECK(offs[1] - offs[0] == n, path,
                 "tensor " << it.key() << " has " << offs[1] - offs[0] << " bytes, its shape needs " << n);
      std::memcpy(t.data_ptr(), base + offs[0], n);
      entries.push_back({offs[0], it.key(), t});
    }
  } catch (const nlohmann::json::exception& e) {
    OMLA_FAIL(path, "malformed tensor file header (" << e.what() << ")");
  }
  std::sort(entries.begin(), entries.end(), [](const Entry& a, const Entry& b) { return a.begin < b.begin; });
  for (auto& e : entries) f.tensors.emplace_back(e.name, e.t);
  auto want = f.metadata.find("content_sha256");
  if (want != f.metadata.end()) {
    auto got = tensors_checksum(f.tensors);
    OMLA_CHECK(got == want->second, path,
               "corrupt tensor file: content checksum " << got.substr(0, 12) << " does not match the recorded "
                                                        << want->second.substr(0, 12));
  }
  return f;
}

NamedTensors module_state(const torch::nn::Module& module, const std::string& prefix) {
  NamedTensors out;
  for (const auto& p : module.named_parameters(true)) out.emplace_back(prefix + p.key(), p.value().detach());
  for (const auto& b : module.named_buffers(true)) out.emplace_back(prefix + b.key(), b.value().detach());
  return out;
}

void load_into_module(torch::nn::Module& module, const NamedTensors& tensors, const std::string& prefix,
                      const std::string& what) {
  std::map<std::string, const torch::Tensor*> src;
  for (const auto& [name, t] : tensors)
    if (name.compare(0, prefix.size(), prefix) == 0) src[name.substr(prefix.size())] = &t;
  torch::NoGradGuard ng;
  auto copy = [&](const std::string& name, torch::Tensor& dst) {
    auto it = src.find(name);
    OMLA_CHECK(it != src.end(), what, "missing tensor " << prefix << name << " (a checkpoint of another model?)");
    const auto& t = *it->second;
    OMLA_CHECK(t.sizes() == dst.sizes(), what,
               "tensor " << prefix << name << " has shape " << shape_str(t) << ", the model needs " << shape_str(dst));
    dst.copy_(t.to(dst.dtype()));
    src.erase(it);
  };
  for (auto& p : module.named_parameters(true)) copy(p.key(), p.value());
  for (auto& b : module.named_buffers(true)) copy(b.key(), b.value());
  OMLA_CHECK(src.empty(), what,
             "unexpected tensor " << prefix << src.begin()->first << " (a checkpoint of another model?)");
}

}  // namespace omla::model
