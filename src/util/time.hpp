// The two kinds of time in d2e and the one place they convert.
//
// uint64_t nanoseconds since the Unix epoch: MCAP log_time and publish_time, as the MCAP spec
//   defines them (mcap::Message, owa::McapMessage, Reader::start_time()/end_time(), the
//   --start/--end of `owl mcap cat`).
// int64_t nanoseconds: everything else -- video pts_ns, durations and intervals, the times of
//   capture and data events (capture::Event::log_time_ns, data::Event), screen MediaRef pts_ns.
//
// Code that moves a time from one kind to the other calls these two functions (a log time
// beyond INT64_MAX, the year 2262, is not a real recording's time; the conversion is the plain
// two's-complement cast, as before).
#pragma once

#include <cstdint>

namespace d2e {

// An MCAP log/publish time as the signed nanoseconds the rest of d2e computes with.
constexpr int64_t log_time_to_ns(uint64_t log_time) { return static_cast<int64_t>(log_time); }

// Signed nanoseconds (a capture or data event's time) as an MCAP log/publish time.
constexpr uint64_t ns_to_log_time(int64_t ns) { return static_cast<uint64_t>(ns); }

}  // namespace d2e
