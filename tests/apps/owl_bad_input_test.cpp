// Regression tests for issue 14 (reliability, part 1): damaged chunks and summaries,
// decompression bombs, unwritable outputs and odd names in `owl data events`, directory
// symlinks, shard sets, and `messages validate` over several files. Real recordings from
// the shared test data, copied to temporary folders and damaged there.
#include "../mcap/test_files.hpp"
#include "mcap/codec.hpp"
#include "mcap/compression.hpp"
#include "mcap/crc32.hpp"
#include "mcap/reader.hpp"
#include "run_program.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <sys/resource.h>

#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>

using namespace d2e;
namespace fs = std::filesystem;

namespace {

struct Run {
  int rc;
  std::string out, err;
  std::string all() const { return out + err; }
};

Run owl(const std::string& args) {
  mcap_test::TempDir d;
  std::string errf = d.file("stderr");
  auto res = d2e_test::run_program(d2e_test::owl_program() + " " + args + " 2>" + errf);
  Run r{res.rc, std::move(res.out), {}};
  auto e = mcap_test::read_bytes(errf);
  r.err.assign(e.begin(), e.end());
  return r;
}

std::string q(const fs::path& p) { return "'" + p.string() + "'"; }

const fs::path kReal = fs::path(D2E_SHARED_DIR) / "testdata" / "owamcap";

// Copies a real recording and its video into `dir` as NAME.mcap / NAME.mkv (the screen
// messages reference the video by its original name, so that is copied too).
fs::path copy_recording(const fs::path& dir, const std::string& version, const std::string& name) {
  fs::create_directories(dir);
  fs::copy_file(kReal / (version + ".mcap"), dir / (name + ".mcap"), fs::copy_options::overwrite_existing);
  fs::copy_file(kReal / (version + ".mkv"), dir / (version + ".mkv"), fs::copy_options::overwrite_existing);
  fs::permissions(dir / (name + ".mcap"), fs::perms::owner_read | fs::perms::owner_write, fs::perm_options::add);
  return dir / (name + ".mcap");
}

// Finds a one-byte change inside the compressed records of a chunk that still decompresses
// to the declared size but to other bytes: the silent corruption only a CRC can see.
struct Flip {
  uint64_t chunk_offset = 0, byte = 0;
  uint8_t value = 0;
};
std::optional<Flip> find_silent_flip(const std::string& path) {
  auto bytes = mcap_test::read_bytes(path);
  mcap::Reader r(path);
  mcap::Decompressor dec;
  for (const auto& ci : r.chunk_indexes()) {
    mcap::ByteView body(bytes.data() + ci.chunk_start_offset + 9, ci.chunk_length - 9);
    auto h = mcap::decode_chunk_header(body, body.size());
    if (h.compression.empty()) continue;
    mcap::ByteBuffer orig;
    dec.decompress(h.compression, body.subspan(h.records_offset, h.records_size), h.uncompressed_size, orig);
    // Literals sit after the frame and block headers: try the middle of the data first.
    for (uint64_t k = h.records_size / 2; k < h.records_size; ++k) {
      mcap::ByteBuffer changed(body.begin() + h.records_offset, body.begin() + h.records_offset + h.records_size);
      changed[k] ^= 0x01;
      mcap::ByteBuffer out;
      try {
        dec.decompress(h.compression, changed, h.uncompressed_size, out);
      } catch (const mcap::Error&) {
        continue;
      }
      if (out != orig && mcap::crc32(out.data(), out.size()) != h.uncompressed_crc)
        return Flip{ci.chunk_start_offset, ci.chunk_start_offset + 9 + h.records_offset + k,
                    static_cast<uint8_t>(changed[k])};
    }
  }
  return std::nullopt;
}

void poke(const fs::path& path, uint64_t at, uint8_t value) {
  auto b = mcap_test::read_bytes(path.string());
  ASSERT_LT(at, b.size());
  b[at] = value;
  mcap_test::write_bytes(path.string(), b);
}

// Offset of the last occurrence of `needle` at or after `from`.
uint64_t find_last(const mcap::ByteBuffer& b, const std::string& needle, uint64_t from) {
  for (uint64_t i = b.size() - needle.size(); i + 1 > from; --i)
    if (std::memcmp(b.data() + i, needle.data(), needle.size()) == 0) return i;
  return ~uint64_t{0};
}

uint64_t summary_start(const std::string& path) {
  mcap::Reader r(path);
  return r.footer() ? r.footer()->summary_start : 0;
}

// ---------------------------------------------------------------- 4: chunk CRCs

TEST(ChunkCrc, ADamagedChunkIsAnErrorEverywhereByDefault) {
  mcap_test::TempDir d;
  auto f = copy_recording(d.path(), "0.5.1", "rec");
  auto flip = find_silent_flip(f.string());
  ASSERT_TRUE(flip) << "no silent one-byte change found in " << f;
  poke(f, flip->byte, flip->value);
  const std::string where = "at byte " + std::to_string(flip->chunk_offset);

  // The library: the indexed reader checks by default and names file, chunk and both CRCs.
  try {
    mcap::Reader r(f.string());
    r.for_each_message({}, [](const mcap::MessageView&) { return true; });
    ADD_FAILURE() << "damaged chunk read without an error";
  } catch (const mcap::Error& e) {
    EXPECT_EQ(e.offset(), flip->chunk_offset);
    EXPECT_EQ(e.file(), f.string());
    EXPECT_NE(std::string(e.what()).find("chunk CRC mismatch: expected 0x"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("found 0x"), std::string::npos) << e.what();
  }
  // The explicit opt-out reads the bytes as they are.
  mcap::ReaderOptions no_crc;
  no_crc.verify_crcs = false;
  mcap::Reader r(f.string(), no_crc);
  EXPECT_NO_THROW(r.for_each_message({}, [](const mcap::MessageView&) { return true; }));

  for (const std::string& cmd : std::vector<std::string>{"mcap cat --json", "mcap cat", "messages validate",
                                                         "data events --no-check-media -o " + q(d.path() / "ev")}) {
    auto res = owl(cmd + " " + q(f));
    EXPECT_EQ(res.rc, 1) << cmd << "\n" << res.all();
    EXPECT_NE(res.all().find("chunk CRC mismatch"), std::string::npos) << cmd << "\n" << res.all();
    EXPECT_NE(res.all().find(f.string()), std::string::npos) << cmd << "\n" << res.all();
    EXPECT_NE(res.all().find(where), std::string::npos) << cmd << "\n" << res.all();
  }
  // Opt-out flag: no CRC error.
  auto res = owl("mcap cat --json --no-crc-check " + q(f));
  EXPECT_EQ(res.all().find("CRC mismatch"), std::string::npos) << res.all();
  // Recover mode: the chunk is skipped and reported, the rest is printed.
  res = owl("mcap cat --json --recover " + q(f));
  EXPECT_EQ(res.rc, 0) << res.all();
  EXPECT_NE(res.err.find("chunk CRC mismatch"), std::string::npos) << res.err;
  EXPECT_NE(res.err.find(where), std::string::npos) << res.err;
}

// ---------------------------------------------------------- 5: summary CRC on rewrites

TEST(SummaryCrc, RewritesRefuseADamagedSummary) {
  mcap_test::TempDir d;
  auto f = copy_recording(d.path(), "0.5.1", "rec");
  auto bytes = mcap_test::read_bytes(f.string());
  uint64_t at = find_last(bytes, std::string("\x04\0\0\0json", 8), summary_start(f.string()));
  ASSERT_NE(at, ~uint64_t{0}) << "no channel encoding in the summary";
  poke(f, at + 4 + 1, 'U');  // "json" -> "jUon"
  auto damaged = mcap_test::read_bytes(f.string());

  for (const std::string cmd : {"mcap migrate --force", "mcap rename-uri --uri other.mkv"}) {
    auto res = owl(cmd + " " + q(f));
    EXPECT_EQ(res.rc, 1) << cmd << "\n" << res.all();
    EXPECT_NE(res.all().find("summary CRC mismatch"), std::string::npos) << cmd << "\n" << res.all();
    EXPECT_NE(res.all().find("refusing to"), std::string::npos) << cmd << "\n" << res.all();
    EXPECT_NE(res.all().find("owl mcap recover"), std::string::npos) << cmd << "\n" << res.all();
    EXPECT_EQ(mcap_test::read_bytes(f.string()), damaged) << cmd << " changed the file";
    EXPECT_FALSE(fs::exists(f.string() + ".backup")) << cmd;
  }
  // Readers stop too (the summary is checked by default), naming the summary's offset.
  auto res = owl("mcap cat --json " + q(f));
  EXPECT_EQ(res.rc, 1) << res.all();
  EXPECT_NE(res.err.find("summary CRC mismatch"), std::string::npos) << res.err;
  // The way out the message names: recover rebuilds the summary from the data section.
  res = owl("mcap recover " + q(f) + " " + q(d.path() / "fixed.mcap"));
  EXPECT_EQ(res.rc, 0) << res.all();
  res = owl("mcap rename-uri --uri other.mkv --no-backup " + q(d.path() / "fixed.mcap"));
  EXPECT_EQ(res.rc, 0) << res.all();
}

// ------------------------------------------------------------ 6: decompression bomb

// A zstd frame of `size` zero bytes made of RLE blocks (4 bytes per 128 KiB).
mcap::ByteBuffer zstd_zeros(uint64_t size) {
  mcap::ByteBuffer f = {0x28, 0xB5, 0x2F, 0xFD, 0xE0};  // magic; single segment, 8-byte content size
  for (int i = 0; i < 8; ++i) f.push_back(static_cast<uint8_t>(size >> (8 * i)));
  const uint64_t block = 128 * 1024;
  for (uint64_t done = 0; done < size; done += block) {
    uint32_t n = static_cast<uint32_t>(std::min(block, size - done));
    uint32_t h = (done + n >= size ? 1u : 0u) | (1u << 1) | (n << 3);  // last?, RLE, size
    f.push_back(h & 0xFF), f.push_back((h >> 8) & 0xFF), f.push_back((h >> 16) & 0xFF);
    f.push_back(0);
  }
  return f;
}

// An OWAMcap file whose `chunks` zstd chunks each declare (and really hold) 1 GiB of zeros.
// with_summary: chunk indexes in a summary (the indexed path); without: found by a scan.
void write_bomb(const std::string& path, int chunks, bool with_summary) {
  using namespace mcap;
  ByteBuffer out(kMagic, kMagic + 8);
  append_record(out, Header{"owa", "mcap-owa-support 0.5.6; mcap 1.2.0"});
  Schema s{1, "desktop/KeyboardEvent", "jsonschema", {}};
  Channel c{1, 1, "keyboard", "json", {}};
  append_record(out, s);
  append_record(out, c);
  auto frame = zstd_zeros(uint64_t{1} << 30);
  std::vector<ChunkIndex> idx;
  for (int i = 0; i < chunks; ++i) {
    Chunk ch;
    ch.message_start_time = 1000 + i, ch.message_end_time = 2000 + i;
    ch.uncompressed_size = uint64_t{1} << 30;
    ch.compression = "zstd";
    ch.records = frame;
    ChunkIndex ci;
    ci.message_start_time = ch.message_start_time, ci.message_end_time = ch.message_end_time;
    ci.chunk_start_offset = out.size();
    append_record(out, ch);
    ci.chunk_length = out.size() - ci.chunk_start_offset;
    ci.compression = "zstd", ci.compressed_size = frame.size(), ci.uncompressed_size = ch.uncompressed_size;
    ci.message_index_offsets[1] = 0;
    idx.push_back(ci);
  }
  append_record(out, DataEnd{});
  Footer footer;
  if (with_summary) {
    footer.summary_start = out.size();
    append_record(out, s);
    append_record(out, c);
    Statistics st;
    st.message_count = 8, st.schema_count = 1, st.channel_count = 1, st.chunk_count = chunks;
    st.message_start_time = 1000, st.message_end_time = 2000 + chunks;
    st.channel_message_counts[1] = 8;
    append_record(out, st);
    for (auto& ci : idx) append_record(out, ci);
  }
  append_record(out, footer);
  out.insert(out.end(), kMagic, kMagic + 8);
  mcap_test::write_bytes(path, out);
}

long children_max_rss_kib() {
  rusage u{};
  getrusage(RUSAGE_CHILDREN, &u);
  return u.ru_maxrss;
}

TEST(DecompressionBomb, SmallFileCannotMakeReadersAllocateGigabytes) {
  mcap_test::TempDir d;
  const std::string bomb = d.file("bomb.mcap"), scanned = d.file("bomb-nosummary.mcap");
  write_bomb(bomb, 8, true);
  write_bomb(scanned, 8, false);
  EXPECT_LT(fs::file_size(bomb), 300u * 1024);  // about 270 KB, declaring 8 GiB
  for (const std::string& f : {bomb, scanned}) {
    for (const std::string& cmd : std::vector<std::string>{"mcap cat --json", "mcap cat", "messages validate",
                                                           "data events --no-check-media -o " + q(d.path() / "ev"),
                                                           "mcap recover", "mcap doctor"}) {
      std::string args = cmd + " " + q(f) + (cmd == "mcap recover" ? " " + q(d.path() / "out.mcap") : "");
      auto t0 = std::chrono::steady_clock::now();
      auto res = owl(args);
      double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      EXPECT_LT(s, 10.0) << args;
      EXPECT_NE(res.all().find("decompression bomb"), std::string::npos) << args << "\n" << res.all();
      EXPECT_NE(res.all().find("1073741824 decompressed bytes"), std::string::npos) << args << "\n" << res.all();
      if (cmd != "mcap recover") {
        EXPECT_EQ(res.rc, 1) << args << "\n" << res.all();
      }
      EXPECT_FALSE(fs::exists(d.path() / "out.mcap.tmp"));
    }
  }
  // None of the runs above held more than a small fraction of one declared chunk.
  EXPECT_LT(children_max_rss_kib(), 400 * 1024) << "a child process used more than 400 MiB";

  // The bounds are options: an absolute bound below a real recording's chunks refuses it...
  auto f = copy_recording(d.path(), "0.5.1", "rec");
  auto res = owl("mcap cat --json --max-chunk-size 1000 " + q(f));
  EXPECT_EQ(res.rc, 1) << res.all();
  EXPECT_NE(res.err.find("accepted for a"), std::string::npos) << res.err;
  auto env = d2e_test::run_program("D2E_MCAP_MAX_CHUNK_SIZE=1000 " + d2e_test::owl_program() + " mcap cat --json " +
                                   q(f) + " 2>&1");
  EXPECT_EQ(env.rc, 1) << env.out;
  // ...and the defaults read it.
  EXPECT_EQ(owl("mcap cat --json " + q(f)).rc, 0);
  // The relative bound: 64 x file size, at least 64 MiB, at most 1 GiB.
  EXPECT_EQ(mcap::chunk_size_limit(uint64_t{1} << 30, 64, 270000), mcap::kChunkSizeFloor);
  EXPECT_EQ(mcap::chunk_size_limit(uint64_t{1} << 30, 64, 4u << 20), uint64_t{256} << 20);
  EXPECT_EQ(mcap::chunk_size_limit(uint64_t{1} << 30, 64, uint64_t{1} << 40), uint64_t{1} << 30);
  EXPECT_EQ(mcap::chunk_size_limit(uint64_t{1} << 30, 0, 10), uint64_t{1} << 30);
}

// ------------------------------------------------------------ 1: owl data events

TEST(DataEvents, OutputThatCannotBeCreatedIsAnErrorNotAnAbort) {
  mcap_test::TempDir d;
  auto f = copy_recording(d.path() / "in", "0.5.1", "rec");
  { std::ofstream(d.file("afile")) << "x"; }
  for (const std::string& out : {d.file("afile"), d.file("afile") + "/sub", std::string("/proc/d2e-no-such-place/x")}) {
    auto res = owl("data events --no-check-media -j 2 " + q(f) + " -o " + q(out));
    EXPECT_EQ(res.rc, 1) << out << "\n" << res.all();
    EXPECT_EQ(res.all().find("terminate"), std::string::npos) << res.all();
    EXPECT_NE(res.err.find(out), std::string::npos) << res.err;
  }
}

TEST(DataEvents, NonUtf8FileNameIsAnErrorNamingIt) {
  mcap_test::TempDir d;
  auto f = copy_recording(d.path() / "in", "0.5.1", "rec");
  fs::rename(f, d.path() / "in" / "r\xFF\xFE.mcap");
  auto res = owl("data events --no-check-media -j 2 " + q(d.path() / "in") + " -o " + q(d.path() / "ev"));
  EXPECT_EQ(res.rc, 1) << res.all();
  EXPECT_EQ(res.all().find("terminate"), std::string::npos) << res.all();
  EXPECT_NE(res.err.find("r\\xFF\\xFE.mcap: file name is not valid UTF-8"), std::string::npos) << res.err;
}

TEST(DataEvents, NonUtf8TopicInTheSummaryIsAnErrorWithFileAndOffset) {
  mcap_test::TempDir d;
  auto f = copy_recording(d.path() / "in", "0.5.1", "rec");
  auto bytes = mcap_test::read_bytes(f.string());
  uint64_t at = find_last(bytes, std::string("\x08\0\0\0keyboard", 12), summary_start(f.string()));
  ASSERT_NE(at, ~uint64_t{0});
  poke(f, at + 4, 0xEB);  // 'k' -> 0xEB: a broken UTF-8 sequence (one bit flip: 0x6B ^ 0x80)
  // By default the summary CRC catches it.
  auto res = owl("data events --no-check-media -j 2 " + q(f) + " -o " + q(d.path() / "ev"));
  EXPECT_EQ(res.rc, 1) << res.all();
  EXPECT_NE(res.err.find("summary CRC mismatch"), std::string::npos) << res.err;
  // Without CRC checks the name itself is refused, with the offset of the bad string.
  res = owl("data events --no-crc-check --no-check-media -j 2 " + q(f) + " -o " + q(d.path() / "ev"));
  EXPECT_EQ(res.rc, 1) << res.all();
  EXPECT_EQ(res.all().find("terminate"), std::string::npos) << res.all();
  EXPECT_NE(res.err.find(f.string() + ": at byte " + std::to_string(at)), std::string::npos) << res.err;
  EXPECT_NE(res.err.find("topic is not valid UTF-8"), std::string::npos) << res.err;
}

// ---------------------------------------------------------- 13: directory symlinks

TEST(DataEvents, DirectorySymlinksAreNotFollowedAndLoopsDoNotAbort) {
  mcap_test::TempDir d;
  copy_recording(d.path() / "in", "0.5.1", "a");
  copy_recording(d.path() / "elsewhere", "0.4.2", "b");
  fs::create_directory_symlink("..", d.path() / "in" / "loop");
  fs::create_directory_symlink(d.path() / "elsewhere", d.path() / "in" / "other");
  auto res = owl("data events --no-check-media " + q(d.path() / "in") + " -o " + q(d.path() / "ev"));
  ASSERT_EQ(res.rc, 0) << res.all();
  EXPECT_NE(res.out.find("1 episodes"), std::string::npos) << res.out;
  EXPECT_NE(res.err.find("in/loop: symbolic link to a directory, not followed"), std::string::npos) << res.err;
  EXPECT_NE(res.err.find("in/other: symbolic link to a directory, not followed"), std::string::npos) << res.err;
  // Followed on request, each directory once: the loop is reported, not searched forever.
  res = owl("data events --no-check-media --follow-symlinks " + q(d.path() / "in") + " -o " + q(d.path() / "ev2"));
  ASSERT_EQ(res.rc, 0) << res.all();
  EXPECT_NE(res.out.find("2 episodes"), std::string::npos) << res.out;
  EXPECT_NE(res.err.find("already searched"), std::string::npos) << res.err;
}

// ------------------------------------------------------------- 11: data merge

TEST(DataMerge, RefusesIncompleteOrMixedShardSets) {
  mcap_test::TempDir d;
  copy_recording(d.path() / "in", "0.5.1", "a");
  copy_recording(d.path() / "in", "0.4.2", "b");
  copy_recording(d.path() / "in", "0.5.1", "c");
  auto shard = [&](const std::string& s) {
    std::string out = d.file("s" + s.substr(0, 1) + "of" + s.substr(2));
    auto res = owl("data events --no-check-media --shard " + s + " " + q(d.path() / "in") + " -o " + q(out));
    EXPECT_EQ(res.rc, 0) << res.all();
    return q(out);
  };
  std::string s0of2 = shard("0/2"), s1of2 = shard("1/2"), s1of3 = shard("1/3");
  auto res = owl("data merge " + s0of2 + " -o " + q(d.path() / "m1"));
  EXPECT_EQ(res.rc, 1) << res.all();
  EXPECT_NE(res.err.find("shard 1 of 2 is missing"), std::string::npos) << res.err;
  EXPECT_FALSE(fs::exists(d.path() / "m1" / "meta.json"));
  res = owl("data merge " + s0of2 + " " + s1of3 + " -o " + q(d.path() / "m2"));
  EXPECT_EQ(res.rc, 1) << res.all();
  EXPECT_NE(res.err.find("is shard 1/3"), std::string::npos) << res.err;
  EXPECT_FALSE(fs::exists(d.path() / "m2" / "meta.json"));
  // A complete set merges; a partial one only when asked, and meta.json says so.
  res = owl("data merge " + s1of2 + " " + s0of2 + " -o " + q(d.path() / "m3"));
  EXPECT_EQ(res.rc, 0) << res.all();
  auto meta = nlohmann::json::parse(std::ifstream(d.path() / "m3" / "meta.json"));
  EXPECT_FALSE(meta.contains("partial")) << meta.dump();
  EXPECT_EQ(meta["num_episodes"], 3);
  res = owl("data merge --allow-partial " + s0of2 + " -o " + q(d.path() / "m4"));
  EXPECT_EQ(res.rc, 0) << res.all();
  meta = nlohmann::json::parse(std::ifstream(d.path() / "m4" / "meta.json"));
  ASSERT_TRUE(meta.contains("partial")) << meta.dump();
  EXPECT_EQ(meta["partial"]["shard_count"], 2);
  EXPECT_EQ(meta["partial"]["shards"], nlohmann::json::array({0}));
}

// -------------------------------------------------- 10: messages validate A BAD B

TEST(MessagesValidate, ChecksEveryFileAndFailsIfAnyFailed) {
  mcap_test::TempDir d;
  auto a = copy_recording(d.path(), "0.5.1", "a");
  auto b = copy_recording(d.path(), "0.4.2", "b");
  auto bad = copy_recording(d.path(), "0.5.1", "bad");
  auto flip = find_silent_flip(bad.string());
  ASSERT_TRUE(flip);
  poke(bad, flip->byte, flip->value);
  auto res = owl("messages validate " + q(a) + " " + q(bad) + " " + q(b));
  EXPECT_EQ(res.rc, 1) << res.all();
  EXPECT_NE(res.out.find(a.string() + ": "), std::string::npos) << res.out;
  EXPECT_NE(res.all().find(bad.string()), std::string::npos) << res.all();
  EXPECT_NE(res.out.find(b.string() + ": "), std::string::npos) << res.out;  // checked after BAD
  EXPECT_NE(res.out.find("3 files: 2 ok, 1 failed"), std::string::npos) << res.out;
  res = owl("messages validate " + q(a) + " " + q(b));
  EXPECT_EQ(res.rc, 0) << res.all();
}

// ----------------------------------------------------- smaller fixes of the same round

TEST(SmallFixes, RecoverNamesTheFileAndLeavesNoTmp) {
  mcap_test::TempDir d;
  auto f = copy_recording(d.path(), "0.5.1", "rec");
  // A Header whose library string runs past its record.
  auto b = mcap_test::read_bytes(f.string());
  const uint64_t len_at = 8 + 9 + 4 + 3;  // after the "owa" profile: library length
  b[len_at] = 0xFF, b[len_at + 1] = 0xFF;
  mcap_test::write_bytes(d.file("badheader.mcap"), b);
  auto res = owl("mcap recover " + q(d.path() / "badheader.mcap") + " " + q(d.path() / "out.mcap"));
  EXPECT_EQ(res.rc, 1) << res.all();
  EXPECT_NE(res.err.find(d.file("badheader.mcap")), std::string::npos) << res.err;
  // An output that cannot be written (a directory): error, no OUT.tmp left.
  fs::create_directory(d.path() / "outdir");
  res = owl("mcap recover " + q(f) + " " + q(d.path() / "outdir"));
  EXPECT_EQ(res.rc, 1) << res.all();
  EXPECT_FALSE(fs::exists(d.path() / "outdir.tmp"));
}

TEST(SmallFixes, UncheckedValuesAreUsageErrors) {
  auto f = (kReal / "0.5.1.mcap").string();
  EXPECT_EQ(owl("mcap cat -n 0 " + q(f)).rc, 2);
  EXPECT_EQ(owl("mcap cat -n -1 " + q(f)).rc, 2);
  mcap_test::TempDir d;
  EXPECT_EQ(owl("data events --screen-gap -1 " + q(f) + " -o " + q(d.path() / "e")).rc, 2);
  EXPECT_EQ(owl("data events --screen-hz -5 " + q(f) + " -o " + q(d.path() / "e")).rc, 2);
  EXPECT_EQ(owl("data vocab --pad-id -7").rc, 2);
  // A pad id that is an event token's id.
  auto res = owl("data vocab --pad-id 1 -o " + q(d.path() / "v.json"));
  EXPECT_EQ(res.rc, 1) << res.all();
  EXPECT_NE(res.err.find("is the id of event token"), std::string::npos) << res.err;
  EXPECT_FALSE(fs::exists(d.path() / "v.json"));
}

TEST(SmallFixes, LogTimesAboveInt64MaxAreRejected) {
  mcap_test::TempDir d;
  mcap::WriterOptions wo;
  wo.profile = "owa";
  wo.library = "mcap-owa-support 0.5.6; mcap 1.2.0";
  {
    mcap::Writer w(d.file("late.mcap"), wo);
    uint16_t s = w.add_schema("desktop/KeyboardEvent", "jsonschema", mcap::ByteBuffer{'{', '}'});
    uint16_t c = w.add_channel("keyboard", "json", s);
    std::string p = R"({"event_type":"press","vk":65,"timestamp":1})";
    w.write(c, uint64_t{1} << 63, mcap::ByteView(reinterpret_cast<const uint8_t*>(p.data()), p.size()));
    w.close();
  }
  auto res = owl("messages validate " + q(d.path() / "late.mcap"));
  EXPECT_EQ(res.rc, 1) << res.all();
  EXPECT_NE(res.all().find("above INT64_MAX"), std::string::npos) << res.all();
  res = owl("data events --no-check-media " + q(d.path() / "late.mcap") + " -o " + q(d.path() / "ev"));
  EXPECT_EQ(res.rc, 1) << res.all();
  EXPECT_NE(res.err.find("above INT64_MAX"), std::string::npos) << res.err;
}

TEST(SmallFixes, DatasetErrorsNameTheFile) {
  mcap_test::TempDir d;
  fs::create_directory(d.path() / "notadataset");
  auto res = owl("data fsl " + q(d.path() / "notadataset") + " -o " + q(d.path() / "fsl"));
  EXPECT_EQ(res.rc, 1) << res.all();
  EXPECT_NE(res.err.find("notadataset: not an event dataset (no meta.json"), std::string::npos) << res.err;
  // A packed dataset whose vocabulary is damaged: the error names vocab.json.
  ASSERT_EQ(owl("data synth -n 300 -o " + q(d.path() / "ev.jsonl")).rc, 0);
  auto r = owl("data fsl " + q(d.path() / "ev.jsonl") + " -o " + q(d.path() / "fsl"));
  ASSERT_EQ(r.rc, 0) << r.all();
  // Events that do not fit in --seq-len are counted on stderr, not dropped silently.
  r = owl("data fsl --seq-len 10 " + q(d.path() / "ev.jsonl") + " -o " + q(d.path() / "fsl10"));
  EXPECT_NE(r.err.find("were dropped because they do not fit"), std::string::npos) << r.all();
  { std::ofstream(d.path() / "fsl" / "vocab.json") << "{\"tokens\": 5}"; }
  res = owl("data inspect " + q(d.path() / "fsl"));
  EXPECT_EQ(res.rc, 1) << res.all();
  EXPECT_NE(res.err.find("vocab.json"), std::string::npos) << res.err;
}

}  // namespace
