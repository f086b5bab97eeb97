#include "eval/tsne.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "core/check.h"
#include "core/random.h"

namespace omla::eval {

std::vector<double> tsne(const std::vector<float>& x, int64_t n, int64_t d, const TsneOptions& o) {
  OMLA_CHECK(n >= 4 && int64_t(x.size()) == n * d, "t-SNE", "needs at least 4 points of the given dimension");
  const double perplexity = std::min(o.perplexity, double(n - 1) / 3.0);
  // squared distances in the input space
  std::vector<double> D(size_t(n * n), 0.0);
  for (int64_t i = 0; i < n; ++i)
    for (int64_t j = i + 1; j < n; ++j) {
      double s = 0;
      for (int64_t k = 0; k < d; ++k) {
        double diff = double(x[size_t(i * d + k)]) - double(x[size_t(j * d + k)]);
        s += diff * diff;
      }
      D[size_t(i * n + j)] = D[size_t(j * n + i)] = s;
    }
  // conditional probabilities with a per-point bandwidth matching the perplexity (binary search on beta)
  std::vector<double> P(size_t(n * n), 0.0);
  const double target = std::log(perplexity);
  for (int64_t i = 0; i < n; ++i) {
    double beta = 1.0, lo = 0.0, hi = std::numeric_limits<double>::infinity();
    for (int it = 0; it < 60; ++it) {
      double sum = 0, weighted = 0;
      for (int64_t j = 0; j < n; ++j) {
        if (j == i) continue;
        double p = std::exp(-D[size_t(i * n + j)] * beta);
        P[size_t(i * n + j)] = p;
        sum += p;
        weighted += p * D[size_t(i * n + j)];
      }
      sum = std::max(sum, 1e-300);
      double entropy = std::log(sum) + beta * weighted / sum;
      for (int64_t j = 0; j < n; ++j) P[size_t(i * n + j)] /= sum;
      if (std::fabs(entropy - target) < 1e-5) break;
      if (entropy > target) {
        lo = beta;
        beta = std::isinf(hi) ? beta * 2 : (beta + hi) / 2;
      } else {
        hi = beta;
        beta = (beta + lo) / 2;
      }
    }
  }
  // symmetrise
  for (int64_t i = 0; i < n; ++i)
    for (int64_t j = i + 1; j < n; ++j) {
      double p = (P[size_t(i * n + j)] + P[size_t(j * n + i)]) / (2.0 * double(n));
      P[size_t(i * n + j)] = P[size_t(j * n + i)] = std::max(p, 1e-12);
    }
  // gradient descent with momentum and gains
  Rng rng(o.seed);
  std::vector<double> Y(size_t(n * 2)), dY(size_t(n * 2)), iY(size_t(n * 2), 0.0), gains(size_t(n * 2), 1.0);
  for (auto& y : Y) y = (rng.uniform() - 0.5) * 1e-4;
  std::vector<double> Q(size_t(n * n));
  for (int iter = 0; iter < o.iterations; ++iter) {
    const double exaggeration = iter < 250 ? o.early_exaggeration : 1.0;
    const double momentum = iter < 250 ? 0.5 : 0.8;
    double qsum = 0;
    for (int64_t i = 0; i < n; ++i)
      for (int64_t j = i + 1; j < n; ++j) {
        double dx = Y[size_t(2 * i)] - Y[size_t(2 * j)], dy = Y[size_t(2 * i + 1)] - Y[size_t(2 * j + 1)];
        double q = 1.0 / (1.0 + dx * dx + dy * dy);
        Q[size_t(i * n + j)] = Q[size_t(j * n + i)] = q;
        qsum += 2 * q;
      }
    for (int64_t i = 0; i < n; ++i) {
      double gx = 0, gy = 0;
      for (int64_t j = 0; j < n; ++j) {
        if (j == i) continue;
        double q = Q[size_t(i * n + j)];
        double mult = (exaggeration * P[size_t(i * n + j)] - q / qsum) * q;
        gx += mult * (Y[size_t(2 * i)] - Y[size_t(2 * j)]);
        gy += mult * (Y[size_t(2 * i + 1)] - Y[size_t(2 * j + 1)]);
      }
      dY[size_t(2 * i)] = 4 * gx;
      dY[size_t(2 * i + 1)] = 4 * gy;
    }
    for (size_t k = 0; k < Y.size(); ++k) {
      gains[k] = (dY[k] > 0) != (iY[k] > 0) ? gains[k] + 0.2 : std::max(0.01, gains[k] * 0.8);
      iY[k] = momentum * iY[k] - o.learning_rate * gains[k] * dY[k];
      Y[k] += iY[k];
    }
    // keep the map centred
    double mx = 0, my = 0;
    for (int64_t i = 0; i < n; ++i) mx += Y[size_t(2 * i)], my += Y[size_t(2 * i + 1)];
    mx /= double(n);
    my /= double(n);
    for (int64_t i = 0; i < n; ++i) Y[size_t(2 * i)] -= mx, Y[size_t(2 * i + 1)] -= my;
  }
  return Y;
}

double neighbour_agreement(const std::vector<double>& y, const std::vector<int>& labels) {
  const size_t n = labels.size();
  OMLA_CHECK(y.size() == 2 * n && n >= 2, "t-SNE", "map and labels disagree");
  size_t same = 0;
  for (size_t i = 0; i < n; ++i) {
    double best = std::numeric_limits<double>::infinity();
    size_t arg = i;
    for (size_t j = 0; j < n; ++j) {
      if (j == i) continue;
      double dx = y[2 * i] - y[2 * j], dy = y[2 * i + 1] - y[2 * j + 1];
      double dist = dx * dx + dy * dy;
      if (dist < best) best = dist, arg = j;
    }
    same += labels[arg] == labels[i];
  }
  return double(same) / double(n);
}

}  // namespace omla::eval
