// A continual-learning method's behaviour in `omla adapt`, an object the adaptation loop asks (faiss's
// Index and its factory): what it trains, what it does before each task and per fine-tuning step, and how its
// forgetting is measured. The torch-free traits (name, label, ...) are core/methods.h's MethodSpec.
//
// Adding a method: one file train/method_<name>.cpp with its class, and one line registering it (a built-in
// in train/method.cpp's table, which also adds its traits; or register_method() from elsewhere, as the tests do).
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <vector>

#include "core/methods.h"
#include "formats/window_sampler.h"

namespace omla::train {

class AdaptRun;  // the running adaptation a method acts on (train/adapt_run.h)

class Method {
 public:
  explicit Method(const MethodSpec& spec) : spec_(spec) {}
  virtual ~Method() = default;
  const MethodSpec& spec() const { return spec_; }

  // What it trains: a LoRA adapter per task on the frozen base, written per task (else the policy itself).
  bool trains_adapters() const { return spec_.adapters; }
  // How its forgetting is measured: true when it shares its weights across tasks, so BWT is a column of the
  // transfer table; per-task adapters do not forget.
  bool measures_forgetting() const { return spec_.reports_bwt; }

  // The phase a task starts with: "meta" when before_task trains (OMLA), else "finetune".
  virtual const char* first_phase() const { return "finetune"; }
  // Once, when the run's data is loaded (OMLA: its anchor sampler).
  virtual void prepare(AdaptRun&) {}
  // Before a task's fine-tuning, resumed at `start` (phase first_phase()); false when the run stopped in it.
  virtual bool before_task(AdaptRun&, int64_t /*task_index*/, int64_t /*task*/, int64_t /*start*/, bool /*load_opt*/) {
    return true;
  }
  // When a task's fine-tuning starts or resumes (ER: the replay buffer of the earlier tasks).
  virtual void start_finetune(AdaptRun&, int64_t /*task*/) {}
  // Windows a fine-tuning step adds to the task's batch (ER: replayed windows of earlier tasks).
  virtual void add_to_batch(AdaptRun&, int64_t /*task*/, int64_t /*step*/, std::vector<formats::Window>& /*batch*/) {}

 private:
  MethodSpec spec_;
};

using MethodFactory = std::function<std::unique_ptr<Method>(const MethodSpec& spec)>;

// The behaviour of the registered method of that name (the base Method, which only fine-tunes, when it has
// none of its own); throws omla::Error naming `subject` for an unknown one.
std::unique_ptr<Method> make_method(const std::string& name, const std::string& subject = "--method");

// Registers a method outside the built-in table: its traits (core/methods.h) and its behaviour. Throws for a
// name already registered.
void register_method(const MethodSpec& spec, MethodFactory factory);

// The factory of a method class: make_factory<ErMethod>().
template <class M>
MethodFactory make_factory() {
  return [](const MethodSpec& spec) { return std::unique_ptr<Method>(new M(spec)); };
}

}  // namespace omla::train
