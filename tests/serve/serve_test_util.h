// Helpers for the serve tests: a tiny policy and server with its log captured, raw websocket clients
// (free to send anything), and observation payloads.
#pragma once

#include <gtest/gtest.h>

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/websocket.hpp>
#include <chrono>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "core/progress.h"
#include "model/policy.h"
#include "serve/msgpack_numpy.h"
#include "serve/policy_server.h"
#include "tests/formats/test_util.h"
#include "tests/model/model_test_util.h"

namespace omla::serve::testing {

namespace beast = boost::beast;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;

inline model::PolicyConfig tiny() { return model::testing::tiny_config(); }
inline model::Policy tiny_policy(uint64_t seed = 1) {
  return model::Policy(tiny(), torch::kCPU, torch::kFloat32, seed);
}

// An adapter on `base` whose B is random, so it changes the outputs (a new adapter is exactly the base).
inline model::Adapter changed_adapter(const model::Policy& base, uint64_t seed, const std::string& note) {
  auto a = base.new_adapter(model::LoraOptions().rank(2), seed);
  auto g = torch::Generator(at::detail::createCPUGenerator(seed + 100));
  torch::NoGradGuard no_grad;
  for (size_t i = 1; i < a.params().size(); i += 2) a.params()[i].copy_(torch::randn(a.params()[i].sizes(), g) * 0.5);
  a.note = note;
  return a;
}

// Log lines, thread-safe.
struct LogLines {
  std::mutex mutex;
  std::vector<std::string> lines;
  Logger logger() {
    return [this](const std::string& l) {
      std::lock_guard<std::mutex> lock(mutex);
      lines.push_back(l);
    };
  }
  bool contains(const std::string& text) {
    std::lock_guard<std::mutex> lock(mutex);
    for (auto& l : lines)
      if (l.find(text) != std::string::npos) return true;
    return false;
  }
  std::string all() {
    std::lock_guard<std::mutex> lock(mutex);
    std::string s;
    for (auto& l : lines) s += l + "\n";
    return s;
  }
};

// A started server on a free loopback port.
struct TestServer {
  LogLines log;
  std::unique_ptr<PolicyServer> server;
  explicit TestServer(ServeOptions o = {}, model::Policy base = tiny_policy()) {
    Progress::set_quiet(true);
    o.port = 0;
    o.log_every_s = 0;
    if (o.workers == 0) o.workers = 2;
    server = std::make_unique<PolicyServer>(std::move(base), o, log.logger());
    server->start();
  }
  int port() const { return server->port(); }
  std::string url() const { return "ws://127.0.0.1:" + std::to_string(port()); }
  // waits (up to 10 s) until only `n` websocket sessions are alive
  bool settles_to(int64_t n) {
    for (int i = 0; i < 1000; ++i) {
      if (server->stats().active == n) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return false;
  }
};

// An observation payload for the tiny policy (images of `size`, any size is resized).
struct Obs {
  int size = 24;
  std::string prompt = "pick up the cube";
  std::vector<float> state = std::vector<float>(9, 0.1f);
  uint8_t fill = 90;
  bool reset = false;
  std::string task;  // "" = no task key
  bool with_task = false;
  int64_t seed = -1;  // -1 = no seed key
  std::string pack() const {
    std::vector<uint8_t> image(size_t(size * size * 3));
    for (size_t i = 0; i < image.size(); ++i) image[i] = uint8_t(fill + i % 97);
    MessageWriter w;
    w.map(4 + (reset ? 1 : 0) + (with_task ? 1 : 0) + (seed >= 0 ? 1 : 0));
    w.key("observation/image").ndarray("|u1", {size, size, 3}, image.data(), image.size());
    w.key("observation/wrist_image").ndarray("|u1", {size, size, 3}, image.data(), image.size());
    w.key("observation/state").ndarray("<f4", {int64_t(state.size())}, state.data(), state.size() * 4);
    w.key("prompt").str(prompt);
    if (reset) w.key("reset").boolean(true);
    if (with_task) w.key("task").str(task);
    if (seed >= 0) w.key("seed").integer(seed);
    return w.take();
  }
};

// A websocket client that can send anything and see how the server answers.
struct RawClient {
  net::io_context ioc;
  websocket::stream<tcp::socket> ws{ioc};
  beast::flat_buffer buffer;
  nlohmann::json metadata;

  struct Reply {
    bool closed = false;  // the connection ended instead
    int close_code = 0;   // the server's close code when closed
    bool binary = false;
    std::string payload;
  };

  explicit RawClient(int port, bool read_metadata = true) {
    tcp::resolver resolver(ioc);
    net::connect(ws.next_layer(), resolver.resolve("127.0.0.1", std::to_string(port)));
    ws.read_message_max(0);
    ws.auto_fragment(false);
    ws.handshake("127.0.0.1", "/");
    if (read_metadata) {
      Reply r = read();
      EXPECT_TRUE(r.binary) << r.payload;
      if (r.binary) metadata = decode_json(r.payload);
    }
  }
  void send(const std::string& payload, bool binary = true) {
    ws.binary(binary);
    ws.write(net::buffer(payload));
  }
  Reply read() {
    Reply r;
    beast::error_code ec;
    buffer.consume(buffer.size());
    ws.read(buffer, ec);
    if (ec) {
      r.closed = true;
      r.close_code = int(ws.reason().code);
      return r;
    }
    r.binary = ws.got_binary();
    r.payload = beast::buffers_to_string(buffer.data());
    return r;
  }
  Reply request(const std::string& payload) {
    send(payload);
    return read();
  }
  tcp::socket& socket() { return ws.next_layer(); }
};

// Sends a request with a well-formed observation and expects actions back.
inline void expect_served(RawClient& c, const std::string& what) {
  auto r = c.request(Obs().pack());
  ASSERT_FALSE(r.closed) << what;
  ASSERT_TRUE(r.binary) << what << ": " << r.payload;
  auto m = decode_message(r.payload);
  ASSERT_TRUE(m.count("actions")) << what;
  EXPECT_EQ(m.at("actions").array.shape, (std::vector<int64_t>{1, 7})) << what;
}

// An error frame then the close 1011: the message must contain `text`.
inline void expect_error_frame(RawClient& c, const std::string& text) {
  auto r = c.read();
  ASSERT_FALSE(r.closed) << "expected an error frame mentioning '" << text << "', the connection closed ("
                         << r.close_code << ")";
  EXPECT_FALSE(r.binary);
  EXPECT_NE(r.payload.find(text), std::string::npos) << r.payload;
  auto closing = c.read();
  EXPECT_TRUE(closing.closed);
  EXPECT_EQ(closing.close_code, 1011);
}

}  // namespace omla::serve::testing
