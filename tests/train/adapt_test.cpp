#include <gtest/gtest.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <fstream>
#include <map>
#include <thread>

#include "core/check.h"
#include "core/methods.h"
#include "core/sha256.h"
#include "model/checkpoint.h"
#include "tests/expect_error.h"
#include "tests/train/train_test_util.h"
#include "train/loop.h"

namespace omla::train {

using namespace testing;

namespace {

int64_t count_lines(const std::string& path) {
  std::ifstream f(path);
  int64_t n = 0;
  std::string line;
  while (std::getline(f, line)) {
    EXPECT_NO_THROW(nlohmann::json::parse(line)) << line;
    ++n;
  }
  return n;
}

std::string omla_binary() { return std::string(OMLA_BINARY_DIR) + "/omla"; }

// argv for `omla adapt` with every setting that changes results
std::vector<std::string> adapt_args(const AdaptOptions& o) {
  auto join = [](std::vector<std::string>& a, const char* flag, const std::vector<int64_t>& v) {
    a.push_back(flag);
    for (auto x : v) a.push_back(std::to_string(x + 1));  // the command line numbers tasks from 1
  };
  std::vector<std::string> a = {omla_binary(), "-q",     "adapt", "--method", o.method, "--store",
                                o.store,       "--base", o.base,  "--out",    o.out};
  join(a, "--tasks", o.tasks);
  join(a, "--pretrain-tasks", o.pretrain_tasks);
  for (auto& kv :
       std::vector<std::pair<std::string, std::string>>{{"--demos", std::to_string(o.demos)},
                                                        {"--epochs", std::to_string(o.epochs)},
                                                        {"--save-every", std::to_string(o.save_every)},
                                                        {"--batch", std::to_string(o.optim.batch)},
                                                        {"--rank", std::to_string(o.lora.rank())},
                                                        {"--alpha", std::to_string(o.lora.alpha())},
                                                        {"--meta-iters", std::to_string(o.meta.iterations)},
                                                        {"--meta-batch", std::to_string(o.meta.meta_batch)},
                                                        {"--inner-lr", std::to_string(o.meta.inner_lr)},
                                                        {"--threads", "1"},
                                                        {"--meta-threads", std::to_string(o.meta.threads)},
                                                        {"--seed", std::to_string(o.run.seed)},
                                                        {"--checkpoint-every", std::to_string(o.run.checkpoint_every)},
                                                        {"--log-every", std::to_string(o.run.log_every)}}) {
    a.push_back(kv.first);
    a.push_back(kv.second);
  }
  return a;
}

pid_t spawn(const std::vector<std::string>& args, const std::vector<std::string>& env_extra = {}) {
  pid_t pid = fork();
  if (pid == 0) {
    std::vector<char*> argv;
    for (auto& s : args) argv.push_back(const_cast<char*>(s.c_str()));
    argv.push_back(nullptr);
    for (auto& e : env_extra) putenv(const_cast<char*>(e.c_str()));
    setenv("OMP_NUM_THREADS", "1", 1);
    execv(argv[0], argv.data());
    _exit(127);
  }
  return pid;
}

int wait_for(pid_t pid) {
  int status = 0;
  waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

int free_port() {
  int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = 0;
  bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a);
  socklen_t len = sizeof a;
  getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  int port = ntohs(a.sin_port);
  close(fd);
  return port;
}

torch::Tensor adapter_flat(const model::Policy& base, const std::string& path) {
  auto a = base.load_adapter(path);
  std::vector<torch::Tensor> parts;
  for (auto& t : a.params()) parts.push_back(t.detach().reshape({-1}));
  return torch::cat(parts);
}

}  // namespace

TEST(Adapt, LoraAndOmlaWriteTheirFilesAndLeaveTheBase) {
  TinyRun run("adapters");
  auto base_before = bytes(run.base);
  auto base = model::Policy::load(run.base);
  for (std::string method : {"lora", "omla"}) {
    auto o = run.options(method, method);
    auto r = adapt(o);
    EXPECT_EQ(r.tasks_done, (std::vector<int64_t>{2, 3}));
    EXPECT_FALSE(r.stopped);
    RunLayout L(o.out);
    for (int64_t t : {2, 3}) {
      for (int64_t e : {1, 2}) EXPECT_TRUE(path_exists(L.epoch_file(t, e, true))) << L.epoch_file(t, e, true);
      auto a = base.load_adapter(L.final_file(t));  // checks it was made for this base
      EXPECT_EQ(a.note, formats::EpisodeStore::open(run.store)->tasks()[size_t(t)]);
      EXPECT_EQ(bytes(L.final_file(t)), bytes(L.epoch_file(t, 2, true)));
      EXPECT_EQ(path_exists(L.meta_init_file(t)), method == "omla");
      // trained: no longer the zero-B adapter
      EXPECT_GT(adapter_flat(base, L.final_file(t)).abs().sum().item<double>(), 0);
    }
    auto rj = nlohmann::json::parse(read_text_file(L.run_json()));
    EXPECT_EQ(rj["method"], method);
    EXPECT_EQ(rj["base_checksum"], base.checksum());
    EXPECT_EQ(rj["tasks_done"], nlohmann::json({2, 3}));
    EXPECT_FALSE(std::string(rj["omla_version"]).empty());
    EXPECT_GT(count_lines(L.metrics()), 4);
    auto first = nlohmann::json::parse(read_text_file(L.metrics()).substr(0, read_text_file(L.metrics()).find('\n')));
    EXPECT_TRUE(first.contains(method == "omla" ? "meta_loss" : "loss"));
    EXPECT_TRUE(first.contains("grad_norm") && first.contains("lr") && first.contains("samples_per_s"));
  }
  EXPECT_EQ(bytes(run.base), base_before);
  EXPECT_EQ(model::Policy::load(run.base).checksum(), base.checksum());
  // OMLA's meta-learned init differs from LoRA's fresh adapter: the fine-tuned results differ
  EXPECT_FALSE(torch::equal(adapter_flat(base, RunLayout(run.dir.path("lora")).final_file(2)),
                            adapter_flat(base, RunLayout(run.dir.path("omla")).final_file(2))));
  // a finished run run again does nothing and changes nothing
  auto o = run.options("lora", "lora");
  auto final_bytes = bytes(RunLayout(o.out).final_file(3));
  auto again = adapt(o);
  EXPECT_EQ(again.steps, 0);
  EXPECT_EQ(bytes(RunLayout(o.out).final_file(3)), final_bytes);
}

TEST(Adapt, ErAndSeqftTrainTheWholeSequencePart) {
  TinyRun run("whole");
  auto base = model::Policy::load(run.base);
  for (std::string method : {"er", "seqft"}) {
    auto o = run.options(method, method);
    adapt(o);
    RunLayout L(o.out);
    auto m2 = model::Policy::load(L.final_file(2)), m3 = model::Policy::load(L.final_file(3));
    EXPECT_TRUE(path_exists(L.epoch_file(2, 1, false)));
    EXPECT_NE(m2.checksum(), base.checksum());
    EXPECT_NE(m3.checksum(), m2.checksum());
    // the frozen per-frame part is unchanged (sequence scope)
    auto fs = model::module_state(*m3.frame(), ""), fb = model::module_state(*base.frame(), "");
    for (size_t i = 0; i < fs.size(); ++i) EXPECT_TRUE(torch::equal(fs[i].second, fb[i].second)) << fs[i].first;
  }
  // the whole policy from images (--scope all) runs too, and changes the per-frame part
  auto o = run.options("seqft", "seqft_all");
  o.scope = "all";
  o.tasks = {2};
  o.epochs = 1;
  adapt(o);
  auto m = model::Policy::load(RunLayout(o.out).final_file(2));
  auto fs = model::module_state(*m.frame(), ""), fb = model::module_state(*base.frame(), "");
  bool changed = false;
  for (size_t i = 0; i < fs.size(); ++i) changed |= !torch::equal(fs[i].second, fb[i].second);
  EXPECT_TRUE(changed);
}

// LoRA and OMLA from images (--scope all): the adapters also cover the per-frame part's FiLM generators and
// visual outputs, which train (OMLA meta-learns only the sequence slots, from the cache); the base never changes.
TEST(Adapt, AdaptersFromImagesAlsoAdaptThePerFrameFilmAndVisualOutputs) {
  TinyRun run("frame_adapters");
  run.config = model::PolicyConfig::make("small", model::Encoder::A1);
  const std::string base_path = run.dir.path("a1.safetensors");
  run.add_base(base_path, 0.0, 11);
  auto base = model::Policy::load(base_path);
  const auto base_before = bytes(base_path);
  for (std::string method : {"lora", "omla"}) {
    auto o = run.options(method, method + "_all");
    o.base = base_path;
    o.scope = "all";
    o.tasks = {2};
    o.epochs = 1;
    adapt(o);
    RunLayout L(o.out);
    auto a = base.load_adapter(L.final_file(2));
    ASSERT_TRUE(a.adapts_frame()) << method;
    double frame_b = 0, seq_b = 0;
    for (size_t i = 0; i < a.slot_names().size(); ++i)
      (a.slot_names()[i].rfind("frame.", 0) == 0 ? frame_b : seq_b) += a.params()[2 * i + 1].abs().sum().item<double>();
    EXPECT_GT(frame_b, 0) << method;  // the visual slots trained
    EXPECT_GT(seq_b, 0) << method;
    if (method == "omla") {
      // the meta-learned init moved the sequence slots only: the per-frame ones start at the base
      auto init = base.load_adapter(L.meta_init_file(2));
      double init_frame = 0, init_seq = 0;
      for (size_t i = 0; i < init.slot_names().size(); ++i)
        (init.slot_names()[i].rfind("frame.", 0) == 0 ? init_frame : init_seq) +=
            init.params()[2 * i + 1].abs().sum().item<double>();
      EXPECT_EQ(init_frame, 0);
      EXPECT_GT(init_seq, 0);
    }
  }
  EXPECT_EQ(bytes(base_path), base_before);
  // per-frame targets from the cache, and a grasp-point loss without the base's head, are errors that say so
  auto o = run.options("lora", "lora_bad");
  o.base = base_path;
  o.lora = model::LoraOptions().rank(4).targets({"q", "film"});
  EXPECT_THROW(adapt(o), Error);
  o.lora = model::LoraOptions().rank(4);
  o.scope = "all";
  o.goal_loss = 1;
  try {
    adapt(o);
    ADD_FAILURE() << "a grasp-point loss on a base without its head ran";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("grasp-point head"), std::string::npos) << e.what();
  }
  // from images, one camera column for each of the base's cameras
  o.goal_loss = 0;
  o.cameras.resize(1);
  try {
    adapt(o);
    ADD_FAILURE() << "adapting a two-camera base from one camera column ran";
  } catch (const Error& e) {
    EXPECT_EQ(e.subject(), "--cameras");
    EXPECT_NE(std::string(e.what()).find("takes 2 camera columns"), std::string::npos) << e.what();
  }
}

// The checksum of what a run trained for a task: its adapter's tensors, or the whole policy's.
std::string trained_checksum(const TinyRun& run, const AdaptOptions& o, int64_t task) {
  const std::string path = RunLayout(o.out).final_file(task);
  auto base = model::Policy::load(run.base);
  if (!find_method(o.method).adapters) return model::tensors_checksum(model::Policy::load(path).state());
  auto flat = adapter_flat(base, path).contiguous();  // (adapter parameters,)
  return sha256_hex(flat.data_ptr(), size_t(flat.numel()) * flat.element_size());
}

TEST(Adapt, EveryMethodTrainsTheSameTensorsForTheSameSeed) {
  // the checksums are printed so that two builds (before and after a change of the loop) can be compared
  TinyRun run("method_determinism");
  for (const auto& method : method_names()) {
    auto a = run.options(method, method + "_a"), b = run.options(method, method + "_b");
    a.tasks = b.tasks = {2};
    adapt(a);
    adapt(b);
    const std::string sum = trained_checksum(run, a, 2);
    EXPECT_EQ(sum, trained_checksum(run, b, 2)) << method;
    std::printf("trained checksum %s: %s\n", method.c_str(), sum.c_str());
  }
}

TEST(Adapt, DeterministicForASeed) {
  TinyRun run("determinism");
  for (std::string method : {"omla", "er"}) {
    auto a = run.options(method, method + "_a"), b = run.options(method, method + "_b");
    a.tasks = b.tasks = {2};
    adapt(a);
    adapt(b);
    EXPECT_EQ(bytes(RunLayout(a.out).final_file(2)), bytes(RunLayout(b.out).final_file(2))) << method;
    auto c = run.options(method, method + "_c");
    c.tasks = {2};
    c.run.seed = 1;
    adapt(c);
    EXPECT_NE(bytes(RunLayout(a.out).final_file(2)), bytes(RunLayout(c.out).final_file(2))) << method;
  }
}

TEST(Adapt, StoppedAndResumedEqualsUninterrupted) {
  TinyRun run("resume");
  for (std::string method : {"omla", "er"}) {
    auto full = run.options(method, method + "_full");
    adapt(full);
    auto o = run.options(method, method + "_resumed");
    // stop at several points: inside the meta phase, between checkpoints, inside fine-tuning, the next task
    int64_t total = 0;
    for (int64_t stop : {4, 5, 1, 7, 2}) {
      o.run.stop_after_steps = stop;
      auto r = adapt(o);
      total += r.steps;
      if (!r.stopped) break;
    }
    o.run.stop_after_steps = -1;
    adapt(o);
    RunLayout F(full.out), R(o.out);
    for (int64_t t : {2, 3}) EXPECT_EQ(bytes(F.final_file(t)), bytes(R.final_file(t))) << method << " task " << t;
    EXPECT_EQ(bytes(F.epoch_file(2, 1, method != "er")), bytes(R.epoch_file(2, 1, method != "er")));
    // the metrics log holds each step once
    EXPECT_EQ(count_lines(F.metrics()), count_lines(R.metrics())) << method;
  }
}

TEST(Adapt, KilledAndResumedEqualsUninterrupted) {
  if (!path_exists(omla_binary())) GTEST_SKIP() << "build the omla binary for this test";
  TinyRun run("kill");
  auto full = run.options("omla", "full");
  full.tasks = {2};
  full.meta.iterations = 40;
  full.epochs = 3;
  full.run.checkpoint_every = 5;
  adapt(full);
  auto o = full;
  o.out = run.dir.path("killed");
  RunLayout L(o.out);
  for (int kills = 0; kills < 2; ++kills) {
    pid_t pid = spawn(adapt_args(o));
    auto t0 = std::chrono::steady_clock::now();
    // kill -9 some time after a checkpoint appeared (or after a while)
    while (!path_exists(L.state_file()) && std::chrono::steady_clock::now() - t0 < std::chrono::seconds(20))
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    std::this_thread::sleep_for(std::chrono::milliseconds(150 * (kills + 1)));
    kill(pid, SIGKILL);
    wait_for(pid);
  }
  ASSERT_EQ(wait_for(spawn(adapt_args(o))), 0);
  EXPECT_EQ(bytes(RunLayout(full.out).final_file(2)), bytes(L.final_file(2)));
  EXPECT_EQ(count_lines(RunLayout(full.out).metrics()), count_lines(L.metrics()));
}

// --ema: a task's epoch files and its end hold the moving average of its fine-tuning's weights, and a run stopped
// inside fine-tuning resumes to the same files
TEST(Adapt, EpochFilesHoldTheWeightsMovingAverageAndResumeExactly) {
  TinyRun run("ema");
  // ER with one step an epoch: the plain run's epoch files are its live weights after every step, from the base
  auto plain = run.options("er", "er_plain");
  plain.tasks = {2};
  plain.epochs = 4;
  plain.optim.batch = 64;
  auto averaged = plain;
  averaged.out = run.dir.path("er_ema");
  averaged.optim.ema = 0.15;
  adapt(plain);
  adapt(averaged);
  RunLayout P(plain.out), A(averaged.out);
  std::map<std::string, torch::Tensor> expect;
  for (auto& [name, t] : model::Policy::load(run.base).state()) expect[name] = t.clone();
  for (int64_t step = 0; step < plain.epochs; ++step) {
    ASSERT_TRUE(path_exists(P.epoch_file(2, step + 1, false))) << "one step an epoch";
    const double d = std::min(averaged.optim.ema, double(1 + step) / double(10 + step));
    for (auto& [name, t] : model::Policy::load(P.epoch_file(2, step + 1, false)).state())
      if (t.is_floating_point()) expect[name] = d * expect[name] + (1 - d) * t;
    for (auto& [name, t] : model::Policy::load(A.epoch_file(2, step + 1, false)).state())
      if (t.is_floating_point())
        EXPECT_TRUE(torch::allclose(t, expect[name], 1e-5, 1e-6)) << name << " after step " << step + 1;
  }
  EXPECT_NE(bytes(P.final_file(2)), bytes(A.final_file(2)));
  EXPECT_EQ(bytes(A.final_file(2)), bytes(A.epoch_file(2, 4, false)));
  // the adapters' average and the whole model's, stopped inside fine-tuning and resumed
  for (std::string method : {"lora", "er"}) {
    auto full = run.options(method, method + "_ema_full");
    full.optim.ema = 0.5;
    adapt(full);
    auto unaveraged = run.options(method, method + "_ema_plain");
    adapt(unaveraged);
    auto o = run.options(method, method + "_ema_resumed");
    o.optim.ema = 0.5;
    for (int64_t stop : {1, 2, 3}) {
      o.run.stop_after_steps = stop;
      if (!adapt(o).stopped) break;
    }
    o.run.stop_after_steps = -1;
    adapt(o);
    RunLayout F(full.out), R(o.out), L(unaveraged.out);
    for (int64_t t : {2, 3}) {
      EXPECT_EQ(bytes(F.final_file(t)), bytes(R.final_file(t))) << method << " task " << t;
      EXPECT_NE(bytes(F.final_file(t)), bytes(L.final_file(t))) << method << " task " << t;
    }
  }
  auto bad = plain;
  bad.optim.ema = 1;
  omla::test::expect_error([&] { adapt(bad); }, "--ema", "below 1");
}

TEST(Adapt, NanOrExplosionStopsTheRunNamingTheStep) {
  TinyRun run("nan");
  auto o = run.options("lora", "lora");
  o.run.inject_nan_at_step = 3;
  try {
    adapt(o);
    ADD_FAILURE() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(e.message().find("task 3 fine-tune step 3"), std::string::npos) << e.message();
    EXPECT_NE(e.message().find("loss is nan"), std::string::npos) << e.message();
  }
  auto m = run.options("omla", "omla");
  m.run.inject_nan_at_step = 2;
  try {
    adapt(m);
    ADD_FAILURE() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(e.message().find("task 3 meta step 2"), std::string::npos) << e.message();
  }
  auto x = run.options("seqft", "explode");
  x.run.explode_grad_norm = 1e-9;  // every gradient counts as exploding
  try {
    adapt(x);
    ADD_FAILURE() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(e.message().find("task 3 fine-tune step 0"), std::string::npos) << e.message();
    EXPECT_NE(e.message().find("gradient norm"), std::string::npos) << e.message();
  }
}

TEST(Adapt, TwoGlooProcessesEqualOneProcess) {
  if (!path_exists(omla_binary())) GTEST_SKIP() << "build the omla binary for this test";
  TinyRun run("gloo", /*dropout*/ 0.0);
  auto one = run.options("omla", "one");
  one.tasks = {2};
  one.meta.iterations = 4;
  adapt(one);
  auto two = one;
  two.out = run.dir.path("two");
  std::string port = "MASTER_PORT=" + std::to_string(free_port());
  std::vector<pid_t> pids;
  for (int r = 0; r < 2; ++r)
    pids.push_back(
        spawn(adapt_args(two), {"MASTER_ADDR=127.0.0.1", port, "WORLD_SIZE=2", "RANK=" + std::to_string(r)}));
  for (auto p : pids) EXPECT_EQ(wait_for(p), 0);
  auto base = model::Policy::load(run.base);
  for (auto f : {&RunLayout::meta_init_file, &RunLayout::final_file}) {
    auto a = adapter_flat(base, (RunLayout(one.out).*f)(2)), b = adapter_flat(base, (RunLayout(two.out).*f)(2));
    EXPECT_TRUE(torch::allclose(a, b, 1e-4, 1e-6))
        << (a - b).abs().max().item<double>() << " of " << a.abs().max().item<double>() << " at "
        << (a - b).abs().argmax().item<int64_t>() << " / " << a.numel();
    EXPECT_GT(a.abs().sum().item<double>(), 0);
  }
}

}  // namespace omla::train
