// The openpi protocol end to end on loopback: metadata first, actions with server_timing, the health
// check, the api key, adapters per request and hot-swapped, one history per connection, the client
// limit and a stop that finishes the request in flight.
#include "serve/policy_server.h"

#include <gtest/gtest.h>

#include <atomic>

#include "core/check.h"
#include "eval/policy_step.h"
#include "serve/observation.h"
#include "serve/policy_client.h"
#include "tests/serve/serve_test_util.h"

namespace omla::serve {

namespace {

using testing::Obs;
using testing::RawClient;
using testing::TestServer;

// an HTTP GET on the server's port: (status, body)
std::pair<int, std::string> http_get(int port, const std::string& target, const std::string& auth = "",
                                     bool upgrade = false) {
  namespace http = testing::beast::http;
  testing::net::io_context ioc;
  testing::tcp::socket socket(ioc);
  testing::tcp::resolver resolver(ioc);
  testing::net::connect(socket, resolver.resolve("127.0.0.1", std::to_string(port)));
  http::request<http::empty_body> req(http::verb::get, target, 11);
  req.set(http::field::host, "127.0.0.1");
  if (!auth.empty()) req.set(http::field::authorization, auth);
  if (upgrade) {  // a websocket upgrade request, as a client's handshake sends it
    req.set(http::field::connection, "Upgrade");
    req.set(http::field::upgrade, "websocket");
    req.set(http::field::sec_websocket_version, "13");
    req.set(http::field::sec_websocket_key, "dGhlIHNhbXBsZSBub25jZQ==");
  }
  http::write(socket, req);
  testing::beast::flat_buffer buffer;
  http::response<http::string_body> res;
  testing::beast::error_code ec;
  http::read(socket, buffer, res, ec);
  return {int(res.result_int()), res.body()};
}

ActionReply reply_of(const RawClient::Reply& r) {
  EXPECT_TRUE(r.binary) << r.payload;
  return parse_reply(r.payload);
}

}  // namespace

TEST(PolicyServer, SendsMetadataThenActionsWithServerTiming) {
  TestServer s;
  RawClient c(s.port());
  EXPECT_EQ(c.metadata["server"], "omla serve");
  EXPECT_EQ(c.metadata["policy"]["image_size"], 16);
  EXPECT_EQ(c.metadata["policy"]["state_dim"], 9);
  EXPECT_EQ(c.metadata["action_horizon"], 1);
  EXPECT_EQ(c.metadata["mode"], false);
  EXPECT_EQ(c.metadata["keys"]["image"], "observation/image");
  auto first = c.request(Obs().pack());
  auto m = decode_message(first.payload);
  EXPECT_EQ(m.at("actions").array.dtype, "<f4");
  EXPECT_EQ(m.at("actions").array.shape, (std::vector<int64_t>{1, 7}));
  EXPECT_EQ(m.at("adapter").type, Value::Type::kNil);
  EXPECT_EQ(m.at("server_timing/infer_ms").type, Value::Type::kFloat);
  EXPECT_EQ(m.count("server_timing/prev_total_ms"), 0u);  // only from the second request on
  auto second = reply_of(c.request(Obs().pack()));
  EXPECT_GE(second.prev_total_ms, 0.0);
  EXPECT_GT(second.infer_ms, 0.0);
  EXPECT_EQ(second.history, 2);
  EXPECT_EQ(s.server->stats().requests, 2);
  EXPECT_TRUE(s.log.contains("connection 1 from 127.0.0.1:"));
}

TEST(PolicyServer, TheActionIsThePolicysStepOnTheSameInputs) {
  ServeOptions o;
  o.sample = false;
  auto base = testing::tiny_policy(4);
  TestServer s(o, base.clone());
  RawClient c(s.port());
  // the same observations through the shared PolicyStep in this process
  base.eval();
  eval::PolicyStep step;
  model::TextEncoderOptions text;
  text.dim = base.config().text_dim;
  model::TaskEmbeddings emb(model::make_text_encoder(text));
  torch::NoGradGuard no_grad;
  for (int t = 0; t < 5; ++t) {
    Obs obs;
    obs.fill = uint8_t(10 * t);
    obs.state[2] = 0.05f * float(t);
    auto wire = reply_of(c.request(obs.pack()));
    Request r = parse_request(decode_message(obs.pack()), KeyMap(), base.config());
    auto local = step.act(base, r.inputs, emb.get(obs.prompt), nullptr);
    for (int k = 0; k < 7; ++k)
      EXPECT_EQ(wire.actions[size_t(k)], local[k].item<float>()) << "step " << t << " dim " << k;
  }
}

TEST(PolicyServer, HealthzAnswersOkAndPlainHttpIsToldToUpgrade) {
  TestServer s;
  auto [status, body] = http_get(s.port(), "/healthz");
  EXPECT_EQ(status, 200);
  EXPECT_EQ(body, "OK\n");
  EXPECT_EQ(http_get(s.port(), "/").first, 426);
  EXPECT_EQ(s.server->stats().connections, 0);
}

TEST(PolicyServer, WithAnApiKeyAConnectionWithoutItIsRefusedAtTheHandshake) {
  ServeOptions o;
  o.api_key = "secret";
  TestServer s(o);
  EXPECT_THROW(RawClient c(s.port()), std::exception);
  EXPECT_EQ(http_get(s.port(), "/", "Api-Key wrong").first, 426);  // plain HTTP is not an upgrade either way
  EXPECT_EQ(http_get(s.port(), "/", "Api-Key wrong", /*upgrade=*/true).first, 401);
  EXPECT_EQ(http_get(s.port(), "/", "", /*upgrade=*/true).first, 401);
  try {
    PolicyClient wrong(s.url(), "wrong");
    FAIL() << "a wrong key was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("declined the websocket handshake"), std::string::npos) << e.what();
  }
  PolicyClient right(s.url(), "secret");
  EXPECT_EQ(parse_reply(right.request(Obs().pack())).action_dim, 7);
  EXPECT_EQ(s.server->stats().requests, 1);
  EXPECT_TRUE(s.log.contains("refused: missing or wrong Api-Key"));
}

TEST(PolicyServer, TheHistoryStartsAfreshOnResetPromptChangeAndAdapterChange) {
  formats::testing::ScratchDir dir("serve_history");
  auto base = testing::tiny_policy();
  base.save_adapter(testing::changed_adapter(base, 1, "open the drawer"), dir.path("drawer.safetensors"));
  ServeOptions o;
  o.adapters_dir = dir.path();
  TestServer s(o, base);
  RawClient c(s.port());
  EXPECT_EQ(c.metadata["adapters"], nlohmann::json({"drawer"}));
  Obs obs;
  EXPECT_EQ(reply_of(c.request(obs.pack())).history, 1);
  EXPECT_EQ(reply_of(c.request(obs.pack())).history, 2);
  EXPECT_EQ(reply_of(c.request(obs.pack())).history, 3);
  EXPECT_EQ(reply_of(c.request(obs.pack())).history, 3);  // C = 3 for the tiny policy
  obs.reset = true;
  EXPECT_EQ(reply_of(c.request(obs.pack())).history, 1);
  obs.reset = false;
  EXPECT_EQ(reply_of(c.request(obs.pack())).history, 2);
  obs.prompt = "Open the drawer";  // a new prompt, which also picks the adapter trained on it
  auto r = reply_of(c.request(obs.pack()));
  EXPECT_EQ(r.history, 1);
  EXPECT_EQ(r.adapter, "drawer");
  EXPECT_EQ(reply_of(c.request(obs.pack())).history, 2);
  obs.with_task = true;  // the same prompt, but the base alone by name
  obs.task = "";
  r = reply_of(c.request(obs.pack()));
  EXPECT_EQ(r.history, 1);
  EXPECT_EQ(r.adapter, "");
}

TEST(PolicyServer, ATaskKeyPicksTheAdapterAndAnUnknownOneIsAnErrorListingTheServedOnes) {
  formats::testing::ScratchDir dir("serve_task_key");
  auto base = testing::tiny_policy();
  base.save_adapter(testing::changed_adapter(base, 1, "a"), dir.path("first.safetensors"));
  base.save_adapter(testing::changed_adapter(base, 2, "b"), dir.path("second.safetensors"));
  ServeOptions o;
  o.adapters_dir = dir.path();
  o.sample = false;
  TestServer s(o, base);
  Obs obs;
  obs.with_task = true;
  std::vector<std::vector<float>> actions;
  for (const char* task : {"first", "second", ""}) {
    RawClient c(s.port());
    obs.task = task;
    auto r = reply_of(c.request(obs.pack()));
    EXPECT_EQ(r.adapter, task);
    actions.push_back(r.actions);
  }
  EXPECT_NE(actions[0], actions[1]);  // each adapter changes the action
  EXPECT_NE(actions[0], actions[2]);
  RawClient c(s.port());
  obs.task = "third";
  c.send(obs.pack());
  testing::expect_error_frame(c, "no adapter named 'third' (served: first, second");
}

TEST(PolicyServer, ANewOrUpdatedAdapterIsPickedUpWithoutARestart) {
  formats::testing::ScratchDir dir("serve_hot_swap");
  auto base = testing::tiny_policy();
  ServeOptions o;
  o.adapters_dir = dir.path();
  o.sample = false;
  o.poll_s = 0.05;
  TestServer s(o, base);
  RawClient c(s.port());
  Obs obs;
  obs.prompt = "stack the blocks";
  auto before = reply_of(c.request(obs.pack()));
  EXPECT_EQ(before.adapter, "");
  // training task k+1 finishes while the robot runs: its adapter appears (written atomically, as omla adapt does)
  base.save_adapter(testing::changed_adapter(base, 7, "stack the blocks"), dir.path("task_stack.safetensors"));
  std::string adapter;
  for (int i = 0; i < 400 && adapter.empty(); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
    adapter = reply_of(c.request(obs.pack())).adapter;
  }
  EXPECT_EQ(adapter, "task_stack") << s.log.all();
  auto v1 = reply_of(c.request(obs.pack()));
  // retrained: the same file replaced
  base.save_adapter(testing::changed_adapter(base, 8, "stack the blocks"), dir.path("task_stack.safetensors"));
  bool reloaded = false;
  for (int i = 0; i < 400 && !reloaded; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
    reloaded = s.server->adapters().find("task_stack")->version == 2;
  }
  ASSERT_TRUE(reloaded) << s.log.all();
  auto v2 = reply_of(c.request(obs.pack()));
  EXPECT_EQ(v2.history, 1);  // a new adapter version restarts the history
  EXPECT_TRUE(s.log.contains("adapter task_stack reloaded (version 2)"));
  (void)v1;
}

TEST(PolicyServer, ConnectionsKeepTheirOwnHistoriesWithoutCrossTalk) {
  ServeOptions o;
  o.sample = false;
  TestServer s(o);
  // one connection alone
  std::vector<std::vector<float>> alone;
  {
    RawClient c(s.port());
    for (int t = 0; t < 4; ++t) {
      Obs obs;
      obs.fill = uint8_t(20 * t);
      alone.push_back(reply_of(c.request(obs.pack())).actions);
    }
  }
  // the same sequence interleaved with another robot's, from other threads too
  RawClient a(s.port()), b(s.port());
  std::thread noise([&] {
    RawClient n(s.port());
    for (int t = 0; t < 8; ++t) {
      Obs obs;
      obs.fill = 200;
      obs.prompt = "another robot";
      n.request(obs.pack());
    }
  });
  for (int t = 0; t < 4; ++t) {
    Obs obs, other;
    obs.fill = uint8_t(20 * t);
    other.fill = uint8_t(255 - t);
    other.prompt = "something else";
    b.request(other.pack());
    EXPECT_EQ(reply_of(a.request(obs.pack())).actions, alone[size_t(t)]) << "step " << t;
  }
  noise.join();
}

TEST(PolicyServer, SamplingIsReproducibleForASeedAndDiffersAcrossSeeds) {
  TestServer s;
  auto run = [&](int64_t seed) {
    PolicyClient c(s.url());
    std::vector<float> out;
    for (int t = 0; t < 3; ++t) {
      Obs obs;
      if (t == 0) obs.seed = seed;  // seeds this connection's sampler
      auto r = parse_reply(c.request(obs.pack()));
      out.insert(out.end(), r.actions.begin(), r.actions.end());
    }
    return out;
  };
  EXPECT_EQ(run(5), run(5));
  EXPECT_NE(run(5), run(6));
}

TEST(PolicyServer, AClientOverTheLimitGetsAClearErrorFrame) {
  ServeOptions o;
  o.max_clients = 2;
  TestServer s(o);
  RawClient a(s.port()), b(s.port());
  RawClient c(s.port(), /*read_metadata=*/false);
  auto r = c.read();
  EXPECT_FALSE(r.binary);
  EXPECT_NE(r.payload.find("too many clients: 2 are connected (--max-clients)"), std::string::npos) << r.payload;
  auto closing = c.read();
  EXPECT_TRUE(closing.closed);
  EXPECT_EQ(closing.close_code, 1013);
  testing::expect_served(a, "a client within the limit");
  // once one leaves, a new one is served
  b.ws.close(testing::websocket::close_code::normal);
  ASSERT_TRUE(s.settles_to(1));
  RawClient d(s.port());
  testing::expect_served(d, "a client after another left");
}

TEST(PolicyServer, StopFinishesTheRequestInFlightThenClosesEveryConnection) {
  TestServer s;
  RawClient busy(s.port()), idle(s.port());
  std::atomic<bool> stopped{false};
  s.server->set_before_infer([&] {
    if (!stopped.exchange(true)) s.server->stop();  // the stop arrives while this request is being answered
  });
  auto r = busy.request(Obs().pack());
  EXPECT_TRUE(r.binary) << "the request in flight was not answered";
  auto after = busy.read();
  EXPECT_TRUE(after.closed);
  EXPECT_EQ(after.close_code, 1001);
  auto idle_end = idle.read();
  EXPECT_TRUE(idle_end.closed);
  EXPECT_EQ(idle_end.close_code, 1001);
  s.server->wait();
  EXPECT_EQ(s.server->stats().active, 0);
  EXPECT_THROW(RawClient late(s.port()), std::exception);  // no longer accepting
}

TEST(PolicyServer, BadOptionsNameTheirFlag) {
  auto expect_flag = [](ServeOptions o, const std::string& flag) {
    try {
      PolicyServer p(testing::tiny_policy(), o, [](const std::string&) {});
      p.start();
      FAIL() << flag << " accepted";
    } catch (const Error& e) {
      EXPECT_NE(e.message().find(flag), std::string::npos) << e.message();
    }
  };
  ServeOptions o;
  o.port = 0;
  o.max_clients = 0;
  expect_flag(o, "--max-clients");
  o.max_clients = 1;
  o.host = "not-an-address";
  expect_flag(o, "--host");
  o.host = "127.0.0.1";
  o.adapters_dir = "/nonexistent/adapters";
  expect_flag(o, "/nonexistent/adapters");
}

}  // namespace omla::serve
