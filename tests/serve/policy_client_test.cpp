// The client side of the openpi protocol (serve/policy_client.cpp) against a scripted websocket peer on
// loopback, so each way a server can answer is tried: metadata then replies, the api key, a refusal, an error
// frame, a dropped connection and no server at all; and the url and reply parsers.
#include "serve/policy_client.h"

#include <gtest/gtest.h>

#include <boost/beast/http.hpp>
#include <functional>
#include <thread>

#include "core/check.h"
#include "serve/msgpack_numpy.h"
#include "tests/expect_error.h"
#include "tests/serve/serve_test_util.h"

namespace omla::serve {

namespace {

using namespace testing;
namespace http = beast::http;
using Socket = websocket::stream<tcp::socket>;

// One websocket connection accepted on a free loopback port and handed to `script` on the peer's thread.
// `authorization` is the handshake's Authorization header.
struct Peer {
  net::io_context ioc;
  tcp::acceptor acceptor{ioc, tcp::endpoint(net::ip::make_address("127.0.0.1"), 0)};
  std::string authorization;
  std::thread thread;

  explicit Peer(std::function<void(Socket&)> script) {
    thread = std::thread([this, script] {
      try {
        tcp::socket socket(ioc);
        acceptor.accept(socket);
        beast::flat_buffer buffer;
        http::request<http::string_body> handshake;
        http::read(socket, buffer, handshake);
        authorization = std::string(handshake[http::field::authorization]);
        Socket ws(std::move(socket));
        ws.accept(handshake);
        script(ws);
      } catch (const std::exception&) {
        // the client went away first: what the test checks is on the client's side
      }
    });
  }
  ~Peer() { join(); }
  void join() {  // the script's end; after it the peer's fields may be read
    if (thread.joinable()) thread.join();
  }
  std::string url() const { return "ws://127.0.0.1:" + std::to_string(acceptor.local_endpoint().port()); }
};

void send(Socket& ws, const std::string& payload, bool binary) {
  ws.binary(binary);
  ws.write(net::buffer(payload));
}
std::string receive(Socket& ws) {
  beast::flat_buffer buffer;
  ws.read(buffer);
  return beast::buffers_to_string(buffer.data());
}
// Reads until the client's close handshake ends the connection.
void until_closed(Socket& ws) {
  beast::flat_buffer buffer;
  beast::error_code ec;
  while (!ec) ws.read(buffer, ec);
}

std::string metadata_frame() { return MessageWriter().json({{"action_dim", 7}, {"name", "peer"}}).take(); }

}  // namespace

TEST(PolicyClient, ReadsTheMetadataThenGetsOneBinaryReplyPerRequestInOrder) {
  std::vector<std::string> received;
  int close_code = 0;
  {
    Peer peer([&](Socket& ws) {
      send(ws, metadata_frame(), true);
      for (int i = 0; i < 2; ++i) {
        received.push_back(receive(ws));
        EXPECT_TRUE(ws.got_binary()) << "requests go in binary frames";
        send(ws, "reply to " + received.back(), true);
      }
      until_closed(ws);
      close_code = int(ws.reason().code);
    });
    PolicyClient client(peer.url());
    EXPECT_EQ(client.metadata(), (nlohmann::json{{"action_dim", 7}, {"name", "peer"}}));
    EXPECT_EQ(client.request("first"), "reply to first");
    EXPECT_EQ(client.request(std::string("se\0cond", 7)), "reply to " + std::string("se\0cond", 7));
    client.close();
    peer.join();
    EXPECT_TRUE(peer.authorization.empty()) << "no api key, no Authorization header";
  }
  EXPECT_EQ(received, (std::vector<std::string>{"first", std::string("se\0cond", 7)}));
  EXPECT_EQ(close_code, int(websocket::close_code::normal));
}

TEST(PolicyClient, SendsTheApiKeyInTheHandshake) {
  Peer peer([](Socket& ws) {
    send(ws, metadata_frame(), true);
    until_closed(ws);
  });
  { PolicyClient client(peer.url(), "secret"); }  // the destructor closes
  peer.join();
  EXPECT_EQ(peer.authorization, "Api-Key secret");
}

TEST(PolicyClient, ATextFrameInsteadOfTheMetadataIsARefusalNamingTheUrl) {
  Peer peer([](Socket& ws) { send(ws, "too many clients", false); });
  const std::string url = peer.url();
  test::expect_error([&] { PolicyClient client(url); }, url, "the server refused the connection: too many clients");
}

TEST(PolicyClient, AnErrorFrameIsAnErrorWithTheServersMessageAndClosesTheClient) {
  Peer peer([](Socket& ws) {
    send(ws, metadata_frame(), true);
    receive(ws);
    send(ws, "bad observation: no prompt", false);
    ws.close(websocket::close_code::internal_error);  // as omla serve does after an error frame
  });
  PolicyClient client(peer.url());
  test::expect_error([&] { client.request("x"); }, peer.url(),
                     "the policy server answered with an error: bad observation: no prompt");
  test::expect_error([&] { client.request("y"); }, peer.url(), "the connection is closed");
}

TEST(PolicyClient, AConnectionDroppedMidRequestNamesTheUrl) {
  Peer peer([](Socket& ws) {
    send(ws, metadata_frame(), true);
    receive(ws);
    ws.next_layer().close();  // no reply, no close handshake
  });
  PolicyClient client(peer.url());
  test::expect_error([&] { client.request("x"); }, peer.url(), "the policy server closed the connection");
  test::expect_error([&] { client.request("y"); }, peer.url(), "the connection is closed");
}

TEST(PolicyClient, NoServerOnThePortIsAnErrorNamingTheUrl) {
  std::string url;
  {
    net::io_context ioc;
    tcp::acceptor closed(ioc, tcp::endpoint(net::ip::make_address("127.0.0.1"), 0));
    url = "ws://127.0.0.1:" + std::to_string(closed.local_endpoint().port());
  }  // the port is free again: nothing listens there
  test::expect_error([&] { PolicyClient client(url); }, url, "cannot reach the policy server");
}

TEST(WsUrl, HostPortAndPathWithOpenpisDefaults) {
  auto u = WsUrl::parse("ws://robot-pc");
  EXPECT_EQ(u.host, "robot-pc");
  EXPECT_EQ(u.port, "8000");
  EXPECT_EQ(u.target, "/");
  u = WsUrl::parse("127.0.0.1:9001/policy/a");  // the scheme may be left out
  EXPECT_EQ(u.host, "127.0.0.1");
  EXPECT_EQ(u.port, "9001");
  EXPECT_EQ(u.target, "/policy/a");
  test::expect_error([] { WsUrl::parse("wss://h:1"); }, "wss://h:1", "only ws:// urls");
  test::expect_error([] { WsUrl::parse("ws://h:80a"); }, "ws://h:80a", "bad port '80a'");
  test::expect_error([] { WsUrl::parse("ws://h:"); }, "ws://h:", "bad port ''");
  test::expect_error([] { WsUrl::parse("ws://:8000/x"); }, "ws://:8000/x", "no host");
}

TEST(ParseReply, ReadsTheActionsAndTheOptionalFields) {
  const std::vector<float> actions = {1, 2, 3, 4, 5, 6};
  MessageWriter w;
  w.map(5);
  w.key("actions").ndarray("<f4", {2, 3}, actions.data(), actions.size() * 4);
  w.key("adapter").str("task_3");
  w.key("history").integer(4);
  w.key("server_timing/infer_ms").real(1.5);
  w.key("server_timing/prev_total_ms").real(2.5);
  auto r = parse_reply(w.take());
  EXPECT_EQ(r.actions, actions);
  EXPECT_EQ(r.horizon, 2);
  EXPECT_EQ(r.action_dim, 3);
  EXPECT_EQ(r.adapter, "task_3");
  EXPECT_EQ(r.history, 4);
  EXPECT_EQ(r.infer_ms, 1.5);
  EXPECT_EQ(r.prev_total_ms, 2.5);
  w.map(1);
  w.key("actions").ndarray("<f4", {1, 2}, actions.data(), 8);
  auto bare = parse_reply(w.take());
  EXPECT_EQ(bare.adapter, "") << "the base alone";
  EXPECT_EQ(bare.history, 0);
  EXPECT_EQ(bare.prev_total_ms, -1) << "absent";
}

TEST(ParseReply, AReplyWithoutFloat32ActionsIsAnErrorNamingTheReply) {
  MessageWriter w;
  w.map(1);
  w.key("adapter").str("a");
  const std::string no_actions = w.take();
  test::expect_error([&] { parse_reply(no_actions); }, "reply", "no 'actions' array");
  const std::vector<double> wide = {1, 2};
  w.map(1);
  w.key("actions").ndarray("<f8", {1, 2}, wide.data(), 16);
  const std::string doubles = w.take();
  test::expect_error([&] { parse_reply(doubles); }, "reply", "must be a (H, A) float32 array");
  const std::vector<float> flat = {1, 2};
  w.map(1);
  w.key("actions").ndarray("<f4", {2}, flat.data(), 8);
  const std::string one_axis = w.take();
  test::expect_error([&] { parse_reply(one_axis); }, "reply", "must be a (H, A) float32 array");
}

}  // namespace omla::serve
