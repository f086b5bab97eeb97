// A client of the openpi websocket policy protocol (what `omla eval --server`, the tests and the
// benchmark use): connect, read the metadata frame, then one observation out, one reply in.
#pragma once

#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <vector>

namespace omla::serve {

// ws://host[:port][/path]; the port defaults to 8000 (openpi's).
struct WsUrl {
  std::string host, port = "8000", target = "/";
  static WsUrl parse(const std::string& url);  // omla::Error naming the url
};

class PolicyClient {
 public:
  // Connects and reads the metadata frame; omla::Error naming the url if the server cannot be reached,
  // refuses the handshake (e.g. 401 without the right api key) or sends an error frame instead.
  explicit PolicyClient(const std::string& url, const std::string& api_key = "");
  ~PolicyClient();
  const nlohmann::json& metadata() const { return metadata_; }
  // Sends one msgpack payload in a binary frame and returns the binary reply. omla::Error with the
  // server's message when it answers with a text (error) frame, or naming the url when the connection ends.
  std::string request(const std::string& payload);
  void close();  // the close handshake (also done by the destructor)

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::string url_;
  nlohmann::json metadata_;
};

// A decoded action reply.
struct ActionReply {
  std::vector<float> actions;  // (horizon, action_dim) row-major
  int64_t horizon = 0, action_dim = 0;
  std::string adapter;                      // "" = the base alone
  int64_t history = 0;                      // steps in the server's history after this request
  double infer_ms = 0, prev_total_ms = -1;  // server_timing (-1 = absent)
};
// omla::Error naming "reply" when the payload is no action reply.
ActionReply parse_reply(std::string_view payload);

}  // namespace omla::serve
