// omla serve: the policy behind the openpi websocket protocol, with per-task adapters hot-swapped.
#include <csignal>
#include <iostream>

#include "model/policy.h"
#include "serve/policy_server.h"
#include "tools/cli.h"

OMLA_VERB(serve, 75) {
  auto* cmd =
      app.add_subcommand("serve", "serve the policy to robot clients over websocket (openpi protocol, docs/serve.md)");
  struct Args {
    std::string base, device = "cpu";
    std::vector<std::string> keys;
    omla::serve::ServeOptions serve;
  };
  auto a = std::make_shared<Args>();
  auto& o = a->serve;
  cmd->add_option("--base", a->base, "base policy checkpoint (loaded once)")->required();
  cmd->add_option("--adapters", o.adapters_dir,
                  "folder of adapters, watched: <name>.safetensors and task_<k>/final.safetensors");
  cmd->add_option("--adapter", o.adapter_file, "adapter used when neither a 'task' key nor the prompt picks one");
  cmd->add_option("--host", o.host, "address to listen on (loopback by default; 0.0.0.0 = every interface)");
  cmd->add_option("--port", o.port, "port to listen on (openpi's default 8000; 0 = any free port)")
      ->check(CLI::Range(0, 65535));
  cmd->add_option("--api-key", o.api_key, "refuse connections without 'Authorization: Api-Key <key>' (401)");
  cmd->add_option(
         "--keys", a->keys,
         "request keys: name=key for image, wrist_image, state, prompt, task, reset, seed, seed_stream "
         "(default: openpi's LIBERO names observation/image, observation/wrist_image, observation/state, prompt)")
      ->delimiter(',');
  cmd->add_flag("!--mode", o.sample, "act with the GMM's most likely mode's mean instead of sampling it");
  cmd->add_option("--seed", o.seed, "sampling: connection c draws from Rng(seed, c) until a request sends 'seed'");
  cmd->add_option("--workers", o.workers, "inference threads (0 = all cores)")->check(omla::cli::AtLeast(0));
  cmd->add_option("--torch-threads", o.torch_threads, "torch threads inside each inference")
      ->check(omla::cli::AtLeast(1));
  cmd->add_option("--max-clients", o.max_clients, "connections served at once; more get an error frame")
      ->check(omla::cli::AtLeast(1));
  cmd->add_option("--max-message-mb", o.max_message_mb, "frames above this size are refused from their header")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--poll", o.poll_s, "seconds between scans of the adapters folder")->check(CLI::PositiveNumber);
  cmd->add_option("--log-every", o.log_every_s, "seconds between rate/latency lines (0 = none)")
      ->check(omla::cli::AtLeast(0));
  cmd->add_option("--device", a->device, "cpu or cuda[:n]");
  cmd->add_option("--text-encoder", o.text.kind, "prompt embeddings: hashed or torchscript (as in training)");
  cmd->add_option("--text-encoder-path", o.text.path, "TorchScript text encoder file");
  cmd->add_option("--text-seed", o.text.seed, "seed of the hashed text encoder");
  omla::cli::add_config_flag(cmd);
  cmd->callback([a, cmd] {
    omla::cli::print_resolved_config(cmd);
    for (auto& k : a->keys) a->serve.keys.set(k);
    // a client that vanishes mid-write must not kill the server
    std::signal(SIGPIPE, SIG_IGN);
    omla::serve::PolicyServer server(omla::model::Policy::load(a->base, omla::model::parse_device(a->device)),
                                     a->serve);
    server.start(/*handle_signals=*/true);
    server.wait();
  });
}
