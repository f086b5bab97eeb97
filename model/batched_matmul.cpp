#include "model/batched_matmul.h"

#include <ATen/Parallel.h>

#include <algorithm>

#include "core/blas.h"
#include "core/check.h"

namespace omla::model {
namespace {

// (N, r, c) as BLAS takes it: unit stride along one of the last two axes and a leading dimension that covers
// the other; anything else is copied to the standard row-major layout
torch::Tensor blas_layout(const torch::Tensor& t) {
  const int64_t r = t.size(1), c = t.size(2);
  if (t.stride(2) == 1 && t.stride(1) >= std::max<int64_t>(1, c)) return t;
  if (t.stride(1) == 1 && t.stride(2) >= std::max<int64_t>(1, r)) return t;
  return torch::empty(t.sizes(), t.options()).copy_(t);
}

torch::Tensor blas_bmm(const torch::Tensor& a_in, const torch::Tensor& b_in, double alpha) {
  const auto a = blas_layout(a_in), b = blas_layout(b_in);
  const int64_t batch = a.size(0), m = a.size(1), k = a.size(2), n = b.size(2);
  auto out = torch::empty({batch, m, n}, a.options());  // (N, m, n)
  if (batch == 0 || m == 0 || n == 0) return out;
  if (k == 0) return out.zero_();
  // row-major C = A B is column-major C^T = B^T A^T: BLAS's first matrix is b, its second a. A row-major
  // matrix is its transpose in column-major order ('N' gives the transpose we need); a transposed one is 'T'
  const bool a_rows = a.stride(2) == 1, b_rows = b.stride(2) == 1;
  const char op_b = b_rows ? 'N' : 'T', op_a = a_rows ? 'N' : 'T';
  const int ldb = int(b_rows ? b.stride(1) : b.stride(2)), lda = int(a_rows ? a.stride(1) : a.stride(2));
  const int M = int(n), N = int(m), K = int(k), ldc = int(n);
  const float one_alpha = float(alpha), zero = 0.f;
  const float *pa = a.data_ptr<float>(), *pb = b.data_ptr<float>();
  float* pc = out.data_ptr<float>();
  const int64_t sa = a.stride(0), sb = b.stride(0), sc = m * n;
  // enough multiply-adds per task that a second thread pays for itself
  const int64_t grain = std::max<int64_t>(1, 32768 / std::max<int64_t>(1, m * n * k));
  at::parallel_for(0, batch, grain, [&](int64_t begin, int64_t end) {
    for (int64_t i = begin; i < end; ++i)
      sgemm_(&op_b, &op_a, &M, &N, &K, &one_alpha, pb + i * sb, &ldb, pa + i * sa, &lda, &zero, pc + i * sc, &ldc);
  });
  return out;
}

struct BatchedMatmulFunction : torch::autograd::Function<BatchedMatmulFunction> {
  static torch::Tensor forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& a, const torch::Tensor& b,
                               double alpha) {
    ctx->save_for_backward({a, b});
    ctx->saved_data["alpha"] = alpha;
    return blas_bmm(a, b, alpha);
  }
  // the gradients are batched products again, through this function: its backward is differentiable too
  static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx,
                                                 torch::autograd::variable_list grads) {
    const auto saved = ctx->get_saved_variables();
    const double alpha = ctx->saved_data["alpha"].toDouble();
    const auto& g = grads[0];  // (N, m, n)
    torch::Tensor ga, gb;
    if (ctx->needs_input_grad(0)) ga = batched_matmul(g, saved[1].transpose(1, 2), alpha);  // (N, m, k)
    if (ctx->needs_input_grad(1)) gb = batched_matmul(saved[0].transpose(1, 2), g, alpha);  // (N, k, n)
    return {ga, gb, torch::Tensor()};
  }
};

}  // namespace

torch::Tensor batched_matmul(const torch::Tensor& a, const torch::Tensor& b, double alpha) {
  OMLA_CHECK(a.dim() == 3 && b.dim() == 3 && a.size(0) == b.size(0) && a.size(2) == b.size(1), "batched_matmul",
             "needs (N, m, k) and (N, k, n), got " << a.sizes() << " and " << b.sizes());
  if (!a.device().is_cpu() || !b.device().is_cpu() || a.scalar_type() != torch::kFloat ||
      b.scalar_type() != torch::kFloat) {
    auto y = torch::bmm(a, b);
    return alpha == 1.0 ? y : y * alpha;
  }
  return BatchedMatmulFunction::apply(a, b, alpha);
}

}  // namespace omla::model
