// Colour jitter (brightness, contrast, saturation) and random shift for pretraining.
#include "model/augment.h"

#include "core/check.h"
#include "model/modules.h"

namespace omla::model {

torch::Tensor augment_images(const torch::Tensor& images, const AugmentOptions& o, Rng& rng) {
  OMLA_CHECK(images.defined() && images.dim() == 4 && images.size(1) == 3 && images.is_floating_point(), "images",
             "augment_images needs float images (N, 3, H, W), got " << shape_str(images));
  OMLA_CHECK(o.jitter() >= 0 && o.jitter() < 1 && o.shift() >= 0, "augment", "jitter must be in [0, 1), shift >= 0");
  torch::NoGradGuard ng;
  const int64_t n = images.size(0), h = images.size(2), w = images.size(3);
  auto draw = [&] { return 1.0 + o.jitter() * (2 * rng.uniform() - 1); };
  auto fb = torch::empty({n}, torch::kFloat64), fc = torch::empty({n}, torch::kFloat64),
       fs = torch::empty({n}, torch::kFloat64);
  std::vector<int64_t> dx(n), dy(n);
  for (int64_t i = 0; i < n; ++i) {
    fb[i] = draw();
    fc[i] = draw();
    fs[i] = draw();
    dx[i] = rng.range(0, 2 * o.shift());
    dy[i] = rng.range(0, 2 * o.shift());
  }
  auto opts = images.options();
  auto v = [&](const torch::Tensor& f) { return f.to(opts).view({n, 1, 1, 1}); };
  auto x = images * v(fb);                                                                              // brightness
  auto gray = (0.299 * x.select(1, 0) + 0.587 * x.select(1, 1) + 0.114 * x.select(1, 2)).unsqueeze(1);  // (N,1,H,W)
  x = (x - gray.mean({2, 3}, true)) * v(fc) + gray.mean({2, 3}, true);                                  // contrast
  gray = (0.299 * x.select(1, 0) + 0.587 * x.select(1, 1) + 0.114 * x.select(1, 2)).unsqueeze(1);
  x = (x - gray) * v(fs) + gray;  // saturation
  x = x.clamp(0, 1);
  if (o.shift() > 0) {
    const int64_t s = o.shift();
    auto padded = torch::replication_pad2d(x, {s, s, s, s});  // (N, 3, H + 2s, W + 2s)
    std::vector<torch::Tensor> out;
    for (int64_t i = 0; i < n; ++i) out.push_back(padded[i].narrow(1, dy[i], h).narrow(2, dx[i], w));
    x = torch::stack(out);
  }
  return x.contiguous();
}

}  // namespace omla::model
