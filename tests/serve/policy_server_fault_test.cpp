// Bad input and faults: each is answered with an error frame or a clean close, and a well-behaved
// client is served before, during and after it; sessions are released (no leak; run under ASan too).
#include <gtest/gtest.h>

#include <atomic>
#include <limits>

#include "serve/policy_server.h"
#include "tests/serve/serve_test_util.h"

namespace omla::serve {

namespace {

using testing::Obs;
using testing::RawClient;
using testing::TestServer;

// a server with a well-behaved client connected throughout
struct Faults : ::testing::Test {
  std::unique_ptr<TestServer> s;
  std::unique_ptr<RawClient> good;
  void SetUp() override { start({}); }
  void start(ServeOptions o) {
    good.reset();
    s = std::make_unique<TestServer>(o);
    good = std::make_unique<RawClient>(s->port());
    testing::expect_served(*good, "before the fault");
  }
  void TearDown() override {
    testing::expect_served(*good, "after the fault");
    EXPECT_TRUE(s->settles_to(1)) << s->server->stats().active << " sessions alive, the good client's only expected";
  }
  // a raw websocket frame header (client frames are masked; the key 0 leaves the payload as is)
  static std::string frame_header(uint8_t opcode, uint64_t length) {
    std::string h;
    h += char(0x80 | opcode);
    if (length < 126) h += char(0x80 | length);
    else if (length < 65536) {
      h += char(0x80 | 126);
      h += char(length >> 8);
      h += char(length & 0xff);
    } else {
      h += char(0x80 | 127);
      for (int i = 7; i >= 0; --i) h += char((length >> (8 * i)) & 0xff);
    }
    h += std::string(4, '\0');  // mask key
    return h;
  }
  std::string with_state(const std::vector<float>& state) {
    Obs o;
    o.state = state;
    return o.pack();
  }
};

}  // namespace

TEST_F(Faults, MalformedMsgpackGetsAnErrorFrame) {
  RawClient bad(s->port());
  bad.send(std::string("\xc1\x00\x01garbage", 10));
  testing::expect_error_frame(bad, "malformed msgpack");
}

TEST_F(Faults, ATruncatedFrameEndsOnlyItsConnection) {
  RawClient bad(s->port());
  std::string payload = Obs().pack();
  std::string frame = frame_header(0x2, payload.size()) + payload.substr(0, payload.size() / 3);
  testing::net::write(bad.socket(), testing::net::buffer(frame));
  testing::expect_served(*good, "while a frame is cut short");
  bad.socket().close();
}

TEST_F(Faults, AOneGibFrameIsRefusedFromItsHeaderBeforeItIsBuffered) {
  ServeOptions o;
  o.max_message_mb = 1;
  start(o);
  RawClient bad(s->port());
  // only the header of a 1 GiB frame and a few bytes: the server must refuse without waiting for the rest
  std::string frame = frame_header(0x2, uint64_t(1) << 30) + std::string(64, 'x');
  testing::net::write(bad.socket(), testing::net::buffer(frame));
  auto r = bad.read();
  EXPECT_TRUE(r.closed);
  EXPECT_EQ(r.close_code, 1009);  // message too big
  // the session ends (and logs why) once the close handshake is done
  for (int i = 0; i < 500 && !s->log.contains("refused a frame over --max-message-mb"); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  EXPECT_TRUE(s->log.contains("refused a frame over --max-message-mb")) << s->log.all();
}

TEST_F(Faults, ATextFrameGetsAnErrorFrame) {
  RawClient bad(s->port());
  bad.send("{\"prompt\": \"json is not msgpack\"}", /*binary=*/false);
  testing::expect_error_frame(bad, "a text frame is no observation");
}

TEST_F(Faults, AnUnknownDtypeGetsAnErrorFrameNamingTheKey) {
  RawClient bad(s->port());
  Obs o;
  std::vector<uint8_t> image(size_t(o.size * o.size * 3) * 4);
  MessageWriter w;
  w.map(4).key("observation/image").ndarray("<U1", {o.size, o.size, 3}, image.data(), image.size());
  w.key("observation/wrist_image").ndarray("<U1", {o.size, o.size, 3}, image.data(), image.size());
  w.key("observation/state").ndarray("<f4", {9}, o.state.data(), 36);
  w.key("prompt").str("x");
  bad.send(w.take());
  testing::expect_error_frame(bad, "unknown dtype '<U1'");
}

TEST_F(Faults, AShapeThatDoesNotMatchTheBytesGetsAnErrorFrame) {
  RawClient bad(s->port());
  Obs o;
  std::vector<uint8_t> image(100);
  MessageWriter w;
  w.map(4).key("observation/image").ndarray("|u1", {o.size, o.size, 3}, image.data(), image.size());
  w.key("observation/wrist_image").ndarray("|u1", {o.size, o.size, 3}, image.data(), image.size());
  w.key("observation/state").ndarray("<f4", {9}, o.state.data(), 36);
  w.key("prompt").str("x");
  bad.send(w.take());
  testing::expect_error_frame(bad, "observation/image");
}

TEST_F(Faults, NanInTheStateGetsAnErrorFrame) {
  RawClient bad(s->port());
  std::vector<float> state(9, 0.f);
  state[2] = std::numeric_limits<float>::quiet_NaN();
  bad.send(with_state(state));
  testing::expect_error_frame(bad, "observation/state");
}

TEST_F(Faults, AClientThatDisconnectsMidRequestLeavesNothingBehind) {
  std::atomic<int> inferring{0};
  s->server->set_before_infer([&] {
    inferring++;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));  // the client is gone before the answer
  });
  for (int i = 0; i < 3; ++i) {
    RawClient bad(s->port());
    bad.send(Obs().pack());
    bad.socket().close();
  }
  for (int i = 0; i < 300 && inferring < 4; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  testing::expect_served(*good, "while answers go to closed sockets");
  s->server->set_before_infer(nullptr);
}

TEST_F(Faults, FiftyConnectionsOpenedAndDroppedAtOnce) {
  std::vector<std::thread> threads;
  for (int i = 0; i < 50; ++i)
    threads.emplace_back([&, i] {
      try {
        if (i % 3 == 0) {  // TCP only
          testing::net::io_context ioc;
          testing::tcp::socket sock(ioc);
          sock.connect({testing::net::ip::make_address("127.0.0.1"), uint16_t(s->port())});
          sock.close();
        } else if (i % 3 == 1) {  // a websocket dropped without a close frame
          RawClient c(s->port(), /*read_metadata=*/false);
          c.socket().close();
        } else {  // a request sent, then dropped
          RawClient c(s->port(), /*read_metadata=*/false);
          c.send(Obs().pack());
          c.socket().close();
        }
      } catch (const std::exception&) {
        // refused over --max-clients (16): also a clean outcome
      }
    });
  for (auto& t : threads) t.join();
  testing::expect_served(*good, "right after 50 dropped connections");
}

}  // namespace omla::serve
