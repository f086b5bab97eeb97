#include "train/distributed.h"

#include <cstdlib>
#include <torch/csrc/distributed/c10d/ProcessGroupGloo.hpp>
#include <torch/csrc/distributed/c10d/TCPStore.hpp>

#include "core/check.h"

namespace omla::train {

struct Distributed::State {
  c10::intrusive_ptr<c10d::TCPStore> store;
  c10::intrusive_ptr<c10d::ProcessGroupGloo> group;
};

namespace {
std::string env(const char* name) {
  const char* v = std::getenv(name);
  return v ? std::string(v) : std::string();
}
int env_int(const char* name) {
  std::string v = env(name);
  OMLA_CHECK(!v.empty(), name, "data-parallel training needs the environment variable " << name << " (torchrun-style)");
  try {
    return std::stoi(v);
  } catch (...) {
    OMLA_FAIL(name, "not an integer: '" << v << "'");
  }
}
}  // namespace

bool Distributed::lead_from_env() {
  std::string w = env("WORLD_SIZE");
  return w.empty() || w == "1" || env("RANK").empty() || env_int("RANK") == 0;
}

std::unique_ptr<Distributed> Distributed::from_env() {
  std::string w = env("WORLD_SIZE");
  if (w.empty() || w == "1") return nullptr;
  int world = env_int("WORLD_SIZE"), rank = env_int("RANK"), port = env_int("MASTER_PORT");
  std::string addr = env("MASTER_ADDR");
  OMLA_CHECK(!addr.empty(), "MASTER_ADDR", "data-parallel training needs MASTER_ADDR (torchrun-style)");
  OMLA_CHECK(rank >= 0 && rank < world, "RANK", "rank " << rank << " is not in [0, " << world << ")");
  return std::make_unique<Distributed>(addr, port, rank, world);
}

Distributed::Distributed(const std::string& addr, int port, int rank, int world)
    : s_(std::make_unique<State>()), rank_(rank), world_(world) {
  try {
    c10d::TCPStoreOptions so;
    so.port = uint16_t(port);
    so.isServer = rank == 0;
    so.numWorkers = size_t(world);
    so.waitWorkers = true;
    so.timeout = std::chrono::seconds(120);
    s_->store = c10::make_intrusive<c10d::TCPStore>(addr, so);
    auto options = c10d::ProcessGroupGloo::Options::create();
    options->devices.push_back(c10d::ProcessGroupGloo::createDeviceForHostname(addr));
    options->timeout = std::chrono::seconds(300);
    s_->group = c10::make_intrusive<c10d::ProcessGroupGloo>(s_->store, rank, world, options);
  } catch (const std::exception& e) {
    OMLA_FAIL("MASTER_ADDR", "c10d rendezvous at " << addr << ":" << port << " (rank " << rank << " of " << world
                                                   << ") failed: " << e.what());
  }
}

Distributed::~Distributed() = default;

void Distributed::allreduce_sum(const std::vector<torch::Tensor>& tensors) {
  if (tensors.empty()) return;
  std::vector<torch::Tensor> flat_parts;
  for (auto& t : tensors) flat_parts.push_back(t.detach().to(torch::kCPU).reshape({-1}));
  std::vector<at::Tensor> buf{torch::cat(flat_parts)};
  s_->group->allreduce(buf)->wait();
  int64_t off = 0;
  for (auto& t : tensors) {
    int64_t n = t.numel();
    torch::NoGradGuard g;
    t.copy_(buf[0].narrow(0, off, n).view(t.sizes()));
    off += n;
  }
}

void Distributed::barrier() { s_->group->barrier()->wait(); }

std::pair<int64_t, int64_t> rank_slice(int64_t n, int rank, int world) {
  int64_t begin = n * rank / world, end = n * (rank + 1) / world;
  return {begin, end};
}

}  // namespace omla::train
