// A small exact t-SNE (van der Maaten and Hinton, 2008) for maps of a few thousand points at most.
#pragma once

#include <cstdint>
#include <vector>

namespace omla::eval {

struct TsneOptions {
  double perplexity = 30;
  int iterations = 750;
  double learning_rate = 200;
  double early_exaggeration = 12;  // for the first 250 iterations
  uint64_t seed = 0;
};

// n points of dimension d (row-major) -> (n, 2) map. Deterministic for the seed. O(n^2) per iteration.
std::vector<double> tsne(const std::vector<float>& points, int64_t n, int64_t d, const TsneOptions& options = {});

// How well a 2-D map separates labelled groups: the fraction of points whose nearest neighbour in the
// map has the same label (1 = perfectly separated clusters, about 1/groups = mixed).
double neighbour_agreement(const std::vector<double>& map2d, const std::vector<int>& labels);

}  // namespace omla::eval
