#include "serve/policy_server.h"

#include <algorithm>
#include <atomic>
#include <boost/asio/signal_set.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>
#include <boost/asio/thread_pool.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <ctime>
#include <iostream>
#include <list>
#include <mutex>
#include <optional>
#include <thread>

#include "core/check.h"
#include "core/thread_pool.h"
#include "core/version.h"
#include "eval/policy_step.h"
#include "serve/msgpack_numpy.h"

namespace omla::serve {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;
using Clock = std::chrono::steady_clock;

namespace {

double ms_since(Clock::time_point t) { return std::chrono::duration<double, std::milli>(Clock::now() - t).count(); }

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, size_t(q * double(v.size())))];
}

// what one connection carries from request to request
struct Connection {
  uint64_t id = 0;
  eval::PolicyStep step;
  bool started = false;
  std::string prompt;
  torch::Tensor task;  // (E) the prompt's embedding on the policy's device
  std::shared_ptr<const ServedAdapter> adapter;
  Rng rng;
  double prev_total_ms = -1;  // the previous request's total time (read to sent), -1 before the second
};

}  // namespace

Logger stderr_logger() {
  auto mutex = std::make_shared<std::mutex>();
  return [mutex](const std::string& line) {
    std::time_t t = std::time(nullptr);
    char stamp[16];
    std::strftime(stamp, sizeof stamp, "%H:%M:%S", std::localtime(&t));
    std::lock_guard<std::mutex> lock(*mutex);
    std::cerr << "omla serve " << stamp << " " << line << std::endl;
  };
}

class Session;

struct PolicyServer::Impl : std::enable_shared_from_this<PolicyServer::Impl> {
  Impl(model::Policy b, ServeOptions o, Logger l) : base(std::move(b)), options(std::move(o)), log(std::move(l)) {}

  model::Policy base;
  ServeOptions options;
  Logger log;
  std::unique_ptr<AdapterRegistry> registry;
  std::unique_ptr<model::TaskEmbeddings> embeddings;
  std::function<void()> before_infer;
  std::string base_checksum;

  net::io_context ioc{1};
  std::optional<tcp::acceptor> acceptor;
  std::optional<net::signal_set> signals;
  std::optional<net::steady_timer> log_timer;
  std::optional<net::thread_pool> pool;
  std::thread io_thread, poll_thread;
  int bound_port = 0;

  std::mutex state_mutex;  // sessions, stopping, poll wake-up
  std::condition_variable poll_wake;
  bool stopping = false, started = false, joined = false;
  std::list<std::weak_ptr<Session>> sessions;

  std::atomic<int64_t> connections{0}, active{0}, requests{0}, errors{0};
  std::mutex latency_mutex;
  std::vector<double> latencies_ms;  // totals since the last rate line
  Clock::time_point period_start = Clock::now();

  // the answer to one request (on a worker): the action reply, or omla::Error
  std::string answer(Connection& c, std::string_view payload);
  void accept_next();
  void schedule_log();
  void begin_stop();
  nlohmann::json metadata_json() const {
    const auto& cfg = base.config();
    model::TextEncoderOptions text = options.text;
    text.dim = cfg.text_dim;
    return {{"server", "omla serve"},
            {"version", omla::version()},
            {"protocol", "openpi websocket, msgpack-numpy"},
            {"policy",
             {{"preset", cfg.preset},
              {"encoder", model::encoder_name(cfg.encoder)},
              {"image_size", cfg.image_size},
              {"cameras", cfg.cameras},
              {"state_dim", cfg.proprio_dim},
              {"state_keys", cfg.proprio_keys},
              {"action_dim", cfg.action_dim},
              {"history", cfg.history},
              {"base_checksum", base_checksum}}},
            {"action_horizon", 1},
            {"mode", !options.sample},
            {"text_encoder", text.to_json()},
            {"keys", options.keys.to_json()},
            {"adapters", registry ? registry->names() : std::vector<std::string>{}},
            {"max_message_mb", options.max_message_mb}};
  }
  void record(double total_ms) {
    std::lock_guard<std::mutex> lock(latency_mutex);
    latencies_ms.push_back(total_ms);
  }
};

// One TCP connection: an HTTP request (health check or websocket upgrade), then the websocket loop.
class Session : public std::enable_shared_from_this<Session> {
 public:
  Session(std::shared_ptr<PolicyServer::Impl> server, tcp::socket&& socket)
      : server_(std::move(server)), ws_(std::move(socket)) {}
  ~Session() {
    if (!accepted_) return;
    server_->active--;
    server_->log("connection " + std::to_string(conn_.id) + " closed (" + (end_reason_.empty() ? "done" : end_reason_) +
                 ", " + std::to_string(answered_) + " requests)");
  }

  void start() {
    beast::error_code ec;
    auto ep = ws_.next_layer().socket().remote_endpoint(ec);
    peer_ = ec ? "?" : ep.address().to_string() + ":" + std::to_string(ep.port());
    parser_.emplace();
    parser_->header_limit(16 * 1024);
    parser_->body_limit(4096);
    ws_.next_layer().expires_after(std::chrono::seconds(30));
    http::async_read(ws_.next_layer(), http_buffer_, *parser_,
                     beast::bind_front_handler(&Session::on_http, shared_from_this()));
  }

  // stop(): close now if idle, after the answer in flight otherwise (on the session's executor)
  void shutdown() {
    net::post(ws_.get_executor(), [self = shared_from_this()] {
      if (!self->accepted_) {
        beast::error_code ec;
        self->ws_.next_layer().socket().close(ec);
      } else if (!self->busy_ && !self->closing_) {
        self->close(websocket::close_code::going_away, "server shutting down");
      }
    });
  }

 private:
  void on_http(beast::error_code ec, size_t) {
    if (ec) return;  // a dropped or garbled connection before any websocket: nothing to serve
    http::request<http::string_body> req = parser_->release();
    if (!websocket::is_upgrade(req)) {
      const bool health = req.method() == http::verb::get && req.target() == "/healthz";
      respond(health ? http::status::ok : http::status::upgrade_required,
              health ? "OK\n" : "omla serve speaks websocket (ws://host:port); GET /healthz is the health check\n");
      return;
    }
    const auto& key = server_->options.api_key;
    if (!key.empty() && req[http::field::authorization] != "Api-Key " + key) {
      server_->errors++;
      server_->log("connection from " + peer_ + " refused: missing or wrong Api-Key");
      respond(http::status::unauthorized, "missing or wrong 'Authorization: Api-Key <key>' header\n");
      return;
    }
    {
      std::lock_guard<std::mutex> lock(server_->state_mutex);
      if (server_->stopping) {
        respond(http::status::service_unavailable, "omla serve is shutting down\n");
        return;
      }
    }
    accepted_ = true;
    conn_.id = uint64_t(++server_->connections);
    conn_.rng = Rng(server_->options.seed, conn_.id);
    const bool full = ++server_->active > server_->options.max_clients;
    ws_.next_layer().expires_never();
    ws_.set_option(websocket::stream_base::timeout::suggested(beast::role_type::server));
    ws_.set_option(websocket::stream_base::decorator(
        [](websocket::response_type& res) { res.set(http::field::server, "omla-serve"); }));
    ws_.read_message_max(uint64_t(server_->options.max_message_mb * 1024 * 1024));
    ws_.auto_fragment(false);
    ws_.async_accept(req, [self = shared_from_this(), full](beast::error_code ec) {
      if (ec) return self->end("handshake failed: " + ec.message());
      if (full) {
        self->server_->errors++;
        self->server_->log("connection " + std::to_string(self->conn_.id) + " from " + self->peer_ + " refused: " +
                           std::to_string(self->server_->options.max_clients) + " clients connected (--max-clients)");
        return self->fail("omla serve: too many clients: " + std::to_string(self->server_->options.max_clients) +
                              " are connected (--max-clients); try again later",
                          websocket::close_code::try_again_later);
      }
      self->server_->log("connection " + std::to_string(self->conn_.id) + " from " + self->peer_ + " opened");
      self->out_ = MessageWriter().json(self->server_->metadata_json()).take();
      self->write_binary([self] { self->read_next(); });
    });
  }

  void respond(http::status status, const std::string& body) {
    auto res = std::make_shared<http::response<http::string_body>>(status, 11);
    res->set(http::field::server, "omla-serve");
    res->set(http::field::content_type, "text/plain");
    res->body() = body;
    res->keep_alive(false);
    res->prepare_payload();
    http::async_write(ws_.next_layer(), *res, [self = shared_from_this(), res](beast::error_code, size_t) {
      beast::error_code ec;
      self->ws_.next_layer().socket().shutdown(tcp::socket::shutdown_send, ec);
    });
  }

  void read_next() {
    if (closing_) return;
    ws_.async_read(buffer_, [self = shared_from_this()](beast::error_code ec, size_t) { self->on_read(ec); });
  }

  void on_read(beast::error_code ec) {
    if (ec == websocket::error::closed) return end("client closed");
    if (ec == websocket::error::message_too_big) {
      server_->errors++;
      return end("refused a frame over --max-message-mb " + std::to_string(server_->options.max_message_mb));
    }
    if (ec) return end(ec.message());
    if (!ws_.got_binary()) {
      server_->errors++;
      buffer_.consume(buffer_.size());
      return fail("omla serve: a text frame is no observation: send msgpack in binary frames",
                  websocket::close_code::internal_error);
    }
    busy_ = true;
    received_ = Clock::now();
    // the inference runs on the pool; the work guard keeps the io loop alive until its answer is back
    net::post(*server_->pool, [self = shared_from_this(), guard = net::make_work_guard(server_->ioc)] {
      std::string reply;
      bool ok = true;
      try {
        auto data = self->buffer_.data();
        reply =
            self->server_->answer(self->conn_, std::string_view(static_cast<const char*>(data.data()), data.size()));
      } catch (const Error& e) {
        reply = "omla serve: error: " + e.message();  // names the request key at fault
        ok = false;
      } catch (const std::exception& e) {
        reply = std::string("omla serve: error: ") + e.what();
        ok = false;
      }
      net::post(self->ws_.get_executor(),
                [self, reply = std::move(reply), ok]() mutable { self->on_answer(std::move(reply), ok); });
    });
  }

  void on_answer(std::string reply, bool ok) {
    buffer_.consume(buffer_.size());
    if (!ok) {
      server_->errors++;
      server_->log("connection " + std::to_string(conn_.id) + ": " + reply);
      busy_ = false;
      return fail(reply, websocket::close_code::internal_error);
    }
    out_ = std::move(reply);
    answered_++;
    server_->requests++;  // counted before the client can see the answer
    write_binary([self = shared_from_this()] {
      self->busy_ = false;
      self->conn_.prev_total_ms = ms_since(self->received_);
      self->server_->record(self->conn_.prev_total_ms);
      bool stopping;
      {
        std::lock_guard<std::mutex> lock(self->server_->state_mutex);
        stopping = self->server_->stopping;
      }
      if (stopping) return self->close(websocket::close_code::going_away, "server shutting down");
      self->read_next();
    });
  }

  template <typename Next>
  void write_binary(Next next) {
    ws_.binary(true);
    ws_.async_write(net::buffer(out_), [self = shared_from_this(), next](beast::error_code ec, size_t) {
      if (ec) return self->end("write failed: " + ec.message());
      next();
    });
  }

  // a text frame with the message, then the close handshake with `code`
  void fail(const std::string& message, websocket::close_code code) {
    closing_ = true;
    end_reason_ = message.substr(0, 200);
    out_ = message;
    ws_.text(true);
    ws_.async_write(net::buffer(out_), [self = shared_from_this(), code](beast::error_code ec, size_t) {
      if (ec) return;
      self->ws_.async_close(websocket::close_reason(code, "error; the message is in the previous frame"),
                            [self](beast::error_code) {});
    });
  }

  void close(websocket::close_code code, const char* why) {
    closing_ = true;
    if (end_reason_.empty()) end_reason_ = why;
    ws_.async_close(websocket::close_reason(code, why), [self = shared_from_this()](beast::error_code) {});
  }

  void end(const std::string& why) {
    if (end_reason_.empty()) end_reason_ = why;
  }

  std::shared_ptr<PolicyServer::Impl> server_;
  websocket::stream<beast::tcp_stream> ws_;
  std::optional<http::request_parser<http::string_body>> parser_;
  beast::flat_buffer http_buffer_, buffer_;
  std::string out_;
  std::string peer_, end_reason_;
  Connection conn_;
  bool accepted_ = false, busy_ = false, closing_ = false;
  int64_t answered_ = 0;
  Clock::time_point received_;
};

std::string PolicyServer::Impl::answer(Connection& c, std::string_view payload) {
  const auto t0 = Clock::now();
  const KeyMap& keys = options.keys;
  Request r = parse_request(decode_message(payload), keys, base.config());
  std::shared_ptr<const ServedAdapter> adapter;
  if (r.task) {
    if (!r.task->empty()) {
      adapter = registry->find(*r.task);
      if (!adapter) {
        std::string names;
        for (auto& n : registry->names()) names += (names.empty() ? "" : ", ") + n;
        OMLA_FAIL(keys.task, "no adapter named '" << *r.task << "' (served: " << (names.empty() ? "none" : names)
                                                  << "; \"\" = the base alone)");
      }
    }
  } else {
    adapter = registry->for_prompt(r.prompt);
    if (!adapter) adapter = registry->fixed();
  }
  // the history starts afresh on connect, on reset, and when the prompt or the adapter (or its version) changes
  if (!c.started || r.reset || r.prompt != c.prompt || adapter != c.adapter) {
    c.step.reset();
    if (!c.started || r.prompt != c.prompt) c.task = embeddings->get(r.prompt).to(base.device(), base.dtype());
    c.prompt = r.prompt;
    c.adapter = adapter;
    c.started = true;
  }
  if (r.seed) c.rng = Rng(*r.seed, r.seed_stream);
  // torch's OpenMP thread count is per thread: a new worker would otherwise use every core, and
  // several workers would oversubscribe them
  thread_local int torch_threads = 0;
  if (torch_threads != options.torch_threads) torch::set_num_threads(torch_threads = options.torch_threads);
  if (before_infer) before_infer();
  torch::Tensor action;  // (A,) float32
  {
    torch::NoGradGuard no_grad;
    model::Policy policy = base;  // shares the base's modules; the adapter is this copy's alone
    policy.set_adapter(adapter ? adapter->adapter : nullptr);
    for (auto& cam : r.inputs.cameras) cam = cam.to(base.device());
    action = c.step.act(policy, r.inputs, c.task, options.sample ? &c.rng : nullptr).to(torch::kFloat32).contiguous();
  }
  const double infer_ms = ms_since(t0);
  MessageWriter w;
  w.map(4);
  w.key("actions").ndarray("<f4", {1, action.numel()}, action.data_ptr<float>(), size_t(action.numel()) * 4);
  w.key("adapter");
  if (adapter) w.str(adapter->name);
  else w.nil();
  w.key("history").integer(c.step.steps());
  w.key("server_timing").map(c.prev_total_ms >= 0 ? 2 : 1).key("infer_ms").real(infer_ms);
  if (c.prev_total_ms >= 0) w.key("prev_total_ms").real(c.prev_total_ms);
  return w.take();
}

void PolicyServer::Impl::accept_next() {
  acceptor->async_accept(net::make_strand(ioc), [self = shared_from_this()](beast::error_code ec, tcp::socket socket) {
    if (ec == net::error::operation_aborted || !self->acceptor->is_open()) return;
    if (!ec) {
      auto session = std::make_shared<Session>(self, std::move(socket));
      {
        std::lock_guard<std::mutex> lock(self->state_mutex);
        self->sessions.remove_if([](const std::weak_ptr<Session>& s) { return s.expired(); });
        self->sessions.push_back(session);
      }
      session->start();
    }
    self->accept_next();
  });
}

void PolicyServer::Impl::schedule_log() {
  if (options.log_every_s <= 0) return;
  log_timer->expires_after(std::chrono::milliseconds(int64_t(options.log_every_s * 1000)));
  log_timer->async_wait([self = shared_from_this()](beast::error_code ec) {
    if (ec) return;
    std::vector<double> lat;
    {
      std::lock_guard<std::mutex> lock(self->latency_mutex);
      lat.swap(self->latencies_ms);
    }
    const double seconds = std::chrono::duration<double>(Clock::now() - self->period_start).count();
    self->period_start = Clock::now();
    if (!lat.empty() || self->active > 0) {
      char line[200];
      std::snprintf(line, sizeof line,
                    "%lld clients, %.1f req/s, p50 %.2f ms, p99 %.2f ms (last %.0f s), %lld requests, %lld errors",
                    (long long)self->active.load(), double(lat.size()) / std::max(seconds, 1e-9), percentile(lat, 0.5),
                    percentile(lat, 0.99), seconds, (long long)self->requests.load(), (long long)self->errors.load());
      self->log(line);
    }
    self->schedule_log();
  });
}

void PolicyServer::Impl::begin_stop() {
  std::list<std::weak_ptr<Session>> live;
  {
    std::lock_guard<std::mutex> lock(state_mutex);
    if (stopping) return;
    stopping = true;
    live = sessions;
  }
  poll_wake.notify_all();
  net::post(ioc, [self = shared_from_this(), live] {
    beast::error_code ec;
    if (self->acceptor) self->acceptor->close(ec);
    if (self->signals) self->signals->cancel(ec);
    if (self->log_timer) self->log_timer->cancel();
    for (auto& w : live)
      if (auto s = w.lock()) s->shutdown();
    self->log("stopping: no new connections; finishing the requests in flight");
  });
}

PolicyServer::PolicyServer(model::Policy base, ServeOptions options, Logger log) {
  if (!log) log = stderr_logger();
  OMLA_CHECK(options.port >= 0 && options.port <= 65535, "--port", "must be 0 to 65535, got " << options.port);
  OMLA_CHECK(options.max_clients >= 1, "--max-clients", "must be at least 1, got " << options.max_clients);
  OMLA_CHECK(options.max_message_mb > 0, "--max-message-mb", "must be positive, got " << options.max_message_mb);
  OMLA_CHECK(options.workers >= 0, "--workers", "must be at least 0, got " << options.workers);
  OMLA_CHECK(options.torch_threads >= 1, "--torch-threads", "must be at least 1, got " << options.torch_threads);
  OMLA_CHECK(options.poll_s > 0, "--poll", "must be positive, got " << options.poll_s);
  OMLA_CHECK(base.config().cameras >= 1 && base.config().cameras <= 2, "--base",
             "the server feeds one or two cameras (image, wrist_image); this policy has " << base.config().cameras);
  base.eval();
  impl_ = std::make_shared<Impl>(std::move(base), std::move(options), std::move(log));
}

PolicyServer::~PolicyServer() {
  stop();
  wait();
}

void PolicyServer::start(bool handle_signals) {
  Impl& s = *impl_;
  OMLA_CHECK(!s.started, "serve", "the server was started already");
  model::TextEncoderOptions text = s.options.text;
  text.dim = s.base.config().text_dim;
  s.embeddings = std::make_unique<model::TaskEmbeddings>(model::make_text_encoder(text));
  s.base_checksum = s.base.checksum();
  s.registry = std::make_unique<AdapterRegistry>(s.base, s.options.adapters_dir, s.options.adapter_file, s.log);
  torch::set_num_threads(s.options.torch_threads);
  // OpenBLAS's own threads on top of several workers oversubscribe the cores (paper preset, 4 clients on
  // 2 cores: 1 request/s with them, see docs/serve.md)
  set_blas_threads(s.options.torch_threads);

  beast::error_code ec;
  auto address = net::ip::make_address(s.options.host, ec);
  OMLA_CHECK(!ec, "--host", "'" << s.options.host << "' is not an IP address (" << ec.message() << ")");
  s.acceptor.emplace(s.ioc);
  tcp::endpoint endpoint(address, uint16_t(s.options.port));
  s.acceptor->open(endpoint.protocol(), ec);
  if (!ec) s.acceptor->set_option(net::socket_base::reuse_address(true), ec);
  if (!ec) s.acceptor->bind(endpoint, ec);
  if (!ec) s.acceptor->listen(net::socket_base::max_listen_connections, ec);
  OMLA_CHECK(!ec, "--port", "cannot listen on " << s.options.host << ":" << s.options.port << ": " << ec.message());
  s.bound_port = s.acceptor->local_endpoint().port();
  s.started = true;

  s.pool.emplace(size_t(resolve_threads(s.options.workers)));
  s.log_timer.emplace(s.ioc);
  if (handle_signals) {
    s.signals.emplace(s.ioc, SIGINT, SIGTERM);
    s.signals->async_wait([impl = impl_](beast::error_code ec, int signal) {
      if (ec) return;
      impl->log(std::string("got ") + (signal == SIGINT ? "SIGINT" : "SIGTERM"));
      impl->begin_stop();
    });
  }
  s.accept_next();
  s.schedule_log();
  const auto& cfg = s.base.config();
  s.log("serving " + cfg.preset + " policy (base " + s.base.checksum().substr(0, 12) + ", " +
        (s.options.sample ? "sampling" : "mode") + ", adapters: " + std::to_string(s.registry->names().size()) +
        ") on ws://" + s.options.host + ":" + std::to_string(s.bound_port) + " with " +
        std::to_string(resolve_threads(s.options.workers)) + " workers, at most " +
        std::to_string(s.options.max_clients) + " clients");
  s.io_thread = std::thread([impl = impl_] { impl->ioc.run(); });
  if (!s.options.adapters_dir.empty())
    s.poll_thread = std::thread([impl = impl_] {
      std::unique_lock<std::mutex> lock(impl->state_mutex);
      while (!impl->stopping) {
        impl->poll_wake.wait_for(lock, std::chrono::milliseconds(int64_t(impl->options.poll_s * 1000)));
        if (impl->stopping) break;
        lock.unlock();
        try {
          impl->registry->refresh();
        } catch (const std::exception& e) {
          impl->log(std::string("adapter scan failed: ") + e.what());
        }
        lock.lock();
      }
    });
}

int PolicyServer::port() const { return impl_->bound_port; }

void PolicyServer::stop() {
  if (impl_->started) impl_->begin_stop();
}

void PolicyServer::wait() {
  Impl& s = *impl_;
  if (!s.started || s.joined) return;
  if (s.io_thread.joinable()) s.io_thread.join();
  if (s.poll_thread.joinable()) s.poll_thread.join();
  s.pool->join();
  s.joined = true;
  s.log("stopped after " + std::to_string(s.requests.load()) + " requests on " + std::to_string(s.connections.load()) +
        " connections");
}

ServerStats PolicyServer::stats() const {
  return {impl_->connections.load(), impl_->active.load(), impl_->requests.load(), impl_->errors.load()};
}

AdapterRegistry& PolicyServer::adapters() {
  OMLA_CHECK(impl_->registry != nullptr, "serve", "the server is not started");
  return *impl_->registry;
}

void PolicyServer::set_before_infer(std::function<void()> hook) { impl_->before_infer = std::move(hook); }

nlohmann::json PolicyServer::metadata() const { return impl_->metadata_json(); }

}  // namespace omla::serve
