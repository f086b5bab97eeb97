// Task embeddings for instructions: the built-in hashed n-gram encoder (no weights, offline) or a
// TorchScript text encoder file (e.g. an exported BERT wrapper); a per-task cache.
#pragma once

#include <torch/torch.h>

#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "model/config.h"

namespace omla::model {

// Turns instructions into task embeddings (N, E), float32 on the CPU.
class TextEncoder {
 public:
  virtual ~TextEncoder() = default;
  virtual torch::Tensor encode(const std::vector<std::string>& texts) = 0;  // (N, E)
  virtual int dim() const = 0;                                              // E
  virtual std::string describe() const = 0;                                 // for logs and records
};

// Built-in, deterministic: lower-cased words, word bigrams and character trigrams of each word are
// hashed (FNV-1a with `seed`) to fixed pseudo-random Gaussian directions in R^E, summed with weights
// 1, 1, 0.5 and scaled to norm sqrt(E). Same text, same seed -> same vector on any machine.
std::unique_ptr<TextEncoder> make_hashed_text_encoder(int dim, uint64_t seed = 0);
// Loads a TorchScript module whose `forward(texts: List[str]) -> Tensor` returns (N, dim); omla::Error
// naming the path if it cannot be loaded or returns another shape.
std::unique_ptr<TextEncoder> load_torchscript_text_encoder(const std::string& path, int dim);
// From options: kind "hashed" or "torchscript".
std::unique_ptr<TextEncoder> make_text_encoder(const TextEncoderOptions& options);

// Embeddings cached per instruction (thread-safe): each distinct text is encoded once.
class TaskEmbeddings {
 public:
  explicit TaskEmbeddings(std::shared_ptr<TextEncoder> encoder);
  torch::Tensor get(const std::string& instruction);                  // (E), float32 CPU
  torch::Tensor batch(const std::vector<std::string>& instructions);  // (N, E)
  size_t size() const;                                                // distinct instructions cached
  const TextEncoder& encoder() const { return *encoder_; }

 private:
  std::shared_ptr<TextEncoder> encoder_;
  mutable std::mutex mutex_;
  std::map<std::string, torch::Tensor> cache_;
};

}  // namespace omla::model
