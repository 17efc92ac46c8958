// The MCAP conformance suite (../shared/testdata/mcap-conformance), in three parts:
//  write:    d2e's writer, given a variant's records and features, writes the suite's
//            file byte for byte (checked against the sha256 and size of the suite's
//            Git LFS pointer, or the file itself when it is present);
//  streamed: the streaming reader yields exactly the variant's records;
//  indexed:  the indexed reader returns its schemas, channels, messages (log-time
//            order) and statistics.
// Every variant is checked, "pad" ones (records with extra bytes) included.
#include "conformance_support.hpp"
#include "mcap/codec.hpp"
#include "mcap/reader.hpp"
#include "mcap/stream_reader.hpp"

#include <gtest/gtest.h>

#include <fstream>
#include <map>

using namespace d2e;

using nlohmann::json;

namespace {

const std::vector<conformance::Variant>& variants() {
  static auto v = conformance::load_all();
  return v;
}

mcap::ByteBuffer read_file(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return mcap::ByteBuffer((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
}

// The bytes of the suite's file: the real file if present, else d2e's writer
// output once it is proven identical to it (by sha256 and size).
mcap::ByteBuffer suite_bytes(const conformance::Variant& v, bool* proven) {
  auto ptr = conformance::read_lfs_pointer(v.mcap_path);
  mcap::ByteBuffer written = conformance::write_variant(v);
  if (!ptr.is_pointer) {
    mcap::ByteBuffer real = read_file(v.mcap_path);
    *proven = written == real;
    return real;
  }
  *proven = written.size() == ptr.size && conformance::sha256_hex(written) == ptr.sha256;
  return written;
}

json field(const json& rec, const std::string& name) {
  for (auto& f : rec["fields"])
    if (f[0] == name) return f[1];
  return nullptr;
}

struct Counts {
  int pass = 0, total = 0;
};
std::map<std::string, Counts>& summary() {
  static std::map<std::string, Counts> s;
  return s;
}

class Conformance : public ::testing::Test {
 protected:
  static void TearDownTestSuite() {
    for (auto& [part, c] : summary())
      std::printf("conformance %-9s %d/%d variants pass\n", part.c_str(), c.pass, c.total);
  }
};

TEST_F(Conformance, SuiteIsPresent) { ASSERT_GE(variants().size(), 400u) << "expected the full conformance suite"; }

TEST_F(Conformance, WriterIsByteExact) {
  auto& c = summary()["write"];
  for (auto& v : variants()) {
    bool proven = false;
    suite_bytes(v, &proven);
    c.total++;
    c.pass += proven;
    EXPECT_TRUE(proven) << v.name << ": written bytes differ from the suite's file";
  }
}

TEST_F(Conformance, StreamedReaderYieldsTheRecords) {
  auto& c = summary()["streamed"];
  for (auto& v : variants()) {
    bool proven = false;
    mcap::ByteBuffer bytes = suite_bytes(v, &proven);
    ASSERT_TRUE(proven) << v.name;
    mcap::MemorySource src(bytes, v.name);
    mcap::StreamReader reader(src);
    json got = json::array();
    mcap::RecordRef r;
    while (reader.next(r)) {
      json j = conformance::to_json(r.opcode, r.body);
      if (!j.is_null()) got.push_back(j);
    }
    c.total++;
    bool ok = got == v.records;
    c.pass += ok;
    EXPECT_TRUE(ok) << v.name << "\n got: " << got.dump() << "\nwant: " << v.records.dump();
    EXPECT_TRUE(reader.reached_footer()) << v.name;
  }
}

TEST_F(Conformance, IndexedReaderReturnsSchemasChannelsMessagesStatistics) {
  auto& c = summary()["indexed"];
  for (auto& v : variants()) {
    bool proven = false;
    mcap::ByteBuffer bytes = suite_bytes(v, &proven);
    ASSERT_TRUE(proven) << v.name;
    // Expected, from the records (data section only; summary repeats are the same records).
    std::map<std::string, json> schemas, channels;
    std::vector<json> messages;
    json statistics;
    bool in_summary = false;
    for (auto& r : v.records) {
      std::string t = r["type"];
      if (t == "DataEnd") in_summary = true;
      if (t == "Schema") schemas[field(r, "id").get<std::string>()] = r;
      if (t == "Channel") channels[field(r, "id").get<std::string>()] = r;
      if (t == "Message" && !in_summary) messages.push_back(r);
      if (t == "Statistics") statistics = r;
    }
    std::stable_sort(messages.begin(), messages.end(), [](const json& a, const json& b) {
      return std::stoull(field(a, "log_time").get<std::string>()) <
             std::stoull(field(b, "log_time").get<std::string>());
    });

    mcap::Reader reader(std::make_unique<mcap::MemorySource>(bytes, v.name), mcap::ReaderOptions{true, false});
    bool ok = true;
    auto check = [&](bool cond, const std::string& what) {
      if (!cond) {
        ok = false;
        ADD_FAILURE() << v.name << ": " << what;
      }
    };
    check(reader.schemas().size() == schemas.size(), "schema count");
    for (auto& [id, s] : reader.schemas()) {
      mcap::ByteBuffer body;
      mcap::append_record(body, s);
      json j = conformance::to_json(body[0], mcap::ByteView(body).subspan(9));
      check(schemas.count(std::to_string(id)) && schemas[std::to_string(id)] == j, "schema " + std::to_string(id));
    }
    check(reader.channels().size() == channels.size(), "channel count");
    for (auto& [id, ch] : reader.channels()) {
      mcap::ByteBuffer body;
      mcap::append_record(body, ch);
      json j = conformance::to_json(body[0], mcap::ByteView(body).subspan(9));
      check(channels.count(std::to_string(id)) && channels[std::to_string(id)] == j, "channel " + std::to_string(id));
    }
    std::vector<json> got;
    auto cursor = reader.messages();
    mcap::MessageView m;
    while (cursor.next(m)) {
      mcap::ByteBuffer body;
      mcap::append_record(body, m.message);
      got.push_back(conformance::to_json(body[0], mcap::ByteView(body).subspan(9)));
    }
    check(got == messages, "messages in log-time order");
    if (!statistics.is_null()) {
      check(reader.statistics().has_value(), "statistics present");
      if (reader.statistics()) {
        mcap::ByteBuffer body;
        mcap::append_record(body, *reader.statistics());
        check(conformance::to_json(body[0], mcap::ByteView(body).subspan(9)) == statistics, "statistics");
      }
    } else if (reader.statistics()) {
      // Computed by the scan: must agree with the records.
      check(reader.statistics()->message_count == messages.size(), "computed message count");
    }
    c.total++;
    c.pass += ok;
  }
}

}  // namespace
