// Writer and indexed reader: round trips for every compression and layout,
// read orders, topic and time filters, lazy chunk loading, attachments and metadata.
#include "mcap/errors.hpp"
#include "mcap/stream_reader.hpp"
#include "test_files.hpp"

#include <gtest/gtest.h>

using namespace d2e;
using namespace mcap_test;

namespace {

struct Layout {
  const char* name;
  bool chunked;
  mcap::Compression compression;
  uint64_t chunk_size;
};

class RoundTrip : public ::testing::TestWithParam<Layout> {};

bool same(const std::vector<Written>& a, const std::vector<Written>& b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i)
    if (a[i].sequence != b[i].sequence || a[i].log_time != b[i].log_time || a[i].data != b[i].data ||
        a[i].topic != b[i].topic)
      return false;
  return true;
}

TEST_P(RoundTrip, EveryOrderAndFilterReadsWhatWasWritten) {
  TempDir dir;
  auto path = dir.file("x.mcap");
  mcap::WriterOptions o;
  o.profile = "test";
  o.chunked = GetParam().chunked;
  o.compression = GetParam().compression;
  o.chunk_size = GetParam().chunk_size;
  std::vector<Written> written;
  {
    mcap::Writer w(path, o);
    written = write_sample(w, 5000);
    w.close();
  }
  mcap::Reader r(path, mcap::ReaderOptions{true, false});
  EXPECT_EQ(r.header().profile, "test");
  ASSERT_TRUE(r.statistics());
  EXPECT_EQ(r.statistics()->message_count, written.size());
  EXPECT_EQ(r.channels().size(), 3u);
  EXPECT_EQ(r.schemas().size(), 1u);
  EXPECT_EQ(r.channels().at(2).metadata.at("k"), "v");
  if (o.chunked) {
    EXPECT_FALSE(r.scanned());
    EXPECT_EQ(r.chunk_indexes().size(), r.statistics()->chunk_count);
    EXPECT_GT(r.chunk_indexes().size(), o.chunk_size < 10000 ? 5u : 0u);
  }

  uint64_t mid = written[written.size() / 2].log_time;
  std::vector<mcap::ReadOptions> cases = {
      {{}, 0, ~uint64_t{0}, mcap::ReadOrder::LogTime},
      {{}, 0, ~uint64_t{0}, mcap::ReadOrder::File},
      {{}, 0, ~uint64_t{0}, mcap::ReadOrder::ReverseLogTime},
      {{"a", "c"}, 0, ~uint64_t{0}, mcap::ReadOrder::LogTime},
      {{"b"}, mid - 200000, mid + 300000, mcap::ReadOrder::LogTime},
      {{}, mid, mid + 1, mcap::ReadOrder::ReverseLogTime},
      {{"nope"}, 0, ~uint64_t{0}, mcap::ReadOrder::LogTime},
      {{}, mid + 5, mid + 5, mcap::ReadOrder::LogTime},
  };
  for (size_t i = 0; i < cases.size(); ++i) {
    auto got = read_all(r, cases[i]);
    auto want = expected(written, cases[i]);
    EXPECT_TRUE(same(got, want)) << GetParam().name << " case " << i << ": got " << got.size() << " want "
                                 << want.size();
  }
}

INSTANTIATE_TEST_SUITE_P(Layouts, RoundTrip,
                         ::testing::Values(Layout{"zstd", true, mcap::Compression::Zstd, 4096},
                                           Layout{"lz4", true, mcap::Compression::Lz4, 4096},
                                           Layout{"none", true, mcap::Compression::None, 4096},
                                           Layout{"one_chunk", true, mcap::Compression::Zstd, 1 << 30},
                                           Layout{"unchunked", false, mcap::Compression::None, 4096}),
                         [](const auto& info) { return std::string(info.param.name); });

TEST(Reader, ReadsOnlyTheChunksOfTheRangeAsked) {
  TempDir dir;
  auto path = dir.file("long.mcap");
  mcap::WriterOptions o;
  o.chunk_size = 16 * 1024;
  std::vector<Written> written;
  {
    mcap::Writer w(path, o);
    written = write_sample(w, 100000);
    w.close();
  }
  mcap::Reader r(path);
  uint64_t size = r.source().size();
  uint64_t before = r.source().bytes_read();
  uint64_t t = written[50000].log_time;
  mcap::ReadOptions ro{{}, t, t + 2'000'000, mcap::ReadOrder::LogTime};
  auto got = read_all(r, ro);
  EXPECT_TRUE(same(got, expected(written, ro)));
  EXPECT_FALSE(got.empty());
  uint64_t read = r.source().bytes_read() - before;
  EXPECT_LT(read, size / 20) << "a narrow range must not read the whole file";
}

TEST(Writer, AttachmentsAndMetadataRoundTripWithIndexes) {
  TempDir dir;
  auto path = dir.file("att.mcap");
  mcap::ByteBuffer blob(1000);
  for (size_t i = 0; i < blob.size(); ++i) blob[i] = static_cast<uint8_t>(i * 7);
  {
    mcap::Writer w(path, {});
    write_sample(w, 100);
    w.write_attachment(mcap::Attachment{5, 6, "calib.bin", "application/octet-stream", blob, 0});
    w.write_metadata(mcap::Metadata{"keyboard_repeat_timing", {{"keyboard_delay", "1"}, {"keyboard_speed", "31"}}});
    w.close();
  }
  mcap::Reader r(path, mcap::ReaderOptions{true, false});
  ASSERT_EQ(r.attachment_indexes().size(), 1u);
  ASSERT_EQ(r.metadata_indexes().size(), 1u);
  mcap::ByteBuffer storage;
  auto a = r.read_attachment(r.attachment_indexes()[0], storage);
  EXPECT_EQ(a.name, "calib.bin");
  EXPECT_EQ(a.log_time, 5u);
  EXPECT_NE(a.crc, 0u);
  EXPECT_TRUE(std::equal(a.data.begin(), a.data.end(), blob.begin(), blob.end()));
  auto m = r.read_metadata(r.metadata_indexes()[0]);
  EXPECT_EQ(m.metadata.at("keyboard_speed"), "31");
  EXPECT_EQ(r.statistics()->attachment_count, 1u);
  EXPECT_EQ(r.statistics()->metadata_count, 1u);
}

TEST(Writer, RejectsMessagesOnUnknownChannelsAndConflictingIds) {
  mcap::Writer w(std::make_unique<mcap::BufferSink>(), {});
  uint8_t d = 1;
  EXPECT_THROW(w.write(mcap::Message{7, 0, 1, 1, mcap::ByteView(&d, 1)}), mcap::Error);
  w.add_schema(mcap::Schema{1, "a", "jsonschema", {}});
  EXPECT_NO_THROW(w.add_schema(mcap::Schema{1, "a", "jsonschema", {}}));  // same again: fine
  EXPECT_THROW(w.add_schema(mcap::Schema{1, "b", "jsonschema", {}}), mcap::Error);
  EXPECT_THROW(w.add_channel(mcap::Channel{1, 9, "t", "json", {}}), mcap::Error);  // unknown schema
  EXPECT_EQ(w.add_schema("a", "jsonschema", {}), 1);                               // dedupe by content
  EXPECT_EQ(w.add_schema("c", "jsonschema", {}), 2);
}

TEST(Writer, LibraryAndProfileAreTheCallers) {
  TempDir dir;
  auto path = dir.file("h.mcap");
  mcap::WriterOptions o;
  o.profile = "owa";
  o.library = "mcap-owa-support 0.6.6; d2e";
  {
    mcap::Writer w(path, o);
    w.close();
  }
  mcap::Reader r(path);
  EXPECT_EQ(r.header().profile, "owa");
  EXPECT_EQ(r.header().library, "mcap-owa-support 0.6.6; d2e");
  ASSERT_TRUE(r.statistics());
  EXPECT_EQ(r.statistics()->message_count, 0u);
}

}  // namespace
