#include "conformance_support.hpp"

#include "mcap/codec.hpp"

#include <openssl/evp.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>

using namespace d2e;

namespace fs = std::filesystem;
using nlohmann::json;

namespace d2e::conformance {
namespace {

std::string read_text(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw std::runtime_error("cannot read " + path);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

uint64_t num(const json& v) { return std::stoull(v.get<std::string>()); }

mcap::ByteBuffer bytes(const json& v) {
  mcap::ByteBuffer out;
  for (auto& x : v) out.push_back(static_cast<uint8_t>(std::stoul(x.get<std::string>())));
  return out;
}

mcap::StringMap string_map(const json& v) {
  mcap::StringMap m;
  for (auto& [k, val] : v.items()) m[k] = val.get<std::string>();
  return m;
}

json field_map(const json& rec) {
  json m = json::object();
  for (auto& f : rec["fields"]) m[f[0].get<std::string>()] = f[1];
  return m;
}

json jbytes(mcap::ByteView b) {
  json a = json::array();
  for (uint8_t x : b) a.push_back(std::to_string(x));
  return a;
}
json jmap(const mcap::StringMap& m) {
  json o = json::object();
  for (auto& [k, v] : m) o[k] = v;
  return o;
}
template <typename K>
json jidmap(const std::map<K, uint64_t>& m) {
  json o = json::object();
  for (auto& [k, v] : m) o[std::to_string(k)] = std::to_string(v);
  return o;
}
std::string s(uint64_t v) { return std::to_string(v); }

json record(const char* type, std::vector<std::pair<std::string, json>> fields) {
  std::sort(fields.begin(), fields.end(), [](auto& a, auto& b) { return a.first < b.first; });
  json f = json::array();
  for (auto& [k, v] : fields) f.push_back(json::array({k, v}));
  return json{{"type", type}, {"fields", f}};
}

}  // namespace

std::vector<Variant> load_all() {
  std::vector<Variant> out;
  fs::path root = fs::path(D2E_SHARED_DIR) / "testdata" / "mcap-conformance";
  for (auto& dir : fs::directory_iterator(root)) {
    if (!dir.is_directory()) continue;
    for (auto& f : fs::directory_iterator(dir.path())) {
      if (f.path().extension() != ".json") continue;
      Variant v;
      v.name = f.path().stem().string();
      v.json_path = f.path().string();
      v.mcap_path = (f.path().parent_path() / (v.name + ".mcap")).string();
      json doc = json::parse(read_text(v.json_path));
      v.records = doc["records"];
      for (auto& feat : doc["meta"]["variant"]["features"]) v.features.insert(feat.get<std::string>());
      out.push_back(std::move(v));
    }
  }
  std::sort(out.begin(), out.end(), [](auto& a, auto& b) { return a.name < b.name; });
  return out;
}

LfsPointer read_lfs_pointer(const std::string& path) {
  LfsPointer p;
  std::string text = read_text(path);
  if (text.rfind("version https://git-lfs.github.com/spec/v1", 0) != 0) return p;
  p.is_pointer = true;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("oid sha256:", 0) == 0) p.sha256 = line.substr(11);
    if (line.rfind("size ", 0) == 0) p.size = std::stoull(line.substr(5));
  }
  return p;
}

std::string sha256_hex(const mcap::ByteBuffer& b) {
  unsigned char md[EVP_MAX_MD_SIZE];
  unsigned int n = 0;
  EVP_Digest(b.data(), b.size(), md, &n, EVP_sha256(), nullptr);
  static const char* hex = "0123456789abcdef";
  std::string out;
  for (unsigned i = 0; i < n; ++i) {
    out += hex[md[i] >> 4];
    out += hex[md[i] & 15];
  }
  return out;
}

mcap::WriterOptions writer_options(const Variant& v) {
  auto has = [&](const char* f) { return v.features.count(f) > 0; };
  mcap::WriterOptions o;
  for (auto& r : v.records)
    if (r["type"] == "Header") {
      json f = field_map(r);
      o.profile = f["profile"].get<std::string>();
      o.library = f["library"].get<std::string>();
    }
  o.chunked = has("ch");
  o.chunk_size = uint64_t{1} << 40;  // the suite writes everything into one chunk
  o.compression = mcap::Compression::None;
  o.message_indexes = has("mx");
  o.chunk_indexes = has("chx");
  o.statistics = has("st");
  o.repeat_schemas = has("rsh");
  o.repeat_channels = has("rch");
  o.attachment_indexes = has("ax");
  o.metadata_indexes = has("mdx");
  o.summary_offsets = has("sum");
  if (has("pad")) o.record_padding = {0x01, 0xff, 0xff};
  return o;
}

mcap::ByteBuffer write_variant(const Variant& v) {
  auto sink = std::make_unique<mcap::BufferSink>();
  auto* out = sink.get();
  mcap::Writer w(std::move(sink), writer_options(v));
  for (auto& r : v.records) {
    std::string type = r["type"];
    json f = field_map(r);
    if (type == "Schema") {
      w.add_schema(mcap::Schema{static_cast<uint16_t>(num(f["id"])), f["name"], f["encoding"], bytes(f["data"])});
    } else if (type == "Channel") {
      w.add_channel(mcap::Channel{static_cast<uint16_t>(num(f["id"])), static_cast<uint16_t>(num(f["schema_id"])),
                                  f["topic"], f["message_encoding"], string_map(f["metadata"])});
    } else if (type == "Message") {
      mcap::ByteBuffer data = bytes(f["data"]);
      w.write(mcap::Message{static_cast<uint16_t>(num(f["channel_id"])), static_cast<uint32_t>(num(f["sequence"])),
                            num(f["log_time"]), num(f["publish_time"]), data});
    } else if (type == "Attachment") {
      mcap::ByteBuffer data = bytes(f["data"]);
      w.write_attachment(
          mcap::Attachment{num(f["log_time"]), num(f["create_time"]), f["name"], f["media_type"], data, 0});
    } else if (type == "Metadata") {
      w.write_metadata(mcap::Metadata{f["name"], string_map(f["metadata"])});
    }
  }
  w.close();
  return out->bytes;
}

json to_json(uint8_t opcode, mcap::ByteView body) {
  using mcap::Opcode;
  switch (static_cast<Opcode>(opcode)) {
    case Opcode::Header: {
      auto r = mcap::decode_header(body);
      return record("Header", {{"profile", r.profile}, {"library", r.library}});
    }
    case Opcode::Footer: {
      auto r = mcap::decode_footer(body);
      return record("Footer", {{"summary_start", s(r.summary_start)},
                               {"summary_offset_start", s(r.summary_offset_start)},
                               {"summary_crc", s(r.summary_crc)}});
    }
    case Opcode::Schema: {
      auto r = mcap::decode_schema(body);
      return record("Schema", {{"id", s(r.id)}, {"name", r.name}, {"encoding", r.encoding}, {"data", jbytes(r.data)}});
    }
    case Opcode::Channel: {
      auto r = mcap::decode_channel(body);
      return record("Channel", {{"id", s(r.id)},
                                {"schema_id", s(r.schema_id)},
                                {"topic", r.topic},
                                {"message_encoding", r.message_encoding},
                                {"metadata", jmap(r.metadata)}});
    }
    case Opcode::Message: {
      auto r = mcap::decode_message(body);
      return record("Message", {{"channel_id", s(r.channel_id)},
                                {"sequence", s(r.sequence)},
                                {"log_time", s(r.log_time)},
                                {"publish_time", s(r.publish_time)},
                                {"data", jbytes(r.data)}});
    }
    case Opcode::ChunkIndex: {
      auto r = mcap::decode_chunk_index(body);
      return record("ChunkIndex", {{"message_start_time", s(r.message_start_time)},
                                   {"message_end_time", s(r.message_end_time)},
                                   {"chunk_start_offset", s(r.chunk_start_offset)},
                                   {"chunk_length", s(r.chunk_length)},
                                   {"message_index_offsets", jidmap(r.message_index_offsets)},
                                   {"message_index_length", s(r.message_index_length)},
                                   {"compression", r.compression},
                                   {"compressed_size", s(r.compressed_size)},
                                   {"uncompressed_size", s(r.uncompressed_size)}});
    }
    case Opcode::Attachment: {
      auto r = mcap::decode_attachment(body);
      return record("Attachment", {{"log_time", s(r.log_time)},
                                   {"create_time", s(r.create_time)},
                                   {"name", r.name},
                                   {"media_type", r.media_type},
                                   {"data", jbytes(r.data)}});
    }
    case Opcode::AttachmentIndex: {
      auto r = mcap::decode_attachment_index(body);
      return record("AttachmentIndex", {{"offset", s(r.offset)},
                                        {"length", s(r.length)},
                                        {"log_time", s(r.log_time)},
                                        {"create_time", s(r.create_time)},
                                        {"data_size", s(r.data_size)},
                                        {"name", r.name},
                                        {"media_type", r.media_type}});
    }
    case Opcode::Statistics: {
      auto r = mcap::decode_statistics(body);
      return record("Statistics", {{"message_count", s(r.message_count)},
                                   {"schema_count", s(r.schema_count)},
                                   {"channel_count", s(r.channel_count)},
                                   {"attachment_count", s(r.attachment_count)},
                                   {"metadata_count", s(r.metadata_count)},
                                   {"chunk_count", s(r.chunk_count)},
                                   {"message_start_time", s(r.message_start_time)},
                                   {"message_end_time", s(r.message_end_time)},
                                   {"channel_message_counts", jidmap(r.channel_message_counts)}});
    }
    case Opcode::Metadata: {
      auto r = mcap::decode_metadata(body);
      return record("Metadata", {{"name", r.name}, {"metadata", jmap(r.metadata)}});
    }
    case Opcode::MetadataIndex: {
      auto r = mcap::decode_metadata_index(body);
      return record("MetadataIndex", {{"offset", s(r.offset)}, {"length", s(r.length)}, {"name", r.name}});
    }
    case Opcode::SummaryOffset: {
      auto r = mcap::decode_summary_offset(body);
      return record("SummaryOffset", {{"group_opcode", s(r.group_opcode)},
                                      {"group_start", s(r.group_start)},
                                      {"group_length", s(r.group_length)}});
    }
    case Opcode::DataEnd: {
      auto r = mcap::decode_data_end(body);
      return record("DataEnd", {{"data_section_crc", s(r.data_section_crc)}});
    }
    default: return nullptr;  // Chunk, MessageIndex and unknown records are not listed by the suite
  }
}

}  // namespace d2e::conformance
