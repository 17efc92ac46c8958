// INTERIM event sink: one JSON object per line, until the OWAMcap writer (src/owa) exists.
//   {"metadata":"<name>","values":{"k":"v",...}}
//   {"topic":"keyboard","schema":"desktop/KeyboardEvent","log_time":<ns>,"message":{<OWA JSON>}}
// "message" is byte-for-byte the OWA payload that the .mcap will hold.
#pragma once

#include <cstdio>
#include <string>

#include "capture/events.hpp"

namespace d2e::capture {

class JsonlSink : public EventSink {
 public:
  explicit JsonlSink(const std::string& path);  // throws CaptureError
  ~JsonlSink() override;
  void write(const Event& event) override;
  void write_metadata(const std::string& name, const std::map<std::string, std::string>& values) override;
  void flush() override;  // throws CaptureError on a write error (e.g. disk full)
  uint64_t bytes_written() const override { return bytes_; }

 private:
  void put(const std::string& line);
  std::string path_;
  std::FILE* f_ = nullptr;
  uint64_t bytes_ = 0;
};

}  // namespace d2e::capture
