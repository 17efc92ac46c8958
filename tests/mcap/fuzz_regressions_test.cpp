// Replays the MCAP reader fuzzer's code path (fuzz/mcap_reader_harness.hpp) in the
// normal build: every input kept under fuzz/regressions/, and every truncation and
// a set of byte corruptions of a small valid file. The harness lets only
// mcap::Error escape from the library; anything else fails the test (an escaping
// exception) or crashes it.
#include "mcap/writer.hpp"
#include "mcap_reader_harness.hpp"

#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>

using namespace d2e;

namespace fs = std::filesystem;

namespace {

mcap::ByteBuffer small_file(mcap::Compression c) {
  auto sink = std::make_unique<mcap::BufferSink>();
  auto* out = sink.get();
  mcap::WriterOptions opt;
  opt.compression = c;
  opt.chunk_size = 200;
  mcap::Writer w(std::move(sink), opt);
  uint16_t s = w.add_schema("S", "jsonschema", {'{', '}'});
  uint16_t a = w.add_channel("a", "json", s, {{"k", "v"}});
  uint16_t b = w.add_channel("b", "raw", 0);
  std::string text = R"({"event_type":"press","vk":65})";
  for (int i = 0; i < 12; ++i)
    w.write(i % 2 ? a : b, 1000 + 10 * (i % 5),
            mcap::ByteView(reinterpret_cast<const uint8_t*>(text.data()), text.size()));
  mcap::ByteBuffer att = {1, 2, 3};
  w.write_attachment({5, 6, "att", "application/octet-stream", att, 0});
  w.write_metadata({"meta", {{"x", "y"}}});
  w.close();
  return out->bytes;
}

}  // namespace

TEST(McapFuzzRegressions, ReplaysEveryKeptInput) {
  fs::path dir = fs::path(D2E_SOURCE_DIR) / "fuzz" / "regressions";
  ASSERT_TRUE(fs::is_directory(dir)) << dir;
  size_t n = 0;
  for (const auto& f : fs::directory_iterator(dir)) {
    if (!f.is_regular_file() || f.path().filename() == "README.md") continue;
    std::ifstream in(f.path(), std::ios::binary);
    std::vector<uint8_t> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    SCOPED_TRACE(f.path().string());
    EXPECT_NO_THROW(mcap_fuzz::run(bytes.data(), bytes.size()));
    ++n;
  }
  std::cout << "replayed " << n << " inputs from " << dir << "\n";
}

TEST(McapFuzzRegressions, EveryTruncationAndCorruptionOfAValidFileIsHandled) {
  for (auto c : {mcap::Compression::Zstd, mcap::Compression::Lz4, mcap::Compression::None}) {
    mcap::ByteBuffer file = small_file(c);
    ASSERT_GT(file.size(), 500u);
    // The intact file reads cleanly through every path.
    ASSERT_NO_THROW(mcap_fuzz::run(file.data(), file.size()));
    for (size_t n = 0; n < file.size(); ++n) {
      SCOPED_TRACE("truncated to " + std::to_string(n));
      ASSERT_NO_THROW(mcap_fuzz::run(file.data(), n));
      // Recover mode stops at the damage instead of throwing.
      ASSERT_TRUE(mcap_fuzz::stream(mcap::ByteView(file.data(), n), true, true));
    }
    for (size_t at = 0; at < file.size(); at += 3) {
      for (uint8_t v : {uint8_t{0x00}, uint8_t{0xff}, uint8_t{0x7f}}) {
        mcap::ByteBuffer bad = file;
        bad[at] = v;
        SCOPED_TRACE("byte " + std::to_string(at) + " set to " + std::to_string(v));
        ASSERT_NO_THROW(mcap_fuzz::run(bad.data(), bad.size()));
        ASSERT_TRUE(mcap_fuzz::stream(bad, true, true));
      }
    }
  }
}

// Found by replaying the fuzz corpus in recover mode: a summary ChunkIndex that
// points past the end of the file makes Reader(recover = true) throw "ChunkIndex
// points past the end of the file" from its constructor, although in recover mode
// a damaged summary should make it fall back to the linear scan (as it does when
// the summary fails to parse). Disabled until src/mcap/reader.cpp checks the
// chunk indexes inside the recoverable part of open(); it then passes.
TEST(McapFuzzRegressions, RecoverModeReaderScansPastABadChunkIndex) {
  mcap::ByteBuffer file = small_file(mcap::Compression::Zstd);
  // Point the first ChunkIndex of the summary past the end of the file.
  mcap::MemorySource src(mcap::ByteView(file), "small");
  mcap::StreamReader sr(src);
  mcap::RecordRef r;
  uint64_t patched = 0;
  while (sr.next(r))
    if (r.op() == mcap::Opcode::ChunkIndex && !patched) patched = r.offset + 9 + 16;  // chunk_start_offset
  ASSERT_NE(patched, 0u);
  uint64_t bad = file.size() + 1000;
  std::memcpy(file.data() + patched, &bad, 8);

  mcap::ReaderOptions ro;
  ro.recover = true;
  std::unique_ptr<mcap::Reader> reader;
  ASSERT_NO_THROW(reader = std::make_unique<mcap::Reader>(std::make_unique<mcap::MemorySource>(file, "patched"), ro));
  size_t n = 0;
  reader->for_each_message({}, [&](const mcap::MessageView&) { return ++n, true; });
  EXPECT_EQ(n, 12u);
}
