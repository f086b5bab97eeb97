#include "eval/metrics.h"

#include <algorithm>
#include <numeric>

#include "core/check.h"

namespace omla::eval {

namespace {
double mean(const std::vector<double>& v, size_t from = 0) {
  if (v.size() <= from) return 0.0;
  return std::accumulate(v.begin() + long(from), v.end(), 0.0) / double(v.size() - from);
}
}  // namespace

nlohmann::json SuccessRecord::to_json() const {
  return {{"tasks", tasks}, {"epochs", epochs}, {"curve", curve}, {"kept", kept}};
}

SuccessRecord SuccessRecord::from_json(const nlohmann::json& j) {
  SuccessRecord r;
  r.tasks = j.at("tasks").get<std::vector<int>>();
  r.epochs = j.at("epochs").get<std::vector<std::vector<int>>>();
  r.curve = j.at("curve").get<std::vector<std::vector<double>>>();
  r.kept = j.at("kept").get<std::vector<std::vector<double>>>();
  return r;
}

nlohmann::json TransferMetrics::to_json() const {
  return {{"fwt", fwt},
          {"bwt", bwt},
          {"fwt_mean", fwt_mean},
          {"bwt_mean", bwt_mean},
          {"libero_fwt", libero_fwt},
          {"nbt", nbt},
          {"auc", auc},
          {"libero_fwt_mean", libero_fwt_mean},
          {"nbt_mean", nbt_mean},
          {"auc_mean", auc_mean}};
}

TransferMetrics compute_metrics(const SuccessRecord& r) {
  const size_t K = r.tasks.size();
  OMLA_CHECK(r.curve.size() == K && r.epochs.size() == K && r.kept.size() == K, "success record",
             "tasks, epochs, curve and kept must have one entry per adaptation task");
  for (size_t k = 0; k < K; ++k) {
    OMLA_CHECK(!r.curve[k].empty() && r.curve[k].size() == r.epochs[k].size(), "success record",
               "task " << r.tasks[k] + 1 << " has no evaluated checkpoint (or epochs and curve disagree)");
    OMLA_CHECK(r.kept[k].size() >= k + 1, "success record",
               "kept[" << k << "] needs the success of tasks 1.." << k + 1);
  }
  TransferMetrics m;
  m.fwt.resize(K);
  m.bwt.assign(K, 0.0);
  m.libero_fwt.resize(K);
  m.nbt.assign(K, 0.0);
  m.auc.resize(K);
  for (size_t k = 0; k < K; ++k) {
    const auto& c = r.curve[k];
    size_t best = size_t(std::max_element(c.begin(), c.end()) - c.begin());
    m.fwt[k] = c[best];
    double held = 0;
    for (size_t e = 0; e < c.size(); ++e) held += e <= best ? c[e] : c[best];
    m.libero_fwt[k] = held / double(c.size());
  }
  for (size_t k = 1; k < K; ++k) {
    double s = 0;
    for (size_t i = 0; i < k; ++i) s += r.kept[k][i] - m.fwt[i];
    m.bwt[k] = s / double(k);
  }
  for (size_t k = 0; k < K; ++k) {
    double drop = 0, later = 0;
    for (size_t t = k + 1; t < K; ++t) {
      drop += r.kept[k][k] - r.kept[t][k];
      later += r.kept[t][k];
    }
    m.nbt[k] = k + 1 < K ? drop / double(K - k - 1) : 0.0;
    m.auc[k] = (m.libero_fwt[k] + later) / double(K - k);
  }
  m.fwt_mean = mean(m.fwt);
  m.bwt_mean = mean(m.bwt, 1);
  m.libero_fwt_mean = mean(m.libero_fwt);
  m.nbt_mean = K > 1 ? std::accumulate(m.nbt.begin(), m.nbt.end() - 1, 0.0) / double(K - 1) : 0.0;
  m.auc_mean = mean(m.auc);
  return m;
}

TransferMetrics mean_metrics(const std::vector<TransferMetrics>& seeds) {
  OMLA_CHECK(!seeds.empty(), "metrics", "no seeds to average");
  TransferMetrics m = seeds[0];
  const double n = double(seeds.size());
  auto add = [&](std::vector<double>& into, const std::vector<double>& v) {
    OMLA_CHECK(into.size() == v.size(), "metrics", "seeds with " << into.size() << " and " << v.size() << " tasks");
    for (size_t k = 0; k < v.size(); ++k) into[k] += v[k];
  };
  for (size_t s = 1; s < seeds.size(); ++s) {
    const auto& x = seeds[s];
    add(m.fwt, x.fwt);
    add(m.bwt, x.bwt);
    add(m.libero_fwt, x.libero_fwt);
    add(m.nbt, x.nbt);
    add(m.auc, x.auc);
    m.fwt_mean += x.fwt_mean;
    m.bwt_mean += x.bwt_mean;
    m.libero_fwt_mean += x.libero_fwt_mean;
    m.nbt_mean += x.nbt_mean;
    m.auc_mean += x.auc_mean;
  }
  for (auto* v : {&m.fwt, &m.bwt, &m.libero_fwt, &m.nbt, &m.auc})
    for (auto& e : *v) e /= n;
  for (auto* e : {&m.fwt_mean, &m.bwt_mean, &m.libero_fwt_mean, &m.nbt_mean, &m.auc_mean}) *e /= n;
  return m;
}

}  // namespace omla::eval
