#include "eval/tsne.h"

#include <gtest/gtest.h>

#include "core/random.h"
#include "eval/plots.h"

namespace omla::eval {

TEST(Tsne, SeparatesClustersAndIsDeterministic) {
  // three well separated Gaussian blobs in 16-d, and the same points with labels shuffled
  Rng rng(1);
  const int n = 90, d = 16;
  std::vector<float> x(n * d);
  std::vector<int> labels(n), shuffled(n);
  for (int i = 0; i < n; ++i) {
    labels[i] = i % 3;
    for (int k = 0; k < d; ++k) x[i * d + k] = float((k % 3 == labels[i] ? 8.0 : 0.0) + rng.uniform() - 0.5);
  }
  TsneOptions o;
  o.iterations = 400;
  auto y = tsne(x, n, d, o);
  EXPECT_GT(neighbour_agreement(y, labels), 0.95);
  for (int i = 0; i < n; ++i) shuffled[i] = int(rng.below(3));
  EXPECT_LT(neighbour_agreement(y, shuffled), 0.7);
  EXPECT_EQ(tsne(x, n, d, o), y);
}

TEST(Plots, ChartsAreSvgWithEveryLabel) {
  auto bars =
      svg_grouped_bars("FWT per task", {"task 6", "task 7"}, {"OMLA", "LoRA"}, {{0.5, 0.75}, {0.25, 0.5}}, "success");
  EXPECT_NE(bars.find("<svg"), std::string::npos);
  EXPECT_NE(bars.find("task 7"), std::string::npos);
  EXPECT_NE(bars.find("LoRA"), std::string::npos);
  auto lines = svg_lines("success vs epoch", "epoch", "success", {{"OMLA", {1, 2, 3}, {0.1, 0.4, 0.6}}});
  EXPECT_NE(lines.find("polyline"), std::string::npos);
  auto scatter = svg_scatter("map", {0, 0, 1, 1, 2, 0.5}, {0, 1, 1}, {"a<b", "c"});
  EXPECT_NE(scatter.find("a&lt;b"), std::string::npos);
  EXPECT_EQ(std::count(scatter.begin(), scatter.end(), '\n') > 3, true);
}

}  // namespace omla::eval
