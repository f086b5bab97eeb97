#include "eval/continual.h"

#include <algorithm>
#include <filesystem>
#include <iostream>
#include <map>

#include "core/check.h"
#include "core/file_io.h"
#include "core/methods.h"
#include "core/run_layout.h"
#include "formats/episode_store.h"
#include "model/policy.h"
#include "sim/suite.h"

namespace omla::eval {

namespace fs = std::filesystem;

nlohmann::json ContinualEvalOptions::to_json() const {
  return {{"rollout", rollout.to_json()}, {"epochs", epochs}, {"device", device}};
}

nlohmann::json MethodResults::to_json() const {
  return {{"method", method},
          {"run_dir", run_dir},
          {"record", record.to_json()},
          {"metrics", metrics.to_json()},
          {"evaluations", evaluations}};
}

MethodResults MethodResults::from_json(const nlohmann::json& j) {
  MethodResults r;
  r.method = j.at("method").get<std::string>();
  r.run_dir = j.value("run_dir", std::string());
  r.record = SuccessRecord::from_json(j.at("record"));
  r.metrics = compute_metrics(r.record);
  r.evaluations = j.value("evaluations", nlohmann::json::array());
  return r;
}

int suite_task_of(const std::string& suite_name, const std::string& instruction) {
  const auto& suite = sim::get_suite(suite_name);
  for (auto& t : suite.tasks)
    if (t.instruction == instruction) return t.index;
  OMLA_FAIL("task", "\"" << instruction << "\" is not a task of the " << suite_name << " suite");
}

MethodResults evaluate_run(const std::string& run_dir, const ContinualEvalOptions& o) {
  RunLayout layout(run_dir);
  OMLA_CHECK(path_exists(layout.run_json()), layout.run_json(), "not a training run (no run.json)");
  auto run = nlohmann::json::parse(read_text_file(layout.run_json()), nullptr, false);
  OMLA_CHECK(run.is_object() && run.contains("method") && run.contains("tasks"), layout.run_json(),
             "run.json is malformed");
  MethodResults r;
  r.method = run["method"].get<std::string>();
  r.run_dir = run_dir;
  const bool adapters = find_method(r.method, layout.run_json()).adapters;
  auto tasks = run["tasks"].get<std::vector<int64_t>>();
  auto done = run.value("tasks_done", std::vector<int64_t>());
  OMLA_CHECK(done.size() == tasks.size(), layout.run_json(),
             "the run finished " << done.size() << " of its " << tasks.size()
                                 << " tasks; run `omla adapt` again to complete it");
  auto store = formats::EpisodeStore::open(run["store"].get<std::string>());
  auto device = model::parse_device(o.device);
  auto base = model::Policy::load(run["base"].get<std::string>(), device);
  OMLA_CHECK(base.checksum() == run.value("base_checksum", base.checksum()), run["base"].get<std::string>(),
             "the base changed since the run was trained (checksum differs from run.json)");
  RolloutOptions ro = o.rollout;
  if (run.contains("options") && run["options"].contains("text_encoder"))
    ro.text = model::TextEncoderOptions::from_json(run["options"]["text_encoder"]);

  // a policy for a checkpoint: base + adapter (merged) or the whole saved policy
  auto policy_of = [&](const std::string& file) {
    if (adapters) return base.merged(base.load_adapter(file));
    return model::Policy::load(file, device);
  };
  // a checkpoint is evaluated on a task once: evaluate_task is deterministic for its policy, task and options, so
  // an adapter kept for task j, on the same base, scenes and draws after every later task, gives the result it gave
  // (half of an adapter method's evaluations; ER's and SeqFT's policies change, so theirs all run)
  std::map<std::pair<std::string, int64_t>, nlohmann::json> evaluated;  // (checkpoint file, store task) -> to_json
  auto evaluate = [&](const std::string& file, int64_t store_task, int64_t epoch, const std::string& role) {
    int suite_task = suite_task_of(ro.suite, store->tasks()[size_t(store_task)]);
    auto it = evaluated.find({file, store_task});
    const bool again = it != evaluated.end();
    if (!again)
      it = evaluated.emplace(std::make_pair(file, store_task), evaluate_task(policy_of(file), suite_task, ro).to_json())
               .first;
    nlohmann::json e = it->second;
    const double success = e["success_rate"].get<double>();
    e["checkpoint"] = file;
    e["store_task"] = store_task;
    e["epoch"] = epoch;
    e["role"] = role;
    if (again) e["reused"] = true;  // the same checkpoint's result on this task, not run again
    r.evaluations.push_back(e);
    std::cerr << r.method << ": task " << suite_task + 1 << " " << role << " epoch " << epoch << ": success " << success
              << (again ? " (the same checkpoint as before: its result)" : "") << "\n";
    return success;
  };

  const size_t K = tasks.size();
  r.record.tasks.clear();
  std::vector<std::string> kept_file(K);
  std::vector<int64_t> kept_epoch(K);
  r.record.kept.assign(K, {});
  for (size_t k = 0; k < K; ++k) {
    r.record.tasks.push_back(suite_task_of(ro.suite, store->tasks()[size_t(tasks[k])]));
    auto files = layout.epoch_files(tasks[k], adapters);
    OMLA_CHECK(!files.empty(), layout.task_dir(tasks[k]), "no saved checkpoint for this task");
    std::vector<int> epochs;
    std::vector<double> curve;
    for (auto& [epoch, file] : files) {
      if (!o.epochs.empty() && std::find(o.epochs.begin(), o.epochs.end(), epoch) == o.epochs.end()) continue;
      epochs.push_back(int(epoch));
      curve.push_back(evaluate(file, tasks[k], epoch, "learning"));
    }
    OMLA_CHECK(!curve.empty(), layout.task_dir(tasks[k]), "none of the requested epochs was saved");
    // the kept model of task k is its best checkpoint (the earliest of equals)
    size_t best = size_t(std::max_element(curve.begin(), curve.end()) - curve.begin());
    kept_epoch[k] = epochs[best];
    kept_file[k] = files.at(epochs[best]);
    r.record.epochs.push_back(epochs);
    r.record.curve.push_back(curve);
    // the model kept after task k on every earlier task: for adapters, task j's own kept adapter on the
    // unchanged base (plug-and-play); for er / seqft, task k's kept policy
    for (size_t j = 0; j < k; ++j) {
      const std::string& file = adapters ? kept_file[j] : kept_file[k];
      r.record.kept[k].push_back(evaluate(file, tasks[j], adapters ? kept_epoch[j] : kept_epoch[k],
                                          "after task " + std::to_string(r.record.tasks[k] + 1)));
    }
    r.record.kept[k].push_back(curve[best]);
  }
  r.metrics = compute_metrics(r.record);
  return r;
}

}  // namespace omla::eval
