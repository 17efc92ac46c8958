// Test helper: everything in an OWAMcap file, read back with the owa library's reader.
#pragma once

#include "owa/reader.hpp"

#include <map>
#include <string>
#include <vector>

namespace d2e::testing {

struct OwaMessage {
  std::string topic;
  uint64_t log_time = 0;
  owa::AnyMessage message;
};

struct OwaFile {
  std::string profile;
  bool has_summary = false;
  std::vector<OwaMessage> messages;  // in file order
  std::map<std::string, std::map<std::string, std::string>> metadata;

  template <class T>
  std::vector<T> all(const std::string& topic) const {
    std::vector<T> out;
    for (const auto& m : messages)
      if (m.topic == topic) out.push_back(std::get<T>(m.message));
    return out;
  }
};

inline OwaFile read_owamcap(const std::string& path) {
  OwaFile f;
  owa::Reader r(path);
  f.profile = r.profile();
  f.has_summary = r.has_summary();
  owa::ReadFilter filter;
  filter.file_order = true;
  auto c = r.messages(filter);
  owa::McapMessage m;
  while (c.next(m)) {
    auto d = m.decode();
    if (!d) throw std::runtime_error(path + ": unknown message type " + std::string(m.schema_name));
    f.messages.push_back({std::string(m.topic), m.log_time, std::move(*d)});
  }
  for (auto& md : r.metadata()) f.metadata[md.name] = {md.metadata.begin(), md.metadata.end()};
  return f;
}

}  // namespace d2e::testing
