// Option checks shared by the `owl idm` commands: a value out of range is bad usage (exit 2).
#pragma once

#include <CLI/CLI.hpp>
#include <fmt/format.h>

#include <cmath>
#include <string>

namespace owl {

// A finite number from lo to hi (CLI::Range lets NaN through: every comparison with NaN is false).
inline CLI::Validator finite_range(double lo, double hi) {
  return CLI::Validator(
      [lo, hi](std::string& text) -> std::string {
        double v = 0;
        if (!CLI::detail::lexical_cast(text, v)) return "'" + text + "' is not a number";
        if (!std::isfinite(v) || v < lo || v > hi) return fmt::format("{} is not a number from {} to {}", text, lo, hi);
        return {};
      },
      fmt::format("NUMBER in [{} - {}]", lo, hi));
}

// As finite_range, and above lo (lo itself excluded).
inline CLI::Validator finite_above(double lo, double hi) {
  return CLI::Validator(
      [lo, hi](std::string& text) -> std::string {
        double v = 0;
        if (!CLI::detail::lexical_cast(text, v)) return "'" + text + "' is not a number";
        if (!std::isfinite(v) || v <= lo || v > hi)
          return fmt::format("{} is not a number above {} and at most {}", text, lo, hi);
        return {};
      },
      fmt::format("NUMBER in ({} - {}]", lo, hi));
}

}  // namespace owl
