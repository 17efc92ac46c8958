// The recorder's event sink: an OWAMcap file written with the owa library's writer (profile
// "owa", the reference's schemas and topics, zstd chunks). to_owa_message() is the one place
// where the capture side's plain event structs become owa message types.
//
// Crash safety: the open chunk is closed and handed to the kernel once its first message is
// flush_interval_ms old (poll() is called at least every 100 ms by the recording's writer
// thread), so kill -9 loses at most about that much; `owl mcap recover` restores the summary.
#pragma once

#include "capture/events.hpp"
#include "owa/messages.hpp"

#include <memory>
#include <string>

namespace d2e::owa {
class Writer;
}

namespace d2e::capture {

// The OWA message of an event (topic: topic_of(body)).
owa::AnyMessage to_owa_message(const EventBody& body);

class OwaMcapSink : public EventSink {
 public:
  // Creates (truncates) path; throws on error.
  explicit OwaMcapSink(const std::string& path, uint64_t flush_interval_ms = 900);
  ~OwaMcapSink() override;
  void write(const Event& event) override;
  void write_metadata(const std::string& name, const std::map<std::string, std::string>& values) override;
  void poll() override;
  void flush() override;
  void close() override;  // writes the summary; the file is complete afterwards
  uint64_t bytes_written() const override;

 private:
  std::string path_;
  std::unique_ptr<owa::Writer> writer_;
};

}  // namespace d2e::capture
