// Exact nearest-neighbour search by squared L2 distance, the anchor lookup of the paper's Eq. (anchor).
//
// Data convention (every index/ function): a set of n vectors of dimension d is n * d compact
// row-major float32 values, vector i at x[i * d, i * d + d). Inputs must be finite (load_features
// checks the cache). Results list, per query, the k nearest base vectors by ascending distance,
// ties broken by the lowest index, so they never depend on the BLAS, thread count or batching.
#pragma once

#include <cstdint>

namespace omla::index {

// The reference distance ||a - b||^2 of two d-vectors: a fixed summation order (16 lanes, then a
// tree), the same on every path, so identical rows give identical distances.
float l2sqr(const float* a, const float* b, int64_t d);

// norms[i] = ||x_i||^2 for the n vectors x (n, d).
void squared_norms(const float* x, int64_t n, int64_t d, float* norms);

// The k nearest of nb base vectors (nb, d) for each of nq queries (nq, d):
// distances (nq, k) are reference distances (l2sqr), labels (nq, k) base indices; when k > nb the
// tail is padded with label -1 and distance +inf. Batches (nq >= kGemmMinQueries) run as one
// BLAS sgemm per block through ||q||^2 - 2 q.c + ||c||^2, then re-rank every candidate within the
// rounding-error bound of the k-th with l2sqr, which makes the result exact and deterministic.
// base_norms (nb,) = squared_norms(base) may be passed to save recomputing them per call.
// `threads` split the queries (0 = all cores); a single query or small batch runs on one thread.
void knn_exact(const float* queries, int64_t nq, const float* base, int64_t nb, int64_t d, int64_t k, float* distances,
               int64_t* labels, const float* base_norms = nullptr, int threads = 1);

// The nearest base vector of each query: knn_exact with k = 1 (distances may be null).
void nearest_exact(const float* queries, int64_t nq, const float* base, int64_t nb, int64_t d, int64_t* labels,
                   float* distances = nullptr, const float* base_norms = nullptr, int threads = 1);

// Smallest batch that takes the sgemm path (below it every query scans the base with l2sqr).
constexpr int64_t kGemmMinQueries = 4;

}  // namespace omla::index
