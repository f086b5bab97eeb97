// The hashed n-gram text encoder, the TorchScript text encoder and the per-task cache.
#include "model/text.h"

#include <torch/script.h>

#include <cctype>
#include <cmath>

#include "core/check.h"
#include "core/random.h"

namespace omla::model {

namespace {

uint64_t fnv1a(const std::string& s, uint64_t seed) {
  uint64_t h = 1469598103934665603ull ^ mix64(seed);
  for (unsigned char c : s) {
    h ^= c;
    h *= 1099511628211ull;
  }
  return h;
}

class HashedTextEncoder : public TextEncoder {
 public:
  HashedTextEncoder(int dim, uint64_t seed) : dim_(dim), seed_(seed) {
    OMLA_CHECK(dim > 0, "text dim", "text embedding size must be positive, got " << dim);
  }
  int dim() const override { return dim_; }
  std::string describe() const override {
    return "hashed n-grams (dim " + std::to_string(dim_) + ", seed " + std::to_string(seed_) + ")";
  }

  torch::Tensor encode(const std::vector<std::string>& texts) override {
    auto out = torch::zeros({static_cast<int64_t>(texts.size()), dim_}, torch::kFloat64);
    for (size_t i = 0; i < texts.size(); ++i) encode_one(texts[i], out.data_ptr<double>() + i * dim_);
    return out.to(torch::kFloat32);
  }

 private:
  void add_feature(const std::string& f, double w, double* v) const {
    Rng rng(fnv1a(f, seed_), 0x7e47);
    for (int d = 0; d < dim_; d += 2) {  // Box-Muller pairs
      double u1 = 1.0 - rng.uniform(), u2 = rng.uniform(), r = std::sqrt(-2.0 * std::log(u1));
      v[d] += w * r * std::cos(2 * M_PI * u2);
      if (d + 1 < dim_) v[d + 1] += w * r * std::sin(2 * M_PI * u2);
    }
  }
  void encode_one(const std::string& text, double* v) const {
    std::vector<std::string> words;
    std::string cur;
    for (char ch : text + " ") {
      unsigned char c = static_cast<unsigned char>(ch);
      if (std::isalnum(c)) {
        cur.push_back(static_cast<char>(std::tolower(c)));
      } else if (!cur.empty()) {
        words.push_back(cur);
        cur.clear();
      }
    }
    for (size_t i = 0; i < words.size(); ++i) {
      add_feature("w:" + words[i], 1.0, v);
      if (i + 1 < words.size()) add_feature("b:" + words[i] + " " + words[i + 1], 1.0, v);
      std::string padded = "<" + words[i] + ">";
      for (size_t j = 0; j + 3 <= padded.size(); ++j) add_feature("c:" + padded.substr(j, 3), 0.5, v);
    }
    if (words.empty()) add_feature("empty:", 1.0, v);
    double n = 0;
    for (int d = 0; d < dim_; ++d) n += v[d] * v[d];
    const double s = std::sqrt(static_cast<double>(dim_)) / std::sqrt(std::max(n, 1e-30));
    for (int d = 0; d < dim_; ++d) v[d] *= s;
  }
  int dim_;
  uint64_t seed_;
};

class TorchScriptTextEncoder : public TextEncoder {
 public:
  TorchScriptTextEncoder(const std::string& path, int dim) : path_(path), dim_(dim) {
    try {
      module_ = torch::jit::load(path, torch::kCPU);
    } catch (const c10::Error& e) {
      OMLA_FAIL(path, "cannot load TorchScript text encoder: " << e.what_without_backtrace());
    }
    module_.eval();
  }
  int dim() const override { return dim_; }
  std::string describe() const override { return "torchscript " + path_ + " (dim " + std::to_string(dim_) + ")"; }
  torch::Tensor encode(const std::vector<std::string>& texts) override {
    c10::List<std::string> list;
    for (const auto& t : texts) list.push_back(t);
    torch::Tensor out;
    try {
      torch::NoGradGuard ng;
      auto r = module_.forward({c10::IValue(list)});
      OMLA_CHECK(r.isTensor(), path_, "TorchScript text encoder must return a Tensor");
      out = r.toTensor();
    } catch (const c10::Error& e) {
      OMLA_FAIL(path_,
                "TorchScript text encoder failed (its forward must take List[str]): " << e.what_without_backtrace());
    }
    OMLA_CHECK(
        out.dim() == 2 && out.size(0) == static_cast<int64_t>(texts.size()) && out.size(1) == dim_, path_,
        "TorchScript text encoder returned " << out.sizes() << ", expected (" << texts.size() << ", " << dim_ << ")");
    return out.detach().to(torch::kCPU, torch::kFloat32).contiguous();
  }

 private:
  std::string path_;
  int dim_;
  torch::jit::Module module_;
};

}  // namespace

std::unique_ptr<TextEncoder> make_hashed_text_encoder(int dim, uint64_t seed) {
  return std::make_unique<HashedTextEncoder>(dim, seed);
}
std::unique_ptr<TextEncoder> load_torchscript_text_encoder(const std::string& path, int dim) {
  return std::make_unique<TorchScriptTextEncoder>(path, dim);
}
std::unique_ptr<TextEncoder> make_text_encoder(const TextEncoderOptions& o) {
  if (o.kind == "hashed") return make_hashed_text_encoder(o.dim, o.seed);
  OMLA_CHECK(o.kind == "torchscript", "text encoder",
             "unknown text encoder '" << o.kind << "'; use hashed or torchscript");
  OMLA_CHECK(!o.path.empty(), "text encoder", "a torchscript text encoder needs a path");
  return load_torchscript_text_encoder(o.path, o.dim);
}

TaskEmbeddings::TaskEmbeddings(std::shared_ptr<TextEncoder> encoder) : encoder_(std::move(encoder)) {
  OMLA_CHECK(encoder_ != nullptr, "text encoder", "no text encoder");
}

torch::Tensor TaskEmbeddings::get(const std::string& instruction) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = cache_.find(instruction);
    if (it != cache_.end()) return it->second;
  }
  auto e = encoder_->encode({instruction})[0].clone();
  std::lock_guard<std::mutex> lock(mutex_);
  return cache_.emplace(instruction, e).first->second;
}

torch::Tensor TaskEmbeddings::batch(const std::vector<std::string>& instructions) {
  std::vector<torch::Tensor> v;
  for (const auto& s : instructions) v.push_back(get(s));
  return torch::stack(v);
}

size_t TaskEmbeddings::size() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return cache_.size();
}

}  // namespace omla::model
