#include "serve/policy_client.h"

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/websocket.hpp>
#include <cstring>

#include "core/check.h"
#include "serve/msgpack_numpy.h"

namespace omla::serve {

namespace beast = boost::beast;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;

WsUrl WsUrl::parse(const std::string& url) {
  std::string rest = url;
  if (rest.rfind("ws://", 0) == 0) rest = rest.substr(5);
  OMLA_CHECK(rest.find("://") == std::string::npos, url, "only ws:// urls are supported (plain websocket)");
  WsUrl u;
  auto slash = rest.find('/');
  if (slash != std::string::npos) {
    u.target = rest.substr(slash);
    rest = rest.substr(0, slash);
  }
  auto colon = rest.rfind(':');
  if (colon != std::string::npos) {
    u.port = rest.substr(colon + 1);
    rest = rest.substr(0, colon);
    OMLA_CHECK(!u.port.empty() && u.port.find_first_not_of("0123456789") == std::string::npos, url,
               "bad port '" << u.port << "'");
  }
  u.host = rest;
  OMLA_CHECK(!u.host.empty(), url, "no host (expected ws://host:port)");
  return u;
}

struct PolicyClient::Impl {
  net::io_context ioc;
  websocket::stream<tcp::socket> ws{ioc};
  beast::flat_buffer buffer;
  bool open = false;
};

PolicyClient::PolicyClient(const std::string& url, const std::string& api_key)
    : impl_(std::make_unique<Impl>()), url_(url) {
  WsUrl u = WsUrl::parse(url);
  try {
    tcp::resolver resolver(impl_->ioc);
    net::connect(impl_->ws.next_layer(), resolver.resolve(u.host, u.port));
    impl_->ws.next_layer().set_option(tcp::no_delay(true));
    impl_->ws.set_option(websocket::stream_base::decorator([api_key](websocket::request_type& req) {
      if (!api_key.empty()) req.set(beast::http::field::authorization, "Api-Key " + api_key);
    }));
    impl_->ws.read_message_max(0);  // openpi clients have no size limit
    impl_->ws.auto_fragment(false);
    websocket::response_type res;
    beast::error_code ec;
    impl_->ws.handshake(res, u.host + ":" + u.port, u.target, ec);
    // (Beast's synchronous handshake leaves `res` empty when the upgrade is declined)
    OMLA_CHECK(ec != websocket::error::upgrade_declined, url,
               "the server declined the websocket handshake (omla serve answers 401 to a missing or wrong --api-key)");
    OMLA_CHECK(!ec, url, "websocket handshake failed: " << ec.message());
    impl_->open = true;
    impl_->ws.read(impl_->buffer);
  } catch (const Error&) {
    throw;
  } catch (const std::exception& e) {
    OMLA_FAIL(url, "cannot reach the policy server: " << e.what());
  }
  std::string first = beast::buffers_to_string(impl_->buffer.data());
  impl_->buffer.consume(impl_->buffer.size());
  OMLA_CHECK(impl_->ws.got_binary(), url, "the server refused the connection: " << first);
  metadata_ = decode_json(first);
}

PolicyClient::~PolicyClient() {
  try {
    close();
  } catch (...) {
  }
}

void PolicyClient::close() {
  if (!impl_->open) return;
  impl_->open = false;
  beast::error_code ec;
  impl_->ws.close(websocket::close_code::normal, ec);
}

std::string PolicyClient::request(const std::string& payload) {
  OMLA_CHECK(impl_->open, url_, "the connection is closed");
  try {
    impl_->ws.binary(true);
    impl_->ws.write(net::buffer(payload));
    impl_->buffer.consume(impl_->buffer.size());
    impl_->ws.read(impl_->buffer);
  } catch (const std::exception& e) {
    impl_->open = false;
    OMLA_FAIL(url_, "the policy server closed the connection: " << e.what());
  }
  std::string reply = beast::buffers_to_string(impl_->buffer.data());
  impl_->buffer.consume(impl_->buffer.size());
  if (!impl_->ws.got_binary()) {
    // an error frame: the server closes next; answer its close so it ends cleanly
    beast::error_code ec;
    impl_->ws.read(impl_->buffer, ec);
    impl_->open = false;
    OMLA_FAIL(url_, "the policy server answered with an error: " << reply);
  }
  return reply;
}

ActionReply parse_reply(std::string_view payload) {
  Message m = decode_message(payload);
  ActionReply r;
  auto it = m.find("actions");
  OMLA_CHECK(it != m.end() && it->second.type == Value::Type::kArray, "reply", "no 'actions' array");
  const NdArray& a = it->second.array;
  OMLA_CHECK(a.dtype == "<f4" && a.shape.size() == 2, "reply",
             "'actions' must be a (H, A) float32 array, is " << it->second.describe());
  r.horizon = a.shape[0];
  r.action_dim = a.shape[1];
  r.actions.resize(size_t(a.elements()));
  std::memcpy(r.actions.data(), a.data.data(), a.data.size());
  if (auto ad = m.find("adapter"); ad != m.end() && ad->second.type == Value::Type::kString)
    r.adapter = std::string(ad->second.text);
  if (auto h = m.find("history"); h != m.end() && h->second.type == Value::Type::kInt) r.history = h->second.integer;
  if (auto t = m.find("server_timing/infer_ms"); t != m.end() && t->second.type == Value::Type::kFloat)
    r.infer_ms = t->second.real;
  if (auto t = m.find("server_timing/prev_total_ms"); t != m.end() && t->second.type == Value::Type::kFloat)
    r.prev_total_ms = t->second.real;
  return r;
}

}  // namespace omla::serve
