#include "owa/writer.hpp"

namespace d2e::owa {

const std::string_view kLibraryString = "mcap-owa-support 0.6.6; mcap 1.3.0; d2e 0.1.0";

namespace {
mcap::WriterOptions mcap_options(const WriterOptions& o) {
  mcap::WriterOptions m;
  m.profile = "owa";
  m.library = o.library;
  m.chunk_size = o.chunk_size;
  m.compression = o.compression;
  m.compression_level = o.compression_level;
  m.flush_interval_ms = o.flush_interval_ms;
  m.sync = o.sync;
  m.data_section_crc = false;  // like the reference (DataEnd crc 0)
  return m;
}
}  // namespace

Writer::Writer(const std::string& path, WriterOptions options)
    : path_(path), mcap_(std::make_unique<mcap::Writer>(path, mcap_options(options))) {}

Writer::~Writer() = default;

void Writer::write(std::string_view topic, uint64_t log_time, const AnyMessage& message) {
  scratch_.clear();
  append_json(scratch_, message);
  write_json(topic, type_info(type_of(message)).name, log_time, scratch_, log_time);
}

uint16_t Writer::ensure_schema(std::string_view type_name, std::string_view encoding, std::string_view data) {
  auto it = schemas_.find(type_name);
  if (it != schemas_.end()) return it->second;
  std::string_view d = data;
  if (d.empty()) {
    if (const TypeInfo* t = find_type(type_name); t && t->name == type_name) d = t->schema;
    else d = type_name;
  }
  uint16_t id = mcap_->add_schema(std::string(type_name), std::string(encoding), mcap::ByteBuffer(d.begin(), d.end()));
  schemas_.emplace(std::string(type_name), id);
  return id;
}

uint16_t Writer::ensure_channel(std::string_view topic, std::string_view type_name, std::string_view message_encoding) {
  auto it = channels_.find(topic);
  if (it != channels_.end()) {
    if (it->second.type != type_name)
      throw Error("OWAMcap writer (" + path_ + "): topic '" + std::string(topic) + "' already carries " +
                  it->second.type + ", cannot write " + std::string(type_name) +
                  " to it (one topic holds one message type)");
    return it->second.id;
  }
  uint16_t schema_id = ensure_schema(type_name);
  uint16_t id = mcap_->add_channel(std::string(topic), std::string(message_encoding), schema_id);
  channels_.emplace(std::string(topic), ChannelEntry{id, std::string(type_name)});
  return id;
}

void Writer::write_json(std::string_view topic, std::string_view type_name, uint64_t log_time, std::string_view json,
                        uint64_t publish_time) {
  uint16_t ch;
  auto it = channels_.find(topic);
  if (it != channels_.end() && it->second.type == type_name) ch = it->second.id;
  else ch = ensure_channel(topic, type_name);
  write_to_channel(ch, log_time, publish_time, json);
}

uint16_t Writer::ensure_channel_raw(std::string_view topic, std::string_view message_encoding,
                                    std::string_view schema_name, std::string_view schema_encoding,
                                    std::string_view schema_data) {
  auto it = channels_.find(topic);
  if (it != channels_.end()) {
    if (it->second.type != schema_name)
      throw Error("OWAMcap writer (" + path_ + "): topic '" + std::string(topic) + "' already carries " +
                  it->second.type + ", cannot write " + std::string(schema_name) +
                  " to it (one topic holds one message type)");
    return it->second.id;
  }
  uint16_t schema_id = 0;
  if (!schema_name.empty()) schema_id = ensure_schema(schema_name, schema_encoding, schema_data);
  uint16_t id = mcap_->add_channel(std::string(topic), std::string(message_encoding), schema_id);
  channels_.emplace(std::string(topic), ChannelEntry{id, std::string(schema_name)});
  return id;
}

void Writer::write_to_channel(uint16_t channel_id, uint64_t log_time, uint64_t publish_time, std::string_view json) {
  mcap::Message m;
  m.channel_id = channel_id;
  m.sequence = 0;
  m.log_time = log_time;
  m.publish_time = publish_time;
  m.data = mcap::ByteView(reinterpret_cast<const uint8_t*>(json.data()), json.size());
  mcap_->write(m);
  ++count_;
}

void Writer::write_metadata(const std::string& name, const std::map<std::string, std::string>& values) {
  mcap::Metadata md;
  md.name = name;
  md.metadata = mcap::StringMap(values.begin(), values.end());
  mcap_->write_metadata(md);
}

void Writer::close() {
  if (mcap_ && mcap_->is_open()) mcap_->close();
}

}  // namespace d2e::owa
