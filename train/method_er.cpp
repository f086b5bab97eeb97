// ER (experience replay): each fine-tuning batch adds replay_batch windows drawn from a buffer of the first
// replay_windows windows of every earlier task.
#include "train/adapt_run.h"

namespace omla::train {

namespace {

class ErMethod : public Method {
 public:
  using Method::Method;
  void start_finetune(AdaptRun& r, int64_t /*task*/) override {
    replay_ = replay_buffer(*r.store_, r.D_, r.base_->config().history, r.o_.replay_windows);
  }
  void add_to_batch(AdaptRun& r, int64_t task, int64_t step, std::vector<formats::Window>& batch) override {
    if (replay_.empty()) return;
    Rng rng(r.o_.run.seed, stream_id(Stream::kReplayDraw, {uint64_t(task), uint64_t(step)}));
    for (int i = 0; i < r.o_.replay_batch; ++i) batch.push_back(replay_[rng.below(replay_.size())]);
  }

 private:
  std::vector<formats::Window> replay_;  // the earlier tasks' windows of the task being fine-tuned
};

}  // namespace

MethodFactory er_method() { return make_factory<ErMethod>(); }

}  // namespace omla::train
