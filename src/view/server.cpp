#include "view/server.hpp"

#include "media/image.hpp"
#include "media/video_reader.hpp"
#include "owa/media_ref.hpp"
#include "view/assets.hpp"
#include "view/datasets.hpp"
#include "view/errors.hpp"
#include "view/front.hpp"
#include "view/http_util.hpp"
#include "view/paths.hpp"
#include "view/recording.hpp"
#include "view/video.hpp"

#include <nlohmann/json.hpp>
#include <sys/socket.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <httplib.h>
#include <sstream>
#include <thread>

namespace fs = std::filesystem;

#ifndef D2E_VERSION
#define D2E_VERSION "0"
#endif

namespace d2e::view {

using detail::send_error;
using detail::send_json;

namespace {

// httplib's server with its connection handling replaced by the Front (front.hpp): the accepting
// thread hands each socket over at once, and the Front calls httplib's request processing.
class HttpServer : public httplib::Server {
 public:
  detail::Front* front = nullptr;
  bool process(httplib::Stream& s, bool close_connection, bool& connection_closed) {
    return process_request(s, close_connection, connection_closed, nullptr);
  }
  // httplib listens with a backlog of 5: a burst of connections beyond it has its SYNs dropped,
  // and each waits for a retransmission (1 s, then 3 s). Listening again widens it.
  void widen_backlog() { ::listen(svr_sock_, SOMAXCONN); }

 private:
  bool process_and_close_socket(socket_t sock) override {  // httplib's (private) virtual
    front->adopt(sock);
    return true;
  }
};

// Runs each task at once on the accepting thread: the only task httplib queues is handing a
// socket over, which the Front does without blocking.
struct InlineQueue : httplib::TaskQueue {
  void enqueue(std::function<void()> fn) override { fn(); }
  void shutdown() override {}
};

constexpr int64_t kMaxBinMs = 3'600'000;
constexpr int kMaxFrameSide = 1920;

}  // namespace

struct Server::Impl {
  ServerOptions opt;
  Root root;
  HttpServer http;
  RecordingCache recordings;
  VideoCache videos;
  FslCache fsl;
  int port = -1;
  std::unique_ptr<detail::Front> front;
  std::atomic<bool> running{false}, stop_requested{false};

  explicit Impl(ServerOptions o) : opt(std::move(o)), root(opt.root), videos(opt.cache_dir) {
    // One file as PATH: serve it and the video it references, nothing else of its folder.
    if (root.single_file() && fs::path(root.default_entry()).extension() == ".mcap") {
      try {
        auto idx = recordings.get((root.dir() / root.default_entry()).string());
        if (!idx->video_path.empty()) root.allow(fs::canonical(idx->video_path));
      } catch (const std::exception&) {
        // not a readable recording (the page says so): only the file itself is served
      }
    }
    detail::FrontLimits limits;
    limits.workers = std::max(2, opt.threads);
    limits.head_timeout_ms = opt.head_timeout_ms;
    limits.max_connections = opt.max_connections;
    limits.keep_alive_ms = 2000;
    front = std::make_unique<detail::Front>(
        limits, [this](const detail::RequestHead& h) { return check(h); },
        [this](httplib::Stream& s, bool close, bool& closed) { return http.process(s, close, closed); });
    http.front = front.get();
  }

  // What the Front decides on a request head, before anything else happens: a foreign Host
  // (DNS rebinding) is refused first, then any method but GET and HEAD, then any body.
  detail::Refusal check(const detail::RequestHead& h) const {
    size_t hosts = 0;
    const std::string* host = h.find("Host", &hosts);
    if (hosts > 1) return {400, "more than one Host header", {}};
    if (!host || !detail::host_allowed(*host, opt.host, port)) return {403, "unexpected Host header", {}};
    if (h.method != "GET" && h.method != "HEAD")
      return {405, "the viewer is read-only: only GET and HEAD are served", "Allow: GET, HEAD\r\n"};
    size_t lengths = 0;
    const std::string* length = h.find("Content-Length", &lengths);
    if (h.find("Transfer-Encoding") || lengths > 1 || (length && *length != "0"))
      return {413, "requests with a body are not accepted (the viewer is read-only)", {}};
    return {};
  }

  using Handler = std::function<void(const httplib::Request&, httplib::Response&)>;

  // Every handler answers errors as JSON and never takes the server down.
  void get(const std::string& pattern, Handler h) {
    http.Get(pattern, [h = std::move(h)](const httplib::Request& req, httplib::Response& res) {
      try {
        h(req, res);
      } catch (const HttpError& e) {
        send_error(res, e.status(), e.what());
      } catch (const std::logic_error& e) {
        if (dynamic_cast<const std::invalid_argument*>(&e) || dynamic_cast<const std::out_of_range*>(&e))
          send_error(res, 400, e.what());
        else send_error(res, 500, std::string("internal error: ") + e.what());
      } catch (const std::bad_alloc&) {
        send_error(res, 500, "internal error: out of memory");
      } catch (const std::exception& e) {
        send_error(res, 422, e.what());  // a file that is there but cannot be read as asked
      }
    });
  }

  std::string param(const httplib::Request& req, const std::string& name) {
    if (!req.has_param(name)) throw HttpError(400, "missing parameter " + name);
    return req.get_param_value(name);
  }
  fs::path file_param(const httplib::Request& req, const std::string& name = "path") {
    return root.resolve(param(req, name));
  }
  fs::path regular_file(const httplib::Request& req, const std::string& name = "path") {
    fs::path p = file_param(req, name);
    detail::require_regular(p, req.get_param_value(name));  // a FIFO would block its reader
    return p;
  }

  // The video a request names: a recording's (.mcap) or a video file itself.
  fs::path video_of(const fs::path& p) {
    if (p.extension() != ".mcap") return p;
    auto idx = recordings.get(p.string());
    if (idx->video_path.empty()) throw HttpError(404, "the recording references no video: " + root.relative(p));
    fs::path v = root.resolve_reference(idx->video_path);
    std::error_code ec;
    if (!fs::is_regular_file(v, ec))
      throw HttpError(422, "the recording's video is not a regular file: " + root.relative(v));
    return v;
  }

  void routes() {
    http.new_task_queue = [] { return new InlineQueue; };
    // httplib's default sets SO_REUSEPORT, which lets a second `owl view` listen on the same port
    // (the kernel then splits the connections between the two). SO_REUSEADDR alone still allows
    // a restart while old connections are in TIME_WAIT, but not two listeners.
    http.set_socket_options([](socket_t sock) {
      int yes = 1;
      ::setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
    });
    http.set_keep_alive_timeout(2);  // only announced (Keep-Alive: timeout=2): the Front keeps the time
    http.set_keep_alive_max_count(100);
    http.set_payload_max_length(0);  // bodies never reach httplib (the Front refuses them)
    http.set_exception_handler([](const httplib::Request&, httplib::Response& res, std::exception_ptr) {
      send_error(res, 500, "internal error");
    });

    auto asset = [](const std::string& name, httplib::Response& res) {
      for (const auto& a : detail::embedded_assets())
        if (a.name == name) {
          res.set_content(std::string(a.data), detail::content_type_for(name));
          return;
        }
      throw HttpError(404, "no such page file: " + name);
    };
    get("/", [asset](const httplib::Request&, httplib::Response& res) { asset("index.html", res); });
    get(R"(/static/([A-Za-z0-9_.-]+))",
        [asset](const httplib::Request& req, httplib::Response& res) { asset(req.matches[1], res); });

    get("/api/config", [this](const httplib::Request&, httplib::Response& res) {
      nlohmann::json j = {
          {"root", root.dir().filename().string()}, {"default", root.default_entry()}, {"version", D2E_VERSION}};
      send_json(res, j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace));
    });
    get("/api/list", [this](const httplib::Request& req, httplib::Response& res) {
      fs::path d = req.has_param("path") ? root.resolve(req.get_param_value("path")) : root.dir();
      send_json(res, list_json(root, d));
    });
    get("/api/recording", [this](const httplib::Request& req, httplib::Response& res) {
      fs::path p = regular_file(req);
      auto idx = recordings.get(p.string());
      std::string video_rel;
      std::string video_error;
      if (!idx->video_path.empty()) {
        try {
          video_rel = root.relative(root.resolve_reference(idx->video_path));
        } catch (const HttpError& e) {
          video_error = e.what();
        }
      }
      auto j = nlohmann::json::parse(index_json(*idx, root.relative(p), video_rel));
      j["video_error"] = video_error;
      send_json(res, j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace));
    });
    get("/api/events", [this](const httplib::Request& req, httplib::Response& res) {
      fs::path p = regular_file(req);
      auto idx = recordings.get(p.string());
      EventQuery q;
      q.from = detail::int_param(req, "from", idx->t_begin);
      q.to = detail::int_param(req, "to", q.from + 10'000'000'000);
      q.limit = static_cast<size_t>(std::clamp<int64_t>(detail::int_param(req, "limit", 20000), 1, 200000));
      if (req.has_param("topics")) {
        std::stringstream ss(req.get_param_value("topics"));
        std::string t;
        while (std::getline(ss, t, ','))
          if (!t.empty()) q.topics.push_back(t);
      }
      send_json(res, events_json(*idx, q));
    });
    get("/api/video_info", [this](const httplib::Request& req, httplib::Response& res) {
      fs::path v = video_of(regular_file(req));
      auto pv = videos.get(v.string());
      nlohmann::json j = {{"url", "/api/video?path=" + httplib::detail::encode_query_param(root.relative(v))},
                          {"video", root.relative(v)},
                          {"start_ns", pv->start_ns},
                          {"transcoded", pv->transcoded},
                          {"codec", pv->source_codec},
                          {"width", pv->width},
                          {"height", pv->height},
                          {"frames", pv->frames},
                          {"size", pv->size}};
      send_json(res, j.dump());
    });
    get("/api/video", [this](const httplib::Request& req, httplib::Response& res) {
      fs::path v = video_of(regular_file(req));
      auto pv = videos.get(v.string());
      res.set_header("Cache-Control", "no-cache");
      detail::serve_file(req, res, pv->path, "video/mp4");
    });
    get("/api/frame", [this](const httplib::Request& req, httplib::Response& res) {
      fs::path v = video_of(regular_file(req));
      media::VideoReader r(v.string());
      const auto& info = r.info();
      int64_t pts = detail::int_param(req, "pts_ns", info.begin_ns);
      // At most kMaxFrameSide on either side: the width asked for, and the height that keeps the
      // aspect ratio, both scaled down together when that height is larger (a 2x8192 video at
      // width 320 would be 1.3 M rows, 1.2 GB of RGB).
      int64_t w = std::clamp<int64_t>(detail::int_param(req, "width", 320), 16, kMaxFrameSide);
      int64_t h = info.width > 0 && info.height > 0 ? w * info.height / info.width : w;
      if (h > kMaxFrameSide) {
        w = std::max<int64_t>(2, w * kMaxFrameSide / h);
        h = kMaxFrameSide;
      }
      w = std::max<int64_t>(2, w & ~int64_t(1));
      h = std::max<int64_t>(2, h & ~int64_t(1));
      media::Image img = r.frame_at(pts, {media::PixelFormat::RGB24, static_cast<int>(w), static_cast<int>(h)});
      owa::Image out{img.width, img.height, 3, std::vector<uint8_t>(img.data.begin(), img.data.end())};
      auto jpg = owa::encode_jpeg(out, 80);
      res.set_content(std::string(jpg.begin(), jpg.end()), "image/jpeg");
    });
    get("/api/compare", [this](const httplib::Request& req, httplib::Response& res) {
      const int64_t bin_ms = detail::int_param(req, "bin_ms", 50);
      if (bin_ms < 1 || bin_ms > kMaxBinMs)
        throw HttpError(400, "bin_ms must be between 1 and " + std::to_string(kMaxBinMs) + " (one hour), not " +
                                 std::to_string(bin_ms));
      fs::path gt = regular_file(req, "gt"), pred = regular_file(req, "pred");
      auto j = nlohmann::json::parse(compare_json(gt.string(), pred.string(), static_cast<int>(bin_ms)));
      j["gt"] = root.relative(gt);
      j["pred"] = root.relative(pred);
      send_json(res, j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace));
    });
    get("/api/run", [this](const httplib::Request& req, httplib::Response& res) {
      fs::path p = file_param(req);
      if (fs::is_directory(p)) p = root.resolve(root.relative(p / "metrics.jsonl"));
      detail::require_regular(p, root.relative(p));
      int64_t off = detail::int_param(req, "offset", 0);
      send_json(res, run_json(p.string(), static_cast<uint64_t>(std::max<int64_t>(0, off))));
    });
    get("/api/event_dataset", [this](const httplib::Request& req, httplib::Response& res) {
      send_json(res, event_dataset_json(root, file_param(req)));
    });
    get("/api/labels", [this](const httplib::Request& req, httplib::Response& res) {
      fs::path except = req.has_param("path") ? regular_file(req) : fs::path();
      send_json(res, label_files_json(root, except));
    });
    get("/api/fsl", [this](const httplib::Request& req, httplib::Response& res) {
      send_json(res, fsl.summary_json(file_param(req).string()));
    });
    get("/api/fsl/sequence", [this](const httplib::Request& req, httplib::Response& res) {
      int64_t i = detail::int_param(req, "index", 0);
      if (i < 0) throw HttpError(400, "index must not be negative");
      send_json(res, fsl.sequence_json(root, file_param(req).string(), static_cast<size_t>(i)));
    });
    get(R"(/files/(.+))", [this](const httplib::Request& req, httplib::Response& res) {
      fs::path p = root.resolve(std::string(req.matches[1]));
      detail::require_regular(p, root.relative(p));
      detail::serve_file(req, res, p.string(), detail::content_type_for(p.filename().string()));
    });
  }
};

Server::Server(ServerOptions options) : impl_(std::make_unique<Impl>(std::move(options))) { impl_->routes(); }

Server::~Server() { stop(); }

int Server::bind() {
  auto& i = *impl_;
  errno = 0;
  if (i.opt.port == 0) i.port = i.http.bind_to_any_port(i.opt.host);
  else i.port = i.http.bind_to_port(i.opt.host, i.opt.port) ? i.opt.port : -1;
  if (i.port < 0) {
    const int e = errno;
    const std::string where = i.opt.host + ":" + std::to_string(i.opt.port);
    if (e == EADDRINUSE)
      throw d2e::Error("cannot listen on " + where +
                       ": the port is in use (another owl view? pick another with --port, "
                       "or --port 0 for any free one)");
    throw d2e::Error("cannot listen on " + where + ": " + (e ? std::string(std::strerror(e)) + " " : std::string()) +
                     "(in use, or not an address of this machine)");
  }
  i.http.widen_backlog();
  return i.port;
}

void Server::run() {
  auto& i = *impl_;
  if (i.port < 0) bind();
  i.running = true;
  if (!i.stop_requested) {
    i.front->start();
    i.http.listen_after_bind();
    i.front->stop();  // every connection closed, the requests running finished
  }
  i.running = false;
}

void Server::stop() {
  if (!impl_) return;
  auto& i = *impl_;
  i.stop_requested = true;
  // httplib's stop() does nothing before its listening loop has begun: wait for it.
  while (i.running && !i.http.is_running()) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  i.http.stop();
}

int Server::port() const { return impl_->port; }

std::string Server::url() const {
  const std::string& h = impl_->opt.host;
  std::string host = h.find(':') != std::string::npos ? "[" + h + "]" : h;
  if (host == "0.0.0.0") host = "127.0.0.1";
  return "http://" + host + ":" + std::to_string(impl_->port) + "/";
}

}  // namespace d2e::view
