// Data-parallel training across processes with torch's c10d: Gloo (CPU tensors; CUDA gradients are
// staged through the CPU), started torchrun-style from MASTER_ADDR, MASTER_PORT, RANK, WORLD_SIZE.
#pragma once

#include <torch/torch.h>

#include <memory>
#include <string>
#include <vector>

namespace omla::train {

class Distributed {
 public:
  // Joins the group described by the environment; null when WORLD_SIZE is unset or 1.
  // Throws omla::Error naming the variable when the environment is incomplete or the rendezvous fails.
  static std::unique_ptr<Distributed> from_env();
  // Whether this process is rank 0 of the group the environment describes, or runs alone (no group joined):
  // the one process that owns a run folder's lock and settings.
  static bool lead_from_env();
  // Joins the group at addr:port (rank 0 serves the TCPStore there).
  Distributed(const std::string& addr, int port, int rank, int world);
  ~Distributed();

  int rank() const { return rank_; }
  int world() const { return world_; }
  // Sums every tensor across ranks, in place (one flat buffer, one allreduce).
  void allreduce_sum(const std::vector<torch::Tensor>& tensors);
  void barrier();

 private:
  struct State;
  std::unique_ptr<State> s_;
  int rank_ = 0, world_ = 1;
};

// The slice [begin, end) of n items that `rank` of `world` works on (contiguous, sizes differ by at most one).
std::pair<int64_t, int64_t> rank_slice(int64_t n, int rank, int world);

}  // namespace omla::train
