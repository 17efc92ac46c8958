#include "capture/jsonl_sink.hpp"

#include <cerrno>
#include <cstring>
#include <nlohmann/json.hpp>

#include "capture/types.hpp"

namespace d2e::capture {

JsonlSink::JsonlSink(const std::string& path) : path_(path) {
  f_ = std::fopen(path.c_str(), "wb");
  if (!f_) throw CaptureError("cannot create " + path + ": " + std::strerror(errno));
}

JsonlSink::~JsonlSink() {
  if (f_) std::fclose(f_);
}

void JsonlSink::put(const std::string& line) {
  if (std::fwrite(line.data(), 1, line.size(), f_) != line.size() || std::fputc('\n', f_) == EOF)
    throw CaptureError("writing " + path_ + " failed at byte " + std::to_string(bytes_) + ": " +
                       std::strerror(errno));
  bytes_ += line.size() + 1;
}

void JsonlSink::write(const Event& e) {
  std::string line = R"({"topic":")";
  line += topic_of(e.body);
  line += R"(","schema":")";
  line += schema_of(e.body);
  line += R"(","log_time":)";
  line += std::to_string(e.log_time_ns);
  line += R"(,"message":)";
  line += to_owa_json(e.body);
  line += '}';
  put(line);
}

void JsonlSink::write_metadata(const std::string& name, const std::map<std::string, std::string>& values) {
  nlohmann::ordered_json j;
  j["metadata"] = name;
  j["values"] = values;
  put(j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace));
}

void JsonlSink::flush() {
  if (std::fflush(f_) != 0)
    throw CaptureError("writing " + path_ + " failed at byte " + std::to_string(bytes_) + ": " +
                       std::strerror(errno));
}

}  // namespace d2e::capture
