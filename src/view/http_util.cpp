#include "view/http_util.hpp"

#include "view/errors.hpp"
#include "view/front.hpp"

#include <arpa/inet.h>
#include <nlohmann/json.hpp>
#include <sys/stat.h>

#include <algorithm>
#include <charconv>
#include <fcntl.h>
#include <memory>
#include <unistd.h>

namespace d2e::view::detail {

namespace {

struct Fd {
  int fd = -1;
  ~Fd() {
    if (fd >= 0) ::close(fd);
  }
};

}  // namespace

void send_error(httplib::Response& res, int status, const std::string& message) {
  res.status = status;
  nlohmann::json j = {{"error", message}, {"status", status}};
  res.set_content(j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace), "application/json");
}

void send_json(httplib::Response& res, std::string json) {
  res.set_header("Cache-Control", "no-store");
  res.set_content(std::move(json), "application/json");
}

std::string content_type_for(const std::string& name) {
  auto ends = [&](const char* e) { return name.ends_with(e); };
  if (ends(".html")) return "text/html; charset=utf-8";
  if (ends(".js")) return "text/javascript; charset=utf-8";
  if (ends(".css")) return "text/css; charset=utf-8";
  if (ends(".json") || ends(".jsonl")) return "application/json";
  if (ends(".png")) return "image/png";
  if (ends(".jpg") || ends(".jpeg")) return "image/jpeg";
  if (ends(".svg")) return "image/svg+xml";
  if (ends(".mp4")) return "video/mp4";
  if (ends(".webm")) return "video/webm";
  if (ends(".mkv")) return "video/x-matroska";
  if (ends(".txt") || ends(".md")) return "text/plain; charset=utf-8";
  return "application/octet-stream";
}

int64_t int_param(const httplib::Request& req, const std::string& name, int64_t fallback) {
  if (!req.has_param(name)) return fallback;
  const std::string v = req.get_param_value(name);
  int64_t out = 0;
  auto [p, ec] = std::from_chars(v.data(), v.data() + v.size(), out);
  if (ec != std::errc() || p != v.data() + v.size())
    throw HttpError(400, "parameter " + name + " is not an integer: " + v);
  return out;
}

bool parse_byte_ranges(std::string_view v, std::vector<ByteRange>& out) {
  out.clear();
  auto trim = [](std::string_view x) {
    while (!x.empty() && (x.front() == ' ' || x.front() == '\t')) x.remove_prefix(1);
    while (!x.empty() && (x.back() == ' ' || x.back() == '\t')) x.remove_suffix(1);
    return x;
  };
  v = trim(v);
  const size_t eq = v.find('=');
  if (eq == std::string_view::npos) return false;
  std::string unit(trim(v.substr(0, eq)));
  for (auto& c : unit) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (unit != "bytes") return false;
  v.remove_prefix(eq + 1);
  auto number = [](std::string_view d, uint64_t& n) {
    if (d.empty() || !std::all_of(d.begin(), d.end(), [](char c) { return c >= '0' && c <= '9'; })) return false;
    auto [p, ec] = std::from_chars(d.data(), d.data() + d.size(), n);
    if (ec == std::errc::result_out_of_range) n = UINT64_MAX;  // saturate: digits only, so it is just large
    return true;
  };
  for (;;) {
    const size_t comma = v.find(',');
    std::string_view spec = trim(v.substr(0, comma));
    if (!spec.empty()) {  // RFC 9110 allows empty list elements
      const size_t dash = spec.find('-');
      if (dash == std::string_view::npos) return false;
      ByteRange r;
      std::string_view a = spec.substr(0, dash), b = spec.substr(dash + 1);
      if (a.empty()) {
        r.suffix = true;
        if (!number(b, r.last)) return false;
      } else {
        if (!number(a, r.first)) return false;
        if (b.empty()) r.open_end = true;
        else if (!number(b, r.last) || r.last < r.first) return false;
      }
      out.push_back(r);
    }
    if (comma == std::string_view::npos) break;
    v.remove_prefix(comma + 1);
  }
  return !out.empty();
}

bool host_allowed(std::string_view host, std::string_view bind_host, int port) {
  std::string h(host);
  for (auto& c : h) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  std::string name, port_part;
  if (h.starts_with('[')) {
    const size_t close = h.find(']');
    if (close == std::string::npos) return false;
    name = h.substr(0, close + 1);
    port_part = h.substr(close + 1);
  } else {
    const size_t colon = h.find(':');
    name = h.substr(0, colon);
    if (colon != std::string::npos) port_part = h.substr(colon);
  }
  if (!port_part.empty() && port_part != ":" + std::to_string(port)) return false;
  if (name.empty()) return false;
  unsigned char buf[16];
  if (name.front() == '[') {
    const std::string inner = name.substr(1, name.size() - 2);
    if (inet_pton(AF_INET6, inner.c_str(), buf) == 1) return true;
  } else if (inet_pton(AF_INET, name.c_str(), buf) == 1) {
    return true;
  }
  if (name == "localhost") return true;
  std::string b(bind_host);
  for (auto& c : b) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return name == b;
}

int open_regular(const std::string& path, const std::string& shown) {
  // O_NONBLOCK: opening a FIFO for reading would wait for a writer.
  int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC | O_NONBLOCK);
  if (fd < 0) throw HttpError(404, "cannot open: " + shown);
  struct stat st {};
  if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
    ::close(fd);
    throw HttpError(400, "not a regular file: " + shown);
  }
  return fd;
}

void require_regular(const std::filesystem::path& p, const std::string& shown) {
  std::error_code ec;
  auto st = std::filesystem::status(p, ec);
  if (ec || !std::filesystem::exists(st)) throw HttpError(404, "no such file: " + shown);
  if (!std::filesystem::is_regular_file(st)) throw HttpError(400, "not a regular file: " + shown);
}

void serve_file(const httplib::Request& req, httplib::Response& res, const std::string& path,
                const std::string& content_type) {
  auto fd = std::make_shared<Fd>();
  fd->fd = open_regular(path, std::filesystem::path(path).filename().string());
  struct stat st {};
  if (::fstat(fd->fd, &st) != 0) throw HttpError(404, "cannot open a file");
  const auto size = static_cast<uint64_t>(st.st_size);
  res.set_header("Accept-Ranges", "bytes");
  // The front renamed Range, so httplib neither answers a malformed one itself nor applies one:
  // a single range is answered here, clipped to the file (httplib 0.11 would announce the
  // unclipped length); several are answered with the whole file, which RFC 9110 allows.
  uint64_t begin = 0, count = size;
  if (req.has_header(kRangeHeader)) {
    std::vector<ByteRange> ranges;
    bool ok = parse_byte_ranges(req.get_header_value(kRangeHeader), ranges);
    if (ok && ranges.size() == 1) {
      const ByteRange& r = ranges.front();
      if (r.suffix) {
        ok = r.last > 0 && size > 0;
        count = std::min(size, r.last);
        begin = size - count;
      } else {
        ok = r.first < size;
        begin = r.first;
        count = ok ? (r.open_end || r.last >= size - 1 ? size : r.last + 1) - begin : 0;
      }
    }
    if (!ok) {
      res.status = 416;
      res.set_header("Content-Range", "bytes */" + std::to_string(size));
      send_error(res, 416, "range not satisfiable (the file has " + std::to_string(size) + " bytes)");
      return;
    }
    if (ranges.size() == 1) {
      res.status = 206;
      res.set_header("Content-Range", "bytes " + std::to_string(begin) + "-" + std::to_string(begin + count - 1) + "/" +
                                          std::to_string(size));
    }
  }
  if (count == 0) {
    res.set_content("", content_type);
    return;
  }
  res.set_content_provider(static_cast<size_t>(count), content_type,
                           [fd, begin, count](size_t offset, size_t length, httplib::DataSink& sink) {
                             constexpr size_t kBlock = 256 * 1024;
                             std::unique_ptr<char[]> buf(new char[kBlock]);
                             if (offset >= count) return false;
                             const uint64_t end = std::min<uint64_t>(count, offset + length);
                             while (offset < end) {
                               ssize_t n = ::pread(fd->fd, buf.get(), std::min<uint64_t>(kBlock, end - offset),
                                                   static_cast<off_t>(begin + offset));
                               if (n <= 0) return false;
                               if (!sink.write(buf.get(), static_cast<size_t>(n))) return false;
                               offset += static_cast<size_t>(n);
                             }
                             return true;
                           });
}

}  // namespace d2e::view::detail
