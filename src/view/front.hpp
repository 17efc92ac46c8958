// Internal to d2e_view: not part of its API.
// The connection layer in front of httplib. httplib (Debian's 0.11, a compiled library) reads a
// request head on a worker thread, line by line, with only a per-read timeout and no bound on a
// line's length: a client sending one header line every few seconds holds a worker for as long
// as it likes, and a long line (or a body read as the next request line) is buffered whole.
// Here one thread reads the heads of all connections at once (epoll, non-blocking sockets),
// each within a total deadline and a size limit, checks them (Host, method, no body), and only
// a complete, accepted head goes to a worker, which hands it to httplib's request processing.
// Idle keep-alive connections wait in the same poller, not on a worker.
//
// Requests have no body (the viewer is read-only): a head announcing one is refused before
// anything of the body is read. Every refusal answers {"error","status"} with Connection: close,
// then reads and discards at most 1 MiB for at most 1 s (so the client sees the answer rather
// than a reset), then closes.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstddef>
#include <deque>
#include <functional>
#include <httplib.h>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>
#include <thread>
#include <utility>
#include <vector>

namespace d2e::view::detail {

struct FrontLimits {
  int workers = 32;                   // threads running requests
  int head_timeout_ms = 10000;        // a request head must be complete this long after its first byte
  int keep_alive_ms = 2000;           // an idle connection waits this long for its next request
  int write_timeout_ms = 5000;        // a response write that makes no progress this long ends the connection
  size_t max_head_bytes = 32 * 1024;  // request line + headers
  size_t max_header_lines = 100;
  size_t max_target_bytes = 8192;  // the request target (path and query)
  size_t max_connections = 512;    // open at once; beyond, the oldest waiting connection is closed
  size_t max_requests_per_connection = 100;
};

struct RequestHead {
  std::string method, target, version;
  std::vector<std::pair<std::string, std::string>> headers;  // names as sent, values trimmed
  // The value of header `name` (case-insensitive); nullptr if absent. `count` gets how many there are.
  const std::string* find(std::string_view name, size_t* count = nullptr) const;
};

// A refusal of a request head: status 0 accepts it.
struct Refusal {
  int status = 0;
  std::string message;
  std::string extra_headers;  // "Name: value\r\n" lines
};

// Parses a head (the bytes up to and including the blank line). Returns a refusal (400, 414,
// 431) when it is malformed or too large.
Refusal parse_request_head(std::string_view bytes, const FrontLimits& limits, RequestHead& out);

// The head as httplib gets it: request line and headers, with `Range` renamed to kRangeHeader
// (httplib answers a Range it cannot parse with a bare 416 before any handler runs; serve_file
// parses it instead) and Expect dropped (there is no body to continue with).
inline constexpr const char* kRangeHeader = "X-Owl-Range";
std::string forwarded_head(const RequestHead& head);

class Front {
 public:
  // check: decides on a parsed head (status 0 accepts). process: runs httplib's request
  // processing on a stream that yields the forwarded head; returns false when the connection
  // cannot go on; connection_closed is set when it must close.
  using Check = std::function<Refusal(const RequestHead&)>;
  using Process = std::function<bool(httplib::Stream&, bool close_connection, bool& connection_closed)>;

  Front(FrontLimits limits, Check check, Process process);
  ~Front();
  Front(const Front&) = delete;
  Front& operator=(const Front&) = delete;

  void start();
  // Takes ownership of an accepted socket (called from the accepting thread).
  void adopt(int fd);
  // Closes every connection and waits for the requests running (writes stop at once).
  void stop();

  size_t open_connections() const { return open_.load(); }

 private:
  struct Conn;
  void poll_loop();
  void work_loop();
  void hand_to_poller(std::unique_ptr<Conn> c);

  FrontLimits limits_;
  Check check_;
  Process process_;
  int epoll_fd_ = -1, wake_fd_ = -1;
  std::atomic<bool> stopping_{false};
  std::atomic<size_t> open_{0};
  bool started_ = false;
  std::thread poller_;
  std::vector<std::thread> workers_;

  std::mutex inbox_mu_;
  std::vector<std::unique_ptr<Conn>> inbox_;  // new and returning connections, for the poller

  std::mutex work_mu_;
  std::condition_variable work_cv_;
  std::deque<std::pair<std::unique_ptr<Conn>, std::string>> work_;  // accepted: connection, forwarded head
};

}  // namespace d2e::view::detail
