// Helper for the MCAP interoperability tests (tests/interop/*.mjs) and the fuzz
// seed corpus (scripts/fuzz.sh).
//
//   mcap_interop_tool write OUT [--compression zstd|lz4|none] [--unchunked] [--small]
//       [--expect JSON]
//     Writes a deterministic MCAP file with d2e's writer: four schemas/channels
//     (one schemaless), JSON, binary (every byte value), empty and large
//     payloads, out-of-order log times, attachments and metadata. --expect also
//     writes the canonical JSON of what was written (from memory, not from the file).
//   mcap_interop_tool dump IN [--stream]
//     Reads IN with the indexed Reader (default) or the StreamReader and prints the
//     canonical JSON of its content (see canonical() below). Exit 1 on errors.
//
// Canonical JSON (the node scripts produce the same bytes): keys sorted, no
// spaces, integers that may exceed 2^53 as decimal strings, byte strings as
// lowercase hex; schemas and channels sorted by id, messages sorted by
// (log_time, channel_id, sequence), attachments and metadata sorted by their
// own canonical text. The readers must also yield messages in log-time order
// (checked here for the indexed reader).
#include "mcap/codec.hpp"
#include "mcap/errors.hpp"
#include "mcap/reader.hpp"
#include "mcap/stream_reader.hpp"
#include "mcap/writer.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iostream>
#include <map>
#include <string>
#include <tuple>
#include <vector>

using namespace d2e;

namespace {

using nlohmann::json;

std::string hex(mcap::ByteView b) {
  static const char* digits = "0123456789abcdef";
  std::string s;
  s.reserve(b.size() * 2);
  for (uint8_t c : b) {
    s.push_back(digits[c >> 4]);
    s.push_back(digits[c & 15]);
  }
  return s;
}

mcap::ByteView bytes_of(const std::string& s) { return {reinterpret_cast<const uint8_t*>(s.data()), s.size()}; }

json string_map(const mcap::StringMap& m) {
  json j = json::object();
  for (auto& [k, v] : m) j[k] = v;
  return j;
}

// What a reader saw (or a writer wrote), before canonical ordering.
struct Content {
  std::map<uint16_t, json> schemas, channels;
  std::vector<std::tuple<uint64_t, uint16_t, uint32_t, json>> messages;
  std::vector<std::string> attachments, metadata;

  void schema(const mcap::Schema& s) {
    json j = {{"id", s.id}, {"name", s.name}, {"encoding", s.encoding}, {"data", hex(s.data)}};
    add_unique(schemas, s.id, std::move(j), "schema");
  }
  void channel(const mcap::Channel& c) {
    json j = {{"id", c.id},
              {"schema_id", c.schema_id},
              {"topic", c.topic},
              {"message_encoding", c.message_encoding},
              {"metadata", string_map(c.metadata)}};
    add_unique(channels, c.id, std::move(j), "channel");
  }
  void message(const mcap::Message& m) {
    json j = {{"channel_id", m.channel_id},
              {"sequence", m.sequence},
              {"log_time", std::to_string(m.log_time)},
              {"publish_time", std::to_string(m.publish_time)},
              {"data", hex(m.data)}};
    messages.emplace_back(m.log_time, m.channel_id, m.sequence, std::move(j));
  }
  void attachment(const mcap::Attachment& a) {
    json j = {{"name", a.name},
              {"media_type", a.media_type},
              {"log_time", std::to_string(a.log_time)},
              {"create_time", std::to_string(a.create_time)},
              {"data", hex(a.data)}};
    attachments.push_back(j.dump());
  }
  void meta(const mcap::Metadata& m) {
    json j = {{"name", m.name}, {"metadata", string_map(m.metadata)}};
    metadata.push_back(j.dump());
  }

  // Schemas and channels may be seen twice (data section and summary): they must agree.
  static void add_unique(std::map<uint16_t, json>& into, uint16_t id, json j, const char* what) {
    auto [it, inserted] = into.emplace(id, j);
    if (!inserted && it->second != j)
      throw std::runtime_error(std::string("two different ") + what + " records with id " + std::to_string(id));
  }

  std::string canonical() {
    json out = json::object();
    out["schemas"] = json::array();
    for (auto& [id, j] : schemas) out["schemas"].push_back(j);
    out["channels"] = json::array();
    for (auto& [id, j] : channels) out["channels"].push_back(j);
    std::stable_sort(messages.begin(), messages.end(), [](const auto& a, const auto& b) {
      return std::tie(std::get<0>(a), std::get<1>(a), std::get<2>(a)) <
             std::tie(std::get<0>(b), std::get<1>(b), std::get<2>(b));
    });
    out["messages"] = json::array();
    for (auto& m : messages) out["messages"].push_back(std::get<3>(m));
    std::sort(attachments.begin(), attachments.end());
    std::sort(metadata.begin(), metadata.end());
    out["attachments"] = json::array();
    for (auto& a : attachments) out["attachments"].push_back(json::parse(a));
    out["metadata"] = json::array();
    for (auto& m : metadata) out["metadata"].push_back(json::parse(m));
    return out.dump();
  }
};

// ------------------------------------------------------------------ write

// Deterministic pseudo-random bytes (xorshift), compressible enough to be realistic.
struct Rng {
  uint64_t s;
  explicit Rng(uint64_t seed) : s(seed * 0x9E3779B97F4A7C15ull + 1) {}
  uint64_t next() {
    s ^= s << 13;
    s ^= s >> 7;
    s ^= s << 17;
    return s;
  }
};

int write_file(const std::string& path, const std::string& compression, bool unchunked, bool small,
               const std::string& expect_path) {
  auto c = mcap::parse_compression(compression);
  if (!c) throw std::runtime_error("unknown compression '" + compression + "' (zstd, lz4, none)");
  mcap::WriterOptions opt;
  opt.profile = "d2e-interop";
  opt.compression = *c;
  opt.chunked = !unchunked;
  opt.chunk_size = small ? 4096 : 64 * 1024;
  mcap::Writer w(path, opt);
  Content expect;

  auto add_schema = [&](uint16_t id, std::string name, std::string enc, mcap::ByteBuffer data) {
    mcap::Schema s{id, std::move(name), std::move(enc), std::move(data)};
    w.add_schema(s);
    expect.schema(s);
  };
  auto add_channel = [&](uint16_t id, uint16_t schema, std::string topic, std::string enc, mcap::StringMap md) {
    mcap::Channel ch{id, schema, std::move(topic), std::move(enc), std::move(md)};
    w.add_channel(ch);
    expect.channel(ch);
  };
  std::string key_schema = R"({"type":"object","properties":{"event_type":{"type":"string"},"vk":{"type":"integer"}}})";
  mcap::ByteBuffer all_bytes;
  for (int i = 0; i < 512; ++i) all_bytes.push_back(static_cast<uint8_t>(i));
  add_schema(1, "desktop/KeyboardEvent", "jsonschema", mcap::ByteBuffer(key_schema.begin(), key_schema.end()));
  add_schema(2, "bin/Frame", "protobuf", all_bytes);
  add_schema(7, "ros/Empty", "ros2msg", {});
  add_channel(1, 1, "keyboard", "json", {{"unit", "ns"}, {"source", "xinput2"}});
  add_channel(2, 2, "screen", "protobuf", {});
  add_channel(3, 7,
              "/\xc3\xbcnic\xc3\xb6"
              "de/topic",
              "cdr", {{"k\xc3\xa9y", "v\xc3\xa0lue"}, {"empty", ""}});
  add_channel(9, 0, "raw", "application/octet-stream", {});

  const uint64_t base = 1'700'000'000'123'456'789ull;  // nanoseconds: well beyond 2^53
  const int n = small ? 60 : 3000;
  Rng rng(42);
  std::vector<uint8_t> buf;
  for (int i = 0; i < n; ++i) {
    mcap::Message m;
    m.sequence = static_cast<uint32_t>(i);
    m.log_time = base + uint64_t(i) * 1'000'000;
    std::string text;
    switch (i % 4) {
      case 0: {
        m.channel_id = 1;
        text = R"({"event_type":")" + std::string(i % 8 ? "press" : "release") + R"(","vk":)" +
               std::to_string(65 + i % 26) + R"(,"timestamp":)" + std::to_string(m.log_time) + "}";
        buf.assign(text.begin(), text.end());
        break;
      }
      case 1: {
        m.channel_id = 2;
        size_t size = (i % 500 == 1 && !small) ? 150'000 : size_t(rng.next() % (small ? 300 : 3000));
        buf.resize(size);
        for (size_t k = 0; k < size; ++k) buf[k] = static_cast<uint8_t>((k * 7 + (rng.next() & 3)) & 0xff);
        break;
      }
      case 2: {
        m.channel_id = 3;
        m.log_time -= 5'500'000;  // earlier than its neighbours: chunks overlap in time
        buf.clear();
        for (int k = 0; k < 256; ++k) buf.push_back(static_cast<uint8_t>(255 - k));
        break;
      }
      default: {
        m.channel_id = 9;
        if (i % 3 == 0) m.log_time -= 1'000'000;  // same log time as the message before
        buf.resize(i % 12 == 3 ? 0 : 1 + i % 40, static_cast<uint8_t>(i));
        break;
      }
    }
    m.publish_time = m.log_time + 17 + i % 5;
    m.data = buf;
    w.write(m);
    expect.message(m);
    if (i == n / 3) {
      mcap::ByteBuffer calib(small ? 100 : 10'000);
      for (size_t k = 0; k < calib.size(); ++k) calib[k] = static_cast<uint8_t>(rng.next());
      mcap::Attachment a{base + 5, base - 1000, "calibration.bin", "application/octet-stream", calib, 0};
      w.write_attachment(a);
      expect.attachment(a);
      mcap::Metadata md{"recording", {{"host", "d2e-test"}, {"version", "1"}, {"empty", ""}}};
      w.write_metadata(md);
      expect.meta(md);
    }
    if (i == 2 * n / 3) {
      std::string notes = "notes for the interop test\n\xe2\x9c\x93\n";
      mcap::Attachment a{base + 99, 0, "notes.txt", "text/plain", bytes_of(notes), 0};
      w.write_attachment(a);
      expect.attachment(a);
      mcap::Attachment e{base + 100, base + 100, "empty", "", {}, 0};
      w.write_attachment(e);
      expect.attachment(e);
      mcap::Metadata md{"empty-map", {}};
      w.write_metadata(md);
      expect.meta(md);
    }
  }
  w.close();
  if (!expect_path.empty()) {
    std::ofstream f(expect_path, std::ios::binary);
    f << expect.canonical() << "\n";
    if (!f) throw std::runtime_error("cannot write " + expect_path);
  }
  return 0;
}

// ------------------------------------------------------------------- dump

std::string dump_indexed(const std::string& path) {
  mcap::ReaderOptions ro;
  ro.verify_crcs = true;
  mcap::Reader r(path, ro);
  Content c;
  for (auto& [id, s] : r.schemas()) c.schema(s);
  for (auto& [id, ch] : r.channels()) c.channel(ch);
  auto cursor = r.messages();
  mcap::MessageView v;
  uint64_t last = 0;
  size_t count = 0;
  while (cursor.next(v)) {
    if (count++ && v.message.log_time < last)
      throw std::runtime_error("indexed reader yielded messages out of log-time order");
    last = v.message.log_time;
    c.message(v.message);
  }
  if (r.statistics() && r.statistics()->message_count != count)
    throw std::runtime_error("statistics say " + std::to_string(r.statistics()->message_count) +
                             " messages, the reader yielded " + std::to_string(count));
  mcap::ByteBuffer storage;
  for (auto& ai : r.attachment_indexes()) c.attachment(r.read_attachment(ai, storage));
  for (auto& mi : r.metadata_indexes()) c.meta(r.read_metadata(mi));
  return c.canonical();
}

std::string dump_stream(const std::string& path) {
  mcap::FileSource src(path);
  mcap::StreamReader sr(src);
  Content c;
  mcap::RecordRef rec;
  while (sr.next(rec)) {
    switch (rec.op()) {
      case mcap::Opcode::Schema: c.schema(mcap::decode_schema(rec.body)); break;
      case mcap::Opcode::Channel: c.channel(mcap::decode_channel(rec.body)); break;
      case mcap::Opcode::Message: c.message(mcap::decode_message(rec.body)); break;
      case mcap::Opcode::Attachment: c.attachment(mcap::decode_attachment(rec.body)); break;
      case mcap::Opcode::Metadata: c.meta(mcap::decode_metadata(rec.body)); break;
      default: break;
    }
  }
  if (!sr.reached_footer()) throw std::runtime_error("stream reader ended without a Footer");
  return c.canonical();
}

int usage() {
  std::cerr << "usage: mcap_interop_tool write OUT [--compression zstd|lz4|none] [--unchunked] [--small] "
               "[--expect JSON]\n"
               "       mcap_interop_tool dump IN [--stream]\n";
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string> args(argv + 1, argv + argc);
  if (args.size() < 2) return usage();
  try {
    if (args[0] == "write") {
      std::string compression = "zstd", expect;
      bool unchunked = false, small = false;
      for (size_t i = 2; i < args.size(); ++i) {
        if (args[i] == "--compression" && i + 1 < args.size()) compression = args[++i];
        else if (args[i] == "--expect" && i + 1 < args.size()) expect = args[++i];
        else if (args[i] == "--unchunked") unchunked = true;
        else if (args[i] == "--small") small = true;
        else return usage();
      }
      return write_file(args[1], compression, unchunked, small, expect);
    }
    if (args[0] == "dump") {
      bool stream = args.size() > 2 && args[2] == "--stream";
      if (args.size() > 3 || (args.size() == 3 && !stream)) return usage();
      std::cout << (stream ? dump_stream(args[1]) : dump_indexed(args[1])) << "\n";
      return 0;
    }
    return usage();
  } catch (const std::exception& e) {
    std::cerr << "mcap_interop_tool: " << e.what() << "\n";
    return 1;
  }
}
