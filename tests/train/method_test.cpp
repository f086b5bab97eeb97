#include "train/method.h"

#include <gtest/gtest.h>

#include "core/check.h"
#include "tests/expect_error.h"
#include "tests/train/train_test_util.h"
#include "train/adapt_run.h"

namespace omla::train {

using namespace testing;

namespace {

// A method defined only here: it trains the whole policy like SeqFT and adds the first window of its own
// task's batch again to every batch (a toy "anchor" scheme), and counts what the loop asked of it.
struct ToyCalls {
  int prepared = 0, tasks_started = 0, steps = 0;
};
ToyCalls toy_calls;

class ToyMethod : public Method {
 public:
  using Method::Method;
  void prepare(AdaptRun&) override { ++toy_calls.prepared; }
  void start_finetune(AdaptRun&, int64_t) override { ++toy_calls.tasks_started; }
  void add_to_batch(AdaptRun&, int64_t, int64_t, std::vector<formats::Window>& batch) override {
    ++toy_calls.steps;
    if (!batch.empty()) batch.push_back(batch.front());
  }
};

}  // namespace

TEST(Method, AMethodRegisteredOutsideTrainRunsThroughTheLoopByItsHooks) {
  // the one registration line a new method needs (once per process)
  static const bool registered = (register_method({"toy", "Toy", false, false, true}, make_factory<ToyMethod>()), true);
  ASSERT_TRUE(registered);
  EXPECT_TRUE(find_method("toy").reports_bwt);  // its traits joined the torch-free registry too
  TinyRun run("toy_method");
  auto o = run.options("toy", "toy");
  toy_calls = {};
  auto r = adapt(o);
  EXPECT_EQ(r.tasks_done, (std::vector<int64_t>{2, 3}));
  EXPECT_EQ(toy_calls.prepared, 1);
  EXPECT_EQ(toy_calls.tasks_started, 2);
  EXPECT_EQ(toy_calls.steps, r.steps);  // asked once per fine-tuning step, no meta phase
  EXPECT_GT(r.steps, 0);
  RunLayout L(o.out);
  for (int64_t t : {2, 3}) EXPECT_NO_THROW(model::Policy::load(L.final_file(t))) << "task " << t;  // the whole policy
  EXPECT_FALSE(path_exists(L.meta_init_file(2)));
  EXPECT_EQ(nlohmann::json::parse(read_text_file(L.run_json()))["writes_adapters"], false);
}

TEST(Method, EveryRegisteredMethodHasABehaviourAndTheOnesWithoutHooksOnlyFineTune) {
  for (const auto& name : method_names()) {
    auto m = make_method(name);
    EXPECT_EQ(m->spec().name, name);
    EXPECT_EQ(m->trains_adapters(), find_method(name).adapters) << name;
    EXPECT_EQ(m->measures_forgetting(), find_method(name).reports_bwt) << name;
    EXPECT_EQ(std::string(m->first_phase()), find_method(name).meta_learns ? "meta" : "finetune") << name;
  }
  test::expect_error([] { make_method("maml", "--method"); }, "--method", "unknown method 'maml'");
  test::expect_error(
      [] {
        register_method({"er", "ER again", false, false, true}, make_factory<Method>());
      },
      "er", "already registered");
}

}  // namespace omla::train
