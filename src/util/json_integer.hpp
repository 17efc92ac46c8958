// A JSON value as a C++ integer, checked. nlohmann::json's get<int64_t>() (or any integer type) on a
// number the parser stored as a double — 1.5, 1e30, or an integer literal too long for 64 bits such as
// 115292150460684604606846976 — is a float-to-integer conversion out of range: undefined behaviour,
// found by fuzz_safetensors_reader. Every integer read from a file d2e did not write goes through this.
#pragma once

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdint>
#include <limits>
#include <optional>
#include <type_traits>

namespace d2e {

// The value of `v` when it is a JSON integer inside T's range; nullopt for anything else (a string, null,
// a float, an integer out of range). With `integral_floats`, a float with an integral value inside the
// range (512.0) is accepted too.
template <class T>
std::optional<T> json_integer(const nlohmann::json& v, bool integral_floats = false) {
  static_assert(std::is_integral_v<T> && !std::is_same_v<T, bool>);
  using L = std::numeric_limits<T>;
  if (v.is_number_unsigned()) {
    const uint64_t u = v.get<uint64_t>();
    if (u > static_cast<uint64_t>(L::max())) return std::nullopt;
    return static_cast<T>(u);
  }
  if (v.is_number_integer()) {  // signed storage: a negative value (nlohmann keeps non-negatives unsigned)
    const int64_t i = v.get<int64_t>();
    if constexpr (std::is_signed_v<T>) {
      if (i < static_cast<int64_t>(L::min()) || i > static_cast<int64_t>(L::max())) return std::nullopt;
    } else {
      if (i < 0 || static_cast<uint64_t>(i) > static_cast<uint64_t>(L::max())) return std::nullopt;
    }
    return static_cast<T>(i);
  }
  if (integral_floats && v.is_number_float()) {
    const double d = v.get<double>();
    // L::max() + 1 is a power of two, exact as a double; every double below it and integral fits
    const double hi = static_cast<double>(L::max() / 2 + 1) * 2.0;
    if (!(d >= static_cast<double>(L::min()) && d < hi) || std::floor(d) != d) return std::nullopt;
    return static_cast<T>(d);
  }
  return std::nullopt;
}

}  // namespace d2e
