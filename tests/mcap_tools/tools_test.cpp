// info, cat, doctor and recover on files written here and on the real OWA recordings.
#include "../mcap/test_files.hpp"
#include "mcap/codec.hpp"
#include "mcap/stream_reader.hpp"
#include "mcap_tools/cat.hpp"
#include "mcap_tools/doctor.hpp"
#include "mcap_tools/info.hpp"
#include "mcap_tools/recover.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cstring>
#include <sstream>

using namespace d2e;
using namespace mcap_test;
using nlohmann::json;

namespace {

std::string cat_to_string(mcap::Reader& r, mcap_tools::CatOptions o) {
  char* buf = nullptr;
  size_t len = 0;
  std::FILE* f = open_memstream(&buf, &len);
  mcap_tools::cat(r, o, f);
  std::fclose(f);
  std::string s(buf, len);
  std::free(buf);
  return s;
}

std::string sample_path(const TempDir& d, size_t n = 1000) {
  auto p = d.file("s.mcap");
  mcap::WriterOptions o;
  o.chunk_size = 4096;
  mcap::Writer w(p, o);
  write_sample(w, n);
  w.write_metadata({"m", {{"a", "b"}}});
  w.close();
  return p;
}

TEST(Info, DescribesChannelsCountsAndCompression) {
  TempDir d;
  auto p = sample_path(d);
  auto info = mcap_tools::inspect_file(p);
  EXPECT_EQ(info.message_count, 1000u);
  ASSERT_EQ(info.channels.size(), 3u);
  uint64_t sum = 0;
  for (auto& c : info.channels) sum += c.messages;
  EXPECT_EQ(sum, 1000u);
  EXPECT_EQ(info.channels[0].schema_name, "test/Event");
  EXPECT_TRUE(info.channels[1].schema_name.empty());
  ASSERT_EQ(info.compression.size(), 1u);
  EXPECT_EQ(info.compression[0].name, "zstd");
  EXPECT_LT(info.compression[0].compressed_bytes, info.compression[0].uncompressed_bytes);
  EXPECT_EQ(info.metadata.size(), 1u);
  std::string text = mcap_tools::format_info(info);
  EXPECT_NE(text.find("messages:    1000"), std::string::npos) << text;
  EXPECT_NE(text.find("zstd: ["), std::string::npos) << text;
}

TEST(Info, RealOwaRecordings) {
  auto info = mcap_tools::inspect_file(std::string(D2E_SHARED_DIR) + "/testdata/owamcap/0.5.1.mcap");
  EXPECT_EQ(info.header.profile, "owa");
  EXPECT_EQ(info.message_count, 267u);
  EXPECT_EQ(info.channels.size(), 6u);
  EXPECT_EQ(info.header.library, "mcap-owa-support 0.5.1; mcap 1.3.0");
}

TEST(Cat, JsonLinesAreExactAndOnePerLine) {
  TempDir d;
  auto p = d.file("j.mcap");
  {
    mcap::Writer w(p, {});
    uint16_t s = w.add_schema("desktop/KeyboardEvent", "jsonschema", {});
    uint16_t c = w.add_channel("keyboard", "json", s);
    uint16_t b = w.add_channel("raw", "application/octet-stream", 0);
    std::string big = "{\"event_type\":\"press\",\"vk\":65,\"timestamp\":9007199254740993123}";
    std::string pretty = "{\n  \"a\": [1, 2],\n  \"s\": \"x y\"\n}";
    std::string broken = "{\"a\":";
    std::string raw = std::string("\x00\x01\xff", 3);
    auto v = [](const std::string& s) { return mcap::ByteView(reinterpret_cast<const uint8_t*>(s.data()), s.size()); };
    w.write(mcap::Message{c, 3, 9007199254740993001ull, 9007199254740993002ull, v(big)});
    w.write(mcap::Message{c, 0, 9007199254740993003ull, 9007199254740993003ull, v(pretty)});
    w.write(mcap::Message{c, 0, 9007199254740993004ull, 9007199254740993004ull, v(broken)});
    w.write(mcap::Message{b, 0, 9007199254740993005ull, 9007199254740993005ull, v(raw)});
    w.close();
  }
  mcap::Reader r(p);
  std::string out = cat_to_string(r, {});
  std::istringstream lines(out);
  std::vector<std::string> ls;
  for (std::string l; std::getline(lines, l);) ls.push_back(l);
  ASSERT_EQ(ls.size(), 4u) << out;
  EXPECT_EQ(ls[0],
            "{\"topic\":\"keyboard\",\"log_time\":9007199254740993001,\"publish_time\":9007199254740993002,"
            "\"sequence\":3,\"schema\":\"desktop/KeyboardEvent\",\"data\":{\"event_type\":\"press\",\"vk\":65,"
            "\"timestamp\":9007199254740993123}}");
  EXPECT_EQ(json::parse(ls[1])["data"], json::parse("{\"a\":[1,2],\"s\":\"x y\"}"));
  EXPECT_EQ(ls[2].find("\"data\":{\"base64\":\"eyJhIjo=\"}") != std::string::npos, true) << ls[2];
  EXPECT_NE(ls[3].find("\"schema\":\"\",\"data\":{\"base64\":\"AAH/\"}"), std::string::npos) << ls[3];
  for (auto& l : ls) EXPECT_NO_THROW(json::parse(l)) << l;
  EXPECT_EQ(json::parse(ls[0])["log_time"].get<uint64_t>(), 9007199254740993001ull);
}

TEST(Cat, FiltersAndLimit) {
  TempDir d;
  auto p = sample_path(d);
  mcap::Reader r(p);
  mcap_tools::CatOptions o;
  o.read.topics = {"a"};
  o.limit = 7;
  std::string out = cat_to_string(r, o);
  EXPECT_EQ(std::count(out.begin(), out.end(), '\n'), 7);
  EXPECT_EQ(out.find("\"topic\":\"b\""), std::string::npos);
  o.format = mcap_tools::CatFormat::Text;
  o.read.topics = {"b"};
  out = cat_to_string(r, o);
  EXPECT_NE(out.find("] [b] ("), std::string::npos) << out;
}

TEST(Doctor, GoodFilesAreCleanAndTamperingIsFound) {
  TempDir d;
  auto p = sample_path(d);
  auto rep = mcap_tools::doctor(p);
  EXPECT_TRUE(rep.ok()) << (rep.problems.empty() ? "" : rep.problems[0].what);
  EXPECT_EQ(rep.messages, 1000u);
  for (auto name : {"0.4.2.mcap", "0.5.1.mcap"}) {
    auto real = mcap_tools::doctor(std::string(D2E_SHARED_DIR) + "/testdata/owamcap/" + name);
    EXPECT_TRUE(real.ok()) << name << ": " << (real.problems.empty() ? "" : real.problems[0].what);
  }
  // Tamper with the statistics' message count (and fix nothing else).
  auto bytes = read_bytes(p);
  mcap::Reader r(p);
  uint64_t stats_at = 0;
  for (auto& so : r.summary_offsets())
    if (so.group_opcode == static_cast<uint8_t>(mcap::Opcode::Statistics)) stats_at = so.group_start;
  ASSERT_NE(stats_at, 0u);
  bytes[stats_at + 9] ^= 1;
  auto bad = d.file("bad.mcap");
  write_bytes(bad, bytes);
  auto brep = mcap_tools::doctor(bad);
  ASSERT_FALSE(brep.ok());
  bool count = false, crc = false;
  for (auto& pr : brep.problems) {
    count |= pr.what.find("message_count") != std::string::npos;
    crc |= pr.what.find("summary CRC") != std::string::npos;
  }
  EXPECT_TRUE(count);
  EXPECT_TRUE(crc);
}

TEST(Recover, KilledWriterFileBecomesValidWithEveryFlushedMessage) {
  TempDir d;
  auto live = d.file("live.mcap");
  mcap::WriterOptions o;
  o.chunk_size = 2048;
  mcap::Writer w(live, o);
  auto written = write_sample(w, 3000);
  w.flush();
  auto killed = d.file("killed.mcap");
  write_bytes(killed, read_bytes(live));  // what kill -9 would leave now
  // ...and a cut in the middle of a later chunk, too
  auto bytes = read_bytes(live);
  bytes.resize(bytes.size() - 100);
  auto cut = d.file("cut.mcap");
  write_bytes(cut, bytes);
  w.close();

  auto out = d.file("fixed.mcap");
  auto rep = mcap_tools::recover_file(killed, out);
  EXPECT_EQ(rep.messages, written.size());
  EXPECT_FALSE(rep.damages.empty());
  EXPECT_TRUE(mcap_tools::doctor(out).ok());
  mcap::Reader r(out);
  EXPECT_TRUE(r.has_summary());
  auto got = read_all(r, {{}, 0, ~uint64_t{0}, mcap::ReadOrder::File});
  ASSERT_EQ(got.size(), written.size());
  for (size_t i = 0; i < got.size(); ++i) {
    EXPECT_EQ(got[i].data, written[i].data);
    EXPECT_EQ(got[i].log_time, written[i].log_time);
  }
  EXPECT_EQ(r.channels().size(), 3u);

  auto out2 = d.file("fixed2.mcap");
  auto rep2 = mcap_tools::recover_file(cut, out2);
  EXPECT_LT(rep2.messages, written.size());
  EXPECT_GT(rep2.messages, written.size() * 9 / 10);
  EXPECT_TRUE(mcap_tools::doctor(out2).ok());
  EXPECT_THROW(mcap_tools::recover_file(out2, out2), std::exception);
}

}  // namespace
