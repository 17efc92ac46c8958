// Internal to d2e_view: not part of its API.
// Answering httplib requests.
#pragma once

#include <cstdint>
#include <filesystem>
#include <httplib.h>
#include <string>
#include <string_view>
#include <vector>

namespace d2e::view::detail {

// A file's bytes, read in blocks as the client takes them (memory does not grow with the file),
// with HTTP range requests (the Range header arrives renamed to front.hpp's kRangeHeader): one
// satisfiable range gives 206 and that range (clipped to the file), an unsatisfiable or malformed
// one 416 with "Content-Range: bytes */SIZE", several ranges the whole file (200). Only a regular
// file is served (HttpError 400 otherwise; a FIFO is not even opened for long).
void serve_file(const httplib::Request& req, httplib::Response& res, const std::string& path,
                const std::string& content_type);

// {"error": message} with this status.
void send_error(httplib::Response& res, int status, const std::string& message);
void send_json(httplib::Response& res, std::string json);

// Content-Type for a file name ("video/mp4", "text/html; charset=utf-8", ...).
std::string content_type_for(const std::string& name);

// One range of a Range header: first-last, first- (last absent) or -suffix.
struct ByteRange {
  bool suffix = false;           // -N: the last `last` bytes
  bool open_end = false;         // N-: from first to the end
  uint64_t first = 0, last = 0;  // values above 2^64-1 saturate
};
// "bytes=" (case-insensitive) and a comma-separated list of ranges; false when malformed
// (another unit, no range, a range whose last byte precedes its first).
bool parse_byte_ranges(std::string_view value, std::vector<ByteRange>& out);

// Whether a request's Host header names this server: an IP address literal, "localhost" or the
// bind name itself (case-insensitive), with no port or with `port`. A page that reaches the
// server through DNS rebinding sends a name of its own, which fails. Empty: refused.
bool host_allowed(std::string_view host, std::string_view bind_host, int port);

// Opens a file for reading; only a regular file (a FIFO or a device is refused without blocking
// on it). Throws HttpError 404 when it cannot be opened, 400 when it is not a regular file; `shown`
// names it in the message.
int open_regular(const std::string& path, const std::string& shown);
// Throws HttpError 400 unless p is a regular file (links followed), 404 when it is missing.
void require_regular(const std::filesystem::path& p, const std::string& shown);

// A query parameter as an integer; throws HttpError 400 when it is not one.
int64_t int_param(const httplib::Request& req, const std::string& name, int64_t fallback);

}  // namespace d2e::view::detail
