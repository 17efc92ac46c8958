#include "util/error.hpp"

#include <cinttypes>
#include <cstdio>
#include <functional>
#include <memory>
#include <new>
#include <optional>
#include <string>
#include <typeinfo>
#include <variant>

namespace d2e {

static std::string seconds_text(int64_t ns) {
  char buf[48];
  const char* sign = ns < 0 ? "-" : "";
  uint64_t a = ns < 0 ? static_cast<uint64_t>(-(ns + 1)) + 1 : static_cast<uint64_t>(ns);
  std::snprintf(buf, sizeof buf, "%s%" PRIu64 ".%09" PRIu64 " s", sign, a / 1000000000u, a % 1000000000u);
  return buf;
}

std::string format_error(const std::string& reason, const std::string& file, std::optional<uint64_t> byte_offset,
                         std::optional<int64_t> time_ns) {
  std::string s;
  if (!file.empty()) s += file + ": ";
  if (byte_offset) s += "at byte " + std::to_string(*byte_offset) + ": ";
  if (time_ns) s += "at " + seconds_text(*time_ns) + ": ";
  return s + reason;
}

Error::Error(std::string reason, std::string file, std::optional<uint64_t> byte_offset, std::optional<int64_t> time_ns)
    : std::runtime_error(format_error(reason, file, byte_offset, time_ns)),
      reason_(std::move(reason)),
      file_(std::move(file)),
      byte_offset_(byte_offset),
      time_ns_(time_ns) {}

Error::Error(KeepText, const std::string& what, std::string reason, std::string file,
             std::optional<uint64_t> byte_offset, std::optional<int64_t> time_ns)
    : std::runtime_error(what),
      reason_(std::move(reason)),
      file_(std::move(file)),
      byte_offset_(byte_offset),
      time_ns_(time_ns) {}

bool is_internal_error(const std::exception& e) {
  if (dynamic_cast<const std::invalid_argument*>(&e) || dynamic_cast<const std::out_of_range*>(&e)) return false;
  return dynamic_cast<const std::logic_error*>(&e) || dynamic_cast<const std::bad_alloc*>(&e) ||
         dynamic_cast<const std::bad_cast*>(&e) || dynamic_cast<const std::bad_typeid*>(&e) ||
         dynamic_cast<const std::bad_variant_access*>(&e) || dynamic_cast<const std::bad_optional_access*>(&e) ||
         dynamic_cast<const std::bad_function_call*>(&e) || dynamic_cast<const std::bad_weak_ptr*>(&e) ||
         dynamic_cast<const std::bad_exception*>(&e);
}

static int report_internal(const char* program, const char* what) {
  std::fprintf(stderr,
               "%s: internal error: %s\n"
               "%s: this is a bug in d2e, not a problem with your input; please report it with the command line "
               "and, if you can, the input files\n",
               program, what, program);
  return kExitInternal;
}

// libtorch's errors (c10::Error) append "Exception raised from ... (most recent call first):" and a
// stack of 15-20 frames to their message: a user sees the first line, not a backtrace.
static std::string without_backtrace(const char* what) {
  std::string s = what;
  const auto at = s.find("\nException raised from ");
  if (at != std::string::npos) s.resize(at);
  return s;
}

int report_exception(const char* program, std::exception_ptr e) {
  try {
    if (e) std::rethrow_exception(e);
    return report_internal(program, "report_exception called without an exception");
  } catch (const std::exception& x) {
    const std::string what = without_backtrace(x.what());
    if (is_internal_error(x)) return report_internal(program, what.c_str());
    std::fprintf(stderr, "%s: error: %s\n", program, what.c_str());
    return kExitBadInput;
  } catch (...) {
    return report_internal(program, "an exception that is not a std::exception");
  }
}

}  // namespace d2e
