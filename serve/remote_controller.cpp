#include "serve/remote_controller.h"

#include "core/check.h"
#include "eval/policy_inputs.h"
#include "serve/msgpack_numpy.h"
#include "serve/observation.h"
#include "serve/policy_client.h"
#include "sim/env.h"

namespace omla::serve {

namespace {

class RemoteController : public eval::Controller {
 public:
  RemoteController(const std::string& url, const std::string& api_key, const eval::RolloutOptions& o,
                   RemoteUsage* usage)
      : client_(url, api_key), usage_(usage) {
    const auto& meta = client_.metadata();
    const auto policy = meta.value("policy", nlohmann::json::object());
    OMLA_CHECK(
        policy.value("cameras", 0) == 2, url,
        "closed-loop evaluation drives the two sim cameras; the server's policy has " << policy.value("cameras", 0));
    // the state the simulator gives for the server's proprio columns (a server without the keys reads the default)
    state_keys_ = policy.value("state_keys", default_proprio_keys());
    state_dim_ = policy.value("state_dim", 0);
    const size_t sim_dim = eval::sim_proprio(sim::Observation(), state_keys_).size();
    OMLA_CHECK(state_dim_ >= 1 && size_t(state_dim_) == sim_dim, url,
               "the server's policy reads a state of " << state_dim_ << " values; its columns give " << sim_dim
                                                       << " in the simulator");
    OMLA_CHECK(meta.value("mode", false) == !o.sample, "--mode",
               "the server at " << url
                                << (meta.value("mode", false)
                                        ? " takes the GMM's mode: add --mode here"
                                        : " samples the GMM: start it with --mode, or drop --mode here"));
    auto text = meta.value("text_encoder", nlohmann::json::object());
    OMLA_CHECK(text.value("kind", "") == o.text.kind && text.value("seed", uint64_t(0)) == o.text.seed &&
                   text.value("path", "") == o.text.path,
               "--text-encoder",
               "the server embeds prompts with " << text.dump() << ", this evaluation with " << o.text.to_json().dump()
                                                 << ": give both the same text encoder flags");
    keys_ = meta.value("keys", KeyMap().to_json());
  }

  void start_episode(const std::string& instruction, uint64_t seed, uint64_t stream) override {
    prompt_ = instruction;
    seed_ = seed;
    stream_ = stream;
    fresh_ = true;
  }

  std::vector<double> act(const sim::Observation& obs) override {
    auto state = eval::sim_proprio(obs, state_keys_);
    const std::vector<int64_t> image_shape = {obs.height, obs.width, 3};
    MessageWriter w;
    w.map(fresh_ ? 7 : 4);
    w.key(keys_.value("image", "observation/image"))
        .ndarray("|u1", image_shape, obs.agentview_rgb.data(), obs.agentview_rgb.size());
    w.key(keys_.value("wrist_image", "observation/wrist_image"))
        .ndarray("|u1", image_shape, obs.eye_in_hand_rgb.data(), obs.eye_in_hand_rgb.size());
    w.key(keys_.value("state", "observation/state")).ndarray("<f4", {state_dim_}, state.data(), state.size() * 4);
    w.key(keys_.value("prompt", "prompt")).str(prompt_);
    if (fresh_) {
      w.key(keys_.value("reset", "reset")).boolean(true);
      w.key(keys_.value("seed", "seed"));
      w.json(nlohmann::json(seed_));
      w.key(keys_.value("seed_stream", "seed_stream"));
      w.json(nlohmann::json(stream_));
    }
    fresh_ = false;
    ActionReply reply = parse_reply(client_.request(w.take()));
    OMLA_CHECK(reply.horizon >= 1, "reply", "no action in the server's reply");
    if (usage_) {
      std::lock_guard<std::mutex> lock(usage_->mutex);
      usage_->adapters.insert(reply.adapter);
      usage_->requests++;
      usage_->infer_ms += reply.infer_ms;
    }
    // the first action of the chunk (a single-step policy sends one)
    return std::vector<double>(reply.actions.begin(), reply.actions.begin() + reply.action_dim);
  }

 private:
  PolicyClient client_;
  RemoteUsage* usage_;
  nlohmann::json keys_;
  int64_t state_dim_ = 9;
  std::vector<std::string> state_keys_;  // the server's proprio columns
  std::string prompt_;
  uint64_t seed_ = 0, stream_ = 0;
  bool fresh_ = true;
};

}  // namespace

eval::ControllerFactory remote_controllers(const std::string& url, const std::string& api_key,
                                           const eval::RolloutOptions& options, RemoteUsage* usage) {
  return [=]() -> std::unique_ptr<eval::Controller> {
    return std::make_unique<RemoteController>(url, api_key, options, usage);
  };
}

}  // namespace omla::serve
