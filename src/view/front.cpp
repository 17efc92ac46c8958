#include "view/front.hpp"

#include <arpa/inet.h>
#include <fmt/format.h>
#include <netinet/in.h>
#include <nlohmann/json.hpp>
#include <sys/epoll.h>
#include <sys/eventfd.h>
#include <sys/socket.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <fcntl.h>
#include <poll.h>
#include <stdexcept>
#include <unistd.h>
#include <unordered_map>

namespace d2e::view::detail {

namespace {

using Clock = std::chrono::steady_clock;

constexpr size_t kDrainBytes = 1 << 20;  // discarded after a refusal, at most
constexpr int kDrainMs = 1000;

bool iequals(std::string_view a, std::string_view b) {
  return a.size() == b.size() && std::equal(a.begin(), a.end(), b.begin(), [](char x, char y) {
           return std::tolower(static_cast<unsigned char>(x)) == std::tolower(static_cast<unsigned char>(y));
         });
}

bool is_tchar(char c) {  // RFC 9110 token characters
  if (std::isalnum(static_cast<unsigned char>(c))) return true;
  return std::strchr("!#$%&'*+-.^_`|~", c) != nullptr && c != '\0';
}

const char* reason(int status) {
  switch (status) {
    case 400: return "Bad Request";
    case 403: return "Forbidden";
    case 405: return "Method Not Allowed";
    case 408: return "Request Timeout";
    case 413: return "Content Too Large";
    case 414: return "URI Too Long";
    case 431: return "Request Header Fields Too Large";
    case 505: return "HTTP Version Not Supported";
    default: return "Error";
  }
}

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
  return s;
}

void endpoint(const sockaddr_storage& a, std::string& ip, int& port) {
  char buf[INET6_ADDRSTRLEN] = {};
  if (a.ss_family == AF_INET) {
    const auto& v4 = reinterpret_cast<const sockaddr_in&>(a);
    inet_ntop(AF_INET, &v4.sin_addr, buf, sizeof buf);
    port = ntohs(v4.sin_port);
  } else if (a.ss_family == AF_INET6) {
    const auto& v6 = reinterpret_cast<const sockaddr_in6&>(a);
    inet_ntop(AF_INET6, &v6.sin6_addr, buf, sizeof buf);
    port = ntohs(v6.sin6_port);
  }
  ip = buf;
}

// What httplib reads a request from: the forwarded head, then end of input (requests have no
// body). Writes go to the (non-blocking) socket, each waiting at most the write timeout for
// progress, and fail at once when the server stops.
class HeadStream final : public httplib::Stream {
 public:
  HeadStream(int fd, std::string head, int write_timeout_ms, const std::atomic<bool>& stopping)
      : fd_(fd), head_(std::move(head)), write_timeout_ms_(write_timeout_ms), stopping_(stopping) {}

  bool is_readable() const override { return pos_ < head_.size(); }
  bool is_writable() const override { return wait_writable(); }
  ssize_t read(char* ptr, size_t size) override {
    size = std::min(size, head_.size() - pos_);
    std::memcpy(ptr, head_.data() + pos_, size);
    pos_ += size;
    return static_cast<ssize_t>(size);
  }
  ssize_t write(const char* ptr, size_t size) override {
    for (;;) {
      if (stopping_) return -1;
      ssize_t n = ::send(fd_, ptr, size, MSG_NOSIGNAL | MSG_DONTWAIT);
      if (n >= 0) return n;
      if (errno == EINTR) continue;
      if (errno != EAGAIN && errno != EWOULDBLOCK) return -1;
      if (!wait_writable()) return -1;
    }
  }
  void get_remote_ip_and_port(std::string& ip, int& port) const override {
    sockaddr_storage a{};
    socklen_t len = sizeof a;
    if (::getpeername(fd_, reinterpret_cast<sockaddr*>(&a), &len) == 0) endpoint(a, ip, port);
  }
  void get_local_ip_and_port(std::string& ip, int& port) const override {
    sockaddr_storage a{};
    socklen_t len = sizeof a;
    if (::getsockname(fd_, reinterpret_cast<sockaddr*>(&a), &len) == 0) endpoint(a, ip, port);
  }
  socket_t socket() const override { return fd_; }

 private:
  bool wait_writable() const {
    const auto until = Clock::now() + std::chrono::milliseconds(write_timeout_ms_);
    while (!stopping_) {
      pollfd p{fd_, POLLOUT, 0};
      int r = ::poll(&p, 1, 100);
      if (r > 0) return (p.revents & (POLLERR | POLLHUP | POLLNVAL)) == 0;
      if (r < 0 && errno != EINTR) return false;
      if (Clock::now() >= until) return false;
    }
    return false;
  }

  int fd_;
  std::string head_;
  size_t pos_ = 0;
  int write_timeout_ms_;
  const std::atomic<bool>& stopping_;
};

}  // namespace

const std::string* RequestHead::find(std::string_view name, size_t* count) const {
  const std::string* found = nullptr;
  size_t n = 0;
  for (const auto& [k, v] : headers)
    if (iequals(k, name)) {
      if (!found) found = &v;
      ++n;
    }
  if (count) *count = n;
  return found;
}

Refusal parse_request_head(std::string_view bytes, const FrontLimits& limits, RequestHead& out) {
  if (bytes.size() > limits.max_head_bytes)
    return {431, "request head larger than " + std::to_string(limits.max_head_bytes) + " bytes", {}};
  if (bytes.find('\0') != std::string_view::npos) return {400, "request head holds a NUL byte", {}};
  if (!bytes.ends_with("\r\n\r\n")) return {400, "request head does not end with an empty line", {}};
  bytes.remove_suffix(2);  // each line now ends with CRLF
  size_t lines = 0;
  bool first = true;
  while (!bytes.empty()) {
    const size_t eol = bytes.find("\r\n");
    std::string_view line = bytes.substr(0, eol);
    bytes.remove_prefix(eol + 2);
    if (line.find_first_of("\r\n") != std::string_view::npos)
      return {400, "a line of the request head ends without CRLF", {}};
    if (first) {
      first = false;
      const size_t a = line.find(' '), b = line.rfind(' ');
      if (a == std::string_view::npos || a == b) return {400, "malformed request line", {}};
      out.method = std::string(line.substr(0, a));
      out.target = std::string(line.substr(a + 1, b - a - 1));
      out.version = std::string(line.substr(b + 1));
      if (out.method.empty() || !std::all_of(out.method.begin(), out.method.end(), is_tchar))
        return {400, "malformed request method", {}};
      if (out.target.size() > limits.max_target_bytes)
        return {414, "request target longer than " + std::to_string(limits.max_target_bytes) + " bytes", {}};
      if (out.target.empty() || out.target.find(' ') != std::string::npos) return {400, "malformed request target", {}};
      if (out.version != "HTTP/1.1" && out.version != "HTTP/1.0") {
        if (out.version.starts_with("HTTP/")) return {505, "only HTTP/1.0 and HTTP/1.1 are served", {}};
        return {400, "malformed request line", {}};
      }
      continue;
    }
    if (++lines > limits.max_header_lines)
      return {431, "more than " + std::to_string(limits.max_header_lines) + " header lines", {}};
    if (line.empty() || line.front() == ' ' || line.front() == '\t')
      return {400, "folded or empty header line", {}};  // obsolete line folding (RFC 9112 5.2)
    const size_t colon = line.find(':');
    if (colon == std::string_view::npos || colon == 0) return {400, "malformed header line", {}};
    std::string_view name = line.substr(0, colon);
    if (!std::all_of(name.begin(), name.end(), is_tchar)) return {400, "malformed header name", {}};
    out.headers.emplace_back(std::string(name), std::string(trim(line.substr(colon + 1))));
  }
  if (first) return {400, "empty request", {}};
  return {};
}

std::string forwarded_head(const RequestHead& head) {
  std::string s = head.method + " " + head.target + " " + head.version + "\r\n";
  for (const auto& [k, v] : head.headers) {
    if (iequals(k, kRangeHeader) || iequals(k, "Expect")) continue;
    s += iequals(k, "Range") ? std::string(kRangeHeader) : k;
    s += ": ";
    s += v;
    s += "\r\n";
  }
  s += "\r\n";
  return s;
}

struct Front::Conn {
  int fd;
  std::atomic<size_t>* open;
  std::string buf;  // received and not yet consumed
  Clock::time_point deadline, since;
  bool idle = false;  // between requests, no byte of the next one yet
  bool eof = false;   // the client has shut down its side
  bool draining = false;
  bool head_request = false;
  size_t drained = 0, served = 0;

  Conn(int f, std::atomic<size_t>* o) : fd(f), open(o) { ++*open; }
  ~Conn() {
    ::close(fd);
    --*open;
  }
};

Front::Front(FrontLimits limits, Check check, Process process)
    : limits_(limits), check_(std::move(check)), process_(std::move(process)) {}

Front::~Front() { stop(); }

void Front::start() {
  if (started_) return;
  epoll_fd_ = ::epoll_create1(EPOLL_CLOEXEC);
  wake_fd_ = ::eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
  if (epoll_fd_ < 0 || wake_fd_ < 0) throw std::runtime_error("owl view: cannot create an epoll set");
  epoll_event ev{};
  ev.events = EPOLLIN;
  ev.data.fd = wake_fd_;
  ::epoll_ctl(epoll_fd_, EPOLL_CTL_ADD, wake_fd_, &ev);
  stopping_ = false;
  started_ = true;
  poller_ = std::thread([this] { poll_loop(); });
  for (int i = 0; i < std::max(1, limits_.workers); ++i) workers_.emplace_back([this] { work_loop(); });
}

void Front::stop() {
  if (!started_) return;
  {
    std::lock_guard<std::mutex> l(work_mu_);  // a worker between its check and its wait still sees it
    stopping_ = true;
  }
  uint64_t one = 1;
  (void)!::write(wake_fd_, &one, sizeof one);
  work_cv_.notify_all();
  poller_.join();
  for (auto& t : workers_) t.join();
  workers_.clear();
  {
    std::lock_guard<std::mutex> l(inbox_mu_);
    inbox_.clear();
  }
  {
    std::lock_guard<std::mutex> l(work_mu_);
    work_.clear();
  }
  ::close(epoll_fd_);
  ::close(wake_fd_);
  epoll_fd_ = wake_fd_ = -1;
  started_ = false;
}

void Front::adopt(int fd) {
  if (!started_ || stopping_) {
    ::close(fd);
    return;
  }
  const int flags = ::fcntl(fd, F_GETFL);
  ::fcntl(fd, F_SETFL, flags | O_NONBLOCK);
  auto c = std::make_unique<Conn>(fd, &open_);
  c->since = Clock::now();
  c->deadline = c->since + std::chrono::milliseconds(limits_.head_timeout_ms);  // counted from the accept
  hand_to_poller(std::move(c));
}

void Front::hand_to_poller(std::unique_ptr<Conn> c) {
  {
    std::lock_guard<std::mutex> l(inbox_mu_);
    if (stopping_) return;  // c closes
    inbox_.push_back(std::move(c));
  }
  uint64_t one = 1;
  (void)!::write(wake_fd_, &one, sizeof one);
}

void Front::poll_loop() {
  std::unordered_map<int, std::unique_ptr<Conn>> waiting;
  std::vector<epoll_event> events(128);

  auto take = [&](int fd) {
    ::epoll_ctl(epoll_fd_, EPOLL_CTL_DEL, fd, nullptr);
    auto it = waiting.find(fd);
    auto c = std::move(it->second);
    waiting.erase(it);
    return c;
  };
  auto refuse = [&](Conn& c, const Refusal& r) {
    nlohmann::json j = {{"error", r.message}, {"status", r.status}};
    const std::string body = j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
    std::string resp = "HTTP/1.1 " + std::to_string(r.status) + " " + reason(r.status) +
                       "\r\nContent-Type: application/json\r\nContent-Length: " + std::to_string(body.size()) +
                       "\r\nConnection: close\r\n" + r.extra_headers + "\r\n";
    if (!c.head_request) resp += body;
    (void)!::send(c.fd, resp.data(), resp.size(), MSG_NOSIGNAL | MSG_DONTWAIT);  // small: fits the empty buffer
    ::shutdown(c.fd, SHUT_WR);
    c.draining = true;
    std::string().swap(c.buf);
    c.deadline = Clock::now() + std::chrono::milliseconds(kDrainMs);
  };
  // Reads what the socket has; false: close it. A complete, accepted head moves it to the workers.
  auto on_input = [&](Conn& c) {
    char tmp[16384];
    while (c.buf.size() <= limits_.max_head_bytes + 4 && !c.eof) {
      ssize_t n = ::recv(c.fd, tmp, sizeof tmp, 0);
      if (n > 0) {
        if (c.draining) {
          c.drained += static_cast<size_t>(n);
          if (c.drained > kDrainBytes) return false;
          continue;
        }
        if (c.idle) {
          c.idle = false;
          c.deadline = Clock::now() + std::chrono::milliseconds(limits_.head_timeout_ms);
        }
        c.buf.append(tmp, static_cast<size_t>(n));
        continue;
      }
      if (n == 0) {
        c.eof = true;
        break;
      }
      if (errno == EINTR) continue;
      if (errno == EAGAIN || errno == EWOULDBLOCK) break;
      return false;
    }
    if (c.draining) return !c.eof;
    // RFC 9112 2.2: empty lines before a request line are ignored.
    size_t skip = 0;
    while (c.buf.compare(skip, 2, "\r\n") == 0) skip += 2;
    if (skip) c.buf.erase(0, skip);
    const size_t end = c.buf.find("\r\n\r\n");
    if (end == std::string::npos || end + 4 > limits_.max_head_bytes) {
      if (c.buf.size() > limits_.max_head_bytes || (end != std::string::npos)) {
        refuse(c, {431, "request head larger than " + std::to_string(limits_.max_head_bytes) + " bytes", {}});
        return true;
      }
      return !c.eof;
    }
    RequestHead h;
    Refusal r = parse_request_head(std::string_view(c.buf).substr(0, end + 4), limits_, h);
    c.head_request = h.method == "HEAD";
    if (!r.status) r = check_(h);
    if (r.status) {
      refuse(c, r);
      return true;
    }
    std::string head = forwarded_head(h);
    c.buf.erase(0, end + 4);
    auto conn = take(c.fd);
    {
      std::lock_guard<std::mutex> l(work_mu_);
      work_.emplace_back(std::move(conn), std::move(head));
    }
    work_cv_.notify_one();
    return true;
  };

  while (!stopping_) {
    auto now = Clock::now();
    int64_t timeout = 1000;
    for (const auto& [fd, c] : waiting)
      timeout = std::min<int64_t>(
          timeout,
          std::max<int64_t>(0, std::chrono::duration_cast<std::chrono::milliseconds>(c->deadline - now).count()) + 1);
    const int n = ::epoll_wait(epoll_fd_, events.data(), static_cast<int>(events.size()), static_cast<int>(timeout));
    if (stopping_) break;
    for (int i = 0; i < n; ++i) {
      const int fd = events[static_cast<size_t>(i)].data.fd;
      if (fd == wake_fd_) {
        uint64_t v;
        (void)!::read(wake_fd_, &v, sizeof v);
        continue;
      }
      auto it = waiting.find(fd);
      if (it == waiting.end()) continue;
      if (!on_input(*it->second)) take(fd);
    }
    std::vector<std::unique_ptr<Conn>> arrived;
    {
      std::lock_guard<std::mutex> l(inbox_mu_);
      arrived.swap(inbox_);
    }
    for (auto& c : arrived) {
      const int fd = c->fd;
      epoll_event ev{};
      ev.events = EPOLLIN | EPOLLRDHUP;
      ev.data.fd = fd;
      if (::epoll_ctl(epoll_fd_, EPOLL_CTL_ADD, fd, &ev) != 0) continue;  // c closes
      waiting.emplace(fd, std::move(c));
      if (!waiting[fd]->buf.empty() && !on_input(*waiting[fd])) take(fd);  // a pipelined request
    }
    // Too many connections: close the oldest waiting ones, idle keep-alive connections first.
    while (open_.load() > limits_.max_connections && !waiting.empty()) {
      auto oldest = waiting.begin();
      for (auto it = waiting.begin(); it != waiting.end(); ++it)
        if (std::pair(!it->second->idle, it->second->since) < std::pair(!oldest->second->idle, oldest->second->since))
          oldest = it;
      take(oldest->first);
    }
    now = Clock::now();
    std::vector<int> expired;
    for (const auto& [fd, c] : waiting)
      if (c->deadline <= now) expired.push_back(fd);
    for (int fd : expired) {
      Conn& c = *waiting[fd];
      if (c.draining || c.idle || c.buf.empty()) {
        take(fd);
      } else {
        refuse(c, {408, fmt::format("request head not complete within {:g} s", limits_.head_timeout_ms / 1000.0), {}});
      }
    }
  }
  for (auto& [fd, c] : waiting) ::epoll_ctl(epoll_fd_, EPOLL_CTL_DEL, fd, nullptr);
}

void Front::work_loop() {
  for (;;) {
    std::unique_ptr<Conn> c;
    std::string head;
    {
      std::unique_lock<std::mutex> l(work_mu_);
      work_cv_.wait(l, [&] { return stopping_ || !work_.empty(); });
      if (stopping_) return;
      c = std::move(work_.front().first);
      head = std::move(work_.front().second);
      work_.pop_front();
    }
    const bool last = ++c->served >= limits_.max_requests_per_connection;
    bool closed = false, ok = false;
    {
      HeadStream s(c->fd, std::move(head), limits_.write_timeout_ms, stopping_);
      try {
        ok = process_(s, last, closed);
      } catch (...) {
        ok = false;
      }
    }
    if (!ok || closed || last || c->eof || stopping_) continue;  // c closes
    c->since = Clock::now();
    c->idle = c->buf.empty();
    c->deadline = c->since + std::chrono::milliseconds(c->idle ? limits_.keep_alive_ms : limits_.head_timeout_ms);
    hand_to_poller(std::move(c));
  }
}

}  // namespace d2e::view::detail
