#include "index/exact_search.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <utility>
#include <vector>

#include "core/blas.h"
#include "core/thread_pool.h"
#include "index/blas_threads.h"

namespace omla::index {
namespace {

constexpr int kLanes = 16;

// The reference kernel: lane l accumulates elements l, l + 16, ...; the lanes are summed as a tree.
// Written so the compiler vectorises it without reassociating (same result on every ISA clone).
inline float l2sqr_inline(const float* a, const float* b, int64_t d) {
  float acc[kLanes] = {0};
  int64_t i = 0;
  for (; i + kLanes <= d; i += kLanes)
    for (int l = 0; l < kLanes; ++l) {
      float t = a[i + l] - b[i + l];
      acc[l] += t * t;
    }
  for (int l = 0; i + l < d; ++l) {
    float t = a[i + l] - b[i + l];
    acc[l] += t * t;
  }
  for (int w = kLanes / 2; w > 0; w /= 2)
    for (int l = 0; l < w; ++l) acc[l] += acc[l + w];
  return acc[0];
}

// dist[r] = l2sqr(q, base_r) for r in [0, nb).
__attribute__((target_clones("avx2", "default"))) void scan_distances(const float* q, const float* base, int64_t nb,
                                                                      int64_t d, float* dist) {
  for (int64_t r = 0; r < nb; ++r) dist[r] = l2sqr_inline(q, base + r * d, d);
}

// The nearest row of base to q (lowest index on ties).
__attribute__((target_clones("avx2", "default"))) int64_t scan_nearest(const float* q, const float* base, int64_t nb,
                                                                       int64_t d, float* best_out) {
  float best = std::numeric_limits<float>::infinity();
  int64_t arg = -1;
  for (int64_t r = 0; r < nb; ++r) {
    float v = l2sqr_inline(q, base + r * d, d);
    if (v < best) best = v, arg = r;
  }
  *best_out = best;
  return arg;
}

using Cand = std::pair<float, int64_t>;  // (distance, index), ordered lexicographically: ties -> lowest index

// Writes the k smallest of cands (sorted) to dist/lab, padding with (+inf, -1).
void emit_topk(std::vector<Cand>& cands, int64_t k, float* dist, int64_t* lab) {
  int64_t m = std::min<int64_t>(k, int64_t(cands.size()));
  std::partial_sort(cands.begin(), cands.begin() + m, cands.end());
  for (int64_t i = 0; i < k; ++i) {
    dist[i] = i < m ? cands[size_t(i)].first : std::numeric_limits<float>::infinity();
    lab[i] = i < m ? cands[size_t(i)].second : -1;
  }
}

// One query by direct scan.
void knn_scan(const float* q, const float* base, int64_t nb, int64_t d, int64_t k, float* dist, int64_t* lab,
              std::vector<float>& scratch, std::vector<Cand>& cands) {
  if (k == 1) {
    float best;
    lab[0] = scan_nearest(q, base, nb, d, &best);
    dist[0] = lab[0] < 0 ? std::numeric_limits<float>::infinity() : best;
    return;
  }
  scratch.resize(size_t(nb));
  scan_distances(q, base, nb, d, scratch.data());
  cands.resize(size_t(nb));
  for (int64_t r = 0; r < nb; ++r) cands[size_t(r)] = {scratch[size_t(r)], r};
  emit_topk(cands, k, dist, lab);
}

constexpr int64_t kQueryBlock = 128;
constexpr int64_t kBaseBlock = 2048;

// Queries [q0, q0 + bq) through sgemm blocks over the base, then exact re-ranking.
void knn_gemm_block(const float* queries, int64_t q0, int64_t bq, const float* base, int64_t nb, int64_t d, int64_t k,
                    const float* bnorm, float max_bnorm_sqrt, float* distances, int64_t* labels) {
  const float* q = queries + q0 * d;
  const size_t nbq = static_cast<size_t>(bq);
  std::vector<float> qn(nbq), margin(nbq), thr(nbq, std::numeric_limits<float>::infinity());
  squared_norms(q, bq, d, qn.data());
  // |approx - l2sqr| <= (2d + 16) u (|q| + |c|)^2 for both the expansion and the reference sum
  // (u = 2^-24); a candidate can beat the k-th only if its approximation is within twice that.
  const float u = std::ldexp(1.0f, -24);
  for (int64_t a = 0; a < bq; ++a) {
    float s = std::sqrt(qn[size_t(a)]) + max_bnorm_sqrt;
    margin[size_t(a)] = 2.0f * float(2 * d + 16) * u * s * s * 1.01f;
  }
  std::vector<std::vector<Cand>> cands(nbq);
  std::vector<float> ip(size_t(bq * std::min(nb, kBaseBlock))), kth_scratch;
  auto prune = [&](int64_t a) {
    auto& c = cands[size_t(a)];
    if (int64_t(c.size()) <= k) return;
    std::nth_element(c.begin(), c.begin() + (k - 1), c.end());
    thr[size_t(a)] = std::min(thr[size_t(a)], c[size_t(k - 1)].first + margin[size_t(a)]);
    float t = thr[size_t(a)];
    c.erase(std::remove_if(c.begin(), c.end(), [t](const Cand& x) { return x.first > t; }), c.end());
  };
  for (int64_t b0 = 0; b0 < nb; b0 += kBaseBlock) {
    int bb = int(std::min(kBaseBlock, nb - b0)), n = int(bq), di = int(d);
    const float one = 1.0f, zero = 0.0f;
    sgemm_("T", "N", &bb, &n, &di, &one, base + b0 * d, &di, q, &di, &zero, ip.data(), &bb);
    for (int64_t a = 0; a < bq; ++a) {
      float* row = ip.data() + a * bb;
      const float qa = qn[size_t(a)];
      for (int r = 0; r < bb; ++r) row[r] = qa + bnorm[b0 + r] - 2.0f * row[r];
      if (bb >= k) {
        float kth;
        if (k == 1) {
          kth = *std::min_element(row, row + bb);
        } else {
          kth_scratch.assign(row, row + bb);
          std::nth_element(kth_scratch.begin(), kth_scratch.begin() + (k - 1), kth_scratch.end());
          kth = kth_scratch[size_t(k - 1)];
        }
        thr[size_t(a)] = std::min(thr[size_t(a)], kth + margin[size_t(a)]);
      }
      const float t = thr[size_t(a)];
      auto& c = cands[size_t(a)];
      for (int r = 0; r < bb; ++r)
        if (row[r] <= t) c.emplace_back(row[r], b0 + r);
      if (int64_t(c.size()) > 4 * k + 256) prune(a);
    }
  }
  for (int64_t a = 0; a < bq; ++a) {
    prune(a);
    auto& c = cands[size_t(a)];
    for (auto& x : c) x.first = l2sqr_inline(q + a * d, base + x.second * d, d);
    emit_topk(c, k, distances + (q0 + a) * k, labels + (q0 + a) * k);
  }
}

}  // namespace

float l2sqr(const float* a, const float* b, int64_t d) { return l2sqr_inline(a, b, d); }

void squared_norms(const float* x, int64_t n, int64_t d, float* norms) {
  for (int64_t i = 0; i < n; ++i) {
    const float* v = x + i * d;
    float s = 0;
    for (int64_t j = 0; j < d; ++j) s += v[j] * v[j];
    norms[i] = s;
  }
}

void knn_exact(const float* queries, int64_t nq, const float* base, int64_t nb, int64_t d, int64_t k, float* distances,
               int64_t* labels, const float* base_norms, int threads) {
  if (nq <= 0 || k <= 0) return;
  if (nb <= 0 || d <= 0) {
    for (int64_t i = 0; i < nq * k; ++i) distances[i] = std::numeric_limits<float>::infinity(), labels[i] = -1;
    return;
  }
  if (nq < kGemmMinQueries) {
    std::vector<float> scratch;
    std::vector<Cand> cands;
    for (int64_t a = 0; a < nq; ++a)
      knn_scan(queries + a * d, base, nb, d, k, distances + a * k, labels + a * k, scratch, cands);
    return;
  }
  std::vector<float> own_norms;
  if (!base_norms) {
    own_norms.resize(size_t(nb));
    squared_norms(base, nb, d, own_norms.data());
    base_norms = own_norms.data();
  }
  float max_norm = *std::max_element(base_norms, base_norms + nb);
  float max_norm_sqrt = std::sqrt(std::max(0.0f, max_norm));
  int64_t blocks = (nq + kQueryBlock - 1) / kQueryBlock;
  const int workers = blocks > 1 ? int(std::min<int64_t>(blocks, resolve_threads(threads))) : 1;
  std::optional<BlasThreadsScope> one_blas_thread;
  if (workers > 1) one_blas_thread.emplace(1);  // we parallelise over query blocks; BLAS does not
  parallel_for(0, blocks, workers, [&](int64_t blk) {
    int64_t q0 = blk * kQueryBlock, bq = std::min(kQueryBlock, nq - q0);
    knn_gemm_block(queries, q0, bq, base, nb, d, k, base_norms, max_norm_sqrt, distances, labels);
  });
}

void nearest_exact(const float* queries, int64_t nq, const float* base, int64_t nb, int64_t d, int64_t* labels,
                   float* distances, const float* base_norms, int threads) {
  std::vector<float> own;
  if (!distances) {
    own.resize(size_t(std::max<int64_t>(nq, 0)));
    distances = own.data();
  }
  knn_exact(queries, nq, base, nb, d, 1, distances, labels, base_norms, threads);
}

}  // namespace omla::index
