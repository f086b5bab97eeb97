// Dropout with cheap masks on the CPU: the transformers' attention, residual and feed-forward dropout.
#pragma once

#include <torch/torch.h>

namespace omla::model {

// x with each element zeroed with probability p and the rest scaled by 1 / (1 - p) (x itself when !train or
// p == 0). On the CPU the mask comes from a counter-based generator (splitmix64) keyed by one draw of torch's
// default CPU generator, so a torch seed gives the same masks; libtorch without MKL draws a double from
// mt19937 for every element instead (~30 ns each, a fifth of the small preset's fine-tuning step). Other
// devices and dtypes use torch::dropout. Differentiable in x (twice: the mask is a constant). p in [0, 1).
torch::Tensor dropout(const torch::Tensor& x, double p, bool train);

// While alive, the calling thread's dropout keys and training steps' seeding (seed_generator, below) use a CPU
// generator of its own instead of torch's default one, which every thread shares. Training runs that run at
// once in one process (`omla experiment`'s jobs) then each draw exactly what they would draw alone: a
// generator seeded with s gives the same keys as torch::manual_seed(s). Not nestable; threads the owner
// starts (meta threads) use the default generator.
class ThreadGeneratorScope {
 public:
  ThreadGeneratorScope();
  ~ThreadGeneratorScope();
  ThreadGeneratorScope(const ThreadGeneratorScope&) = delete;
  ThreadGeneratorScope& operator=(const ThreadGeneratorScope&) = delete;
};

// Seeds the generator dropout draws from on this thread: its own (ThreadGeneratorScope), else torch's default
// generator (torch::manual_seed).
void seed_generator(uint64_t seed);

}  // namespace omla::model
