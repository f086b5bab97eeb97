// Tensor files: the safetensors layout (u64 LE header length, JSON header, raw little-endian data) with
// string metadata, written atomically; and the content checksum of a set of named tensors.
#pragma once

#include <torch/torch.h>

#include <map>
#include <string>
#include <utility>
#include <vector>

namespace omla::model {

using NamedTensors = std::vector<std::pair<std::string, torch::Tensor>>;

struct TensorFile {
  std::map<std::string, std::string> metadata;  // the header's "__metadata__"
  NamedTensors tensors;                         // CPU, contiguous, in file order
};

// The content checksum of named tensors: SHA-256 over name, dtype, shape and bytes of each, in name
// order; independent of device and of the order given. (Float32/64, int64, uint8, bool tensors.)
std::string tensors_checksum(const NamedTensors& tensors);

// Writes a safetensors file (readable by Python's safetensors) atomically; metadata gets
// "content_sha256" = tensors_checksum(tensors) added. Tensor names must be unique.
void write_tensor_file(const std::string& path, const NamedTensors& tensors,
                       std::map<std::string, std::string> metadata);
// Reads and verifies a file written by write_tensor_file; throws omla::Error naming the path on a short,
// malformed or corrupt file (checksum mismatch).
TensorFile read_tensor_file(const std::string& path);

// Copies `tensors` into a module's parameters and buffers (matched by name, shapes checked, converted to the
// module's dtype/device). Missing or unexpected names are an omla::Error naming `what`.
void load_into_module(torch::nn::Module& module, const NamedTensors& tensors, const std::string& prefix,
                      const std::string& what);
// A module's parameters and buffers as named tensors, names prefixed with `prefix`.
NamedTensors module_state(const torch::nn::Module& module, const std::string& prefix);

}  // namespace omla::model
