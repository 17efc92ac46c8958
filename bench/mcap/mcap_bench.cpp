// MCAP throughput and latency benchmark (one core).
//
//   mcap_bench [--dir DIR] [--scale S] [--only a|b|c]
//
//   (a) 1,000,000 JSON input-event messages of about 95 bytes, default writer
//       options (1 MiB chunks, zstd level 1): write, indexed read (log-time
//       order), streamed read.
//   (b) 10,000 binary messages of 100 KB (a noisy, compressible image): same.
//   (c) an hour of 1 kHz messages (3.6 M): latency of an indexed read of one
//       second from the middle of the file (first message, whole range, bytes
//       read from the file).
//
// Baselines measured in the same run: a memcpy pass over the payloads, plain
// ZSTD_compressCCtx (level 1) of the file's uncompressed chunk contents, plain
// ZSTD_decompressDCtx of its chunks, and for (c) pread + decompress of the chunks
// that cover the second. --scale shrinks the message counts (for a quick run).
// Files go to DIR (default /tmp) and are read back from the page cache.
#include "bench_clock.hpp"
#include "mcap/codec.hpp"
#include "mcap/reader.hpp"
#include "mcap/stream_reader.hpp"
#include "mcap/writer.hpp"

#include <zlib.h>
#include <zstd.h>
#ifdef D2E_HAVE_LIBDEFLATE
#include <libdeflate.h>
#endif

#include <sys/resource.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <string>
#include <vector>

using namespace d2e;

namespace {

using bench::thread_cpu_seconds;
using bench::wall_seconds;
long minor_faults() {
  rusage ru{};
  getrusage(RUSAGE_THREAD, &ru);
  return ru.ru_minflt;
}
struct Stamp {
  double cpu = thread_cpu_seconds(), wall = wall_seconds();
  long faults = minor_faults();
};
struct Span {
  double cpu, wall;
  long faults = 0;  // minor page faults (fresh memory touched)
};
Span since(const Stamp& t) {
  return {thread_cpu_seconds() - t.cpu, wall_seconds() - t.wall, minor_faults() - t.faults};
}

struct Rng {
  uint64_t s = 0x2545F4914F6CDD1Dull;
  uint64_t next() {
    s ^= s << 13;
    s ^= s >> 7;
    s ^= s << 17;
    return s;
  }
};

// Payloads stored back to back, with their offsets.
struct Payloads {
  std::vector<uint8_t> bytes;
  std::vector<size_t> offsets{0};
  size_t count() const { return offsets.size() - 1; }
  mcap::ByteView at(size_t i) const { return {bytes.data() + offsets[i], offsets[i + 1] - offsets[i]}; }
  void add(const void* p, size_t n) {
    auto b = static_cast<const uint8_t*>(p);
    bytes.insert(bytes.end(), b, b + n);
    offsets.push_back(bytes.size());
  }
};

Payloads json_events(size_t n, uint64_t t0, uint64_t step) {
  static const char* types[] = {"press", "release", "move", "scroll"};
  Payloads p;
  p.bytes.reserve(n * 100);
  p.offsets.reserve(n + 1);
  Rng rng;
  char buf[256];
  for (size_t i = 0; i < n; ++i) {
    uint64_t r = rng.next();
    int len = std::snprintf(
        buf, sizeof buf, "{\"event_type\":\"%s\",\"vk\":%u,\"scan\":%u,\"x\":%u,\"y\":%u,\"timestamp\":%llu}",
        types[r & 3], unsigned(8 + (r >> 8) % 250), unsigned((r >> 16) % 128), unsigned((r >> 24) % 1920),
        unsigned((r >> 36) % 1080), static_cast<unsigned long long>(t0 + i * step));
    p.add(buf, static_cast<size_t>(len));
  }
  return p;
}

// 64 distinct 100 KB frames of a noisy gradient image (the writer cycles through them).
Payloads noisy_frames(size_t frames, size_t size) {
  Payloads p;
  Rng rng;
  std::vector<uint8_t> f(size);
  for (size_t k = 0; k < frames; ++k) {
    for (size_t i = 0; i < size; ++i) {
      size_t x = i % 320, y = i / 320;
      // a smooth gradient; a quarter of the pixels carry 2 bits of noise
      uint64_t r = rng.next();
      f[i] = static_cast<uint8_t>((x + 2 * y + 7 * k) / 4 + ((r & 3) == 0 ? (r >> 2) & 3 : 0));
    }
    p.add(f.data(), f.size());
  }
  return p;
}

struct Row {
  std::string workload, what;
  double seconds;  // CPU time
  double wall;
  long faults;
  double bytes;     // payload bytes processed
  double messages;  // 0: not a message operation
  std::string note;
};
std::vector<Row> rows;

void add_row(std::string w, std::string what, Span s, double bytes, double msgs, std::string note = {}) {
  if (s.faults > 1000) note += (note.empty() ? "" : "; ") + std::to_string(s.faults / 1000) + "k page faults";
  rows.push_back({std::move(w), std::move(what), s.cpu, s.wall, s.faults, bytes, msgs, std::move(note)});
}

// Keeps the compiler from dropping the work whose result nobody else uses.
volatile uint64_t g_sink = 0;

std::string mb_read(uint64_t bytes) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.1f MB read", double(bytes) / 1e6);
  return buf;
}

struct ChunkSet {
  std::vector<mcap::ByteBuffer> compressed, uncompressed;
  size_t compressed_bytes = 0, uncompressed_bytes = 0;
};

// The file's chunks, compressed and uncompressed, read once (untimed) for the baselines.
ChunkSet load_chunks(const std::string& path) {
  ChunkSet cs;
  mcap::FileSource src(path);
  mcap::StreamOptions so;
  so.expand_chunks = false;
  mcap::StreamReader sr(src, so);
  mcap::RecordRef r;
  mcap::Decompressor d;
  while (sr.next(r)) {
    if (r.op() != mcap::Opcode::Chunk) continue;
    mcap::Chunk c = mcap::decode_chunk(r.body);
    cs.compressed.emplace_back(c.records.begin(), c.records.end());
    mcap::ByteBuffer u;
    d.decompress(c.compression, c.records, c.uncompressed_size, u);
    cs.compressed_bytes += c.records.size();
    cs.uncompressed_bytes += u.size();
    cs.uncompressed.push_back(std::move(u));
  }
  return cs;
}

// Writes, reads back and measures one throughput workload.
void throughput(const std::string& name, const std::string& path, const Payloads& pool, size_t n, uint64_t step,
                bool ablations) {
  double payload_bytes = 0;
  for (size_t i = 0; i < n; ++i) payload_bytes += double(pool.at(i % pool.count()).size());

  // baseline: memcpy of every payload into a 1 MiB buffer
  {
    std::vector<uint8_t> dst(1 << 20);
    size_t at = 0;
    uint64_t sink = 0;
    Stamp t;
    for (size_t i = 0; i < n; ++i) {
      auto p = pool.at(i % pool.count());
      if (at + p.size() > dst.size()) {
        sink += dst[at / 2];
        at = 0;
      }
      std::memcpy(dst.data() + at, p.data(), p.size());
      at += p.size();
    }
    Span s = since(t);
    g_sink = g_sink + sink + dst[7];
    add_row(name, "baseline: memcpy payloads", s, payload_bytes, double(n));
  }

  // d2e write (default options: 1 MiB chunks, zstd level 1, CRCs, indexes), then
  // the same without CRCs, to show what they cost.
  auto write_once = [&](const mcap::WriterOptions& opt) {
    Stamp t;
    mcap::Writer w(path, opt);
    uint16_t s = w.add_schema("bench/Event", "jsonschema", {'{', '}'});
    uint16_t ch = w.add_channel("events", "json", s);
    for (size_t i = 0; i < n; ++i)
      w.write(ch, 1'700'000'000'000'000'000ull + i * step, pool.at(i % pool.count()), uint32_t(i));
    w.close();
    return since(t);
  };
  auto note = [&] {
    char buf[96];
    std::snprintf(buf, sizeof buf, "file %.1f MB", double(std::filesystem::file_size(path)) / 1e6);
    return std::string(buf);
  };
  if (ablations) {
    // Alternating runs, best of two each, so that neither pays the first-run costs alone.
    mcap::WriterOptions no_crc;
    no_crc.chunk_crc = no_crc.data_section_crc = no_crc.summary_crc = no_crc.attachment_crc = false;
    mcap::WriterOptions no_index = no_crc;
    no_index.message_indexes = false;
    Span best_crc{1e9, 1e9, 0}, best_idx{1e9, 1e9, 0}, best{1e9, 1e9, 0};
    auto keep = [](Span& b, Span s) {
      if (s.cpu < b.cpu) b = s;
    };
    for (int rep = 0; rep < 2; ++rep) {
      keep(best_idx, write_once(no_index));
      keep(best_crc, write_once(no_crc));
      keep(best, write_once(mcap::WriterOptions{}));
    }
    add_row(name, "d2e Writer, CRCs+message indexes off (abl.)", best_idx, payload_bytes, double(n));
    add_row(name, "d2e Writer, CRCs off (ablation)", best_crc, payload_bytes, double(n));
    add_row(name, "d2e Writer (zstd-1, 1 MiB chunks)", best, payload_bytes, double(n), "best of 2; " + note());
  } else {
    Span s = write_once(mcap::WriterOptions{});  // before note(): it reads the file's size
    add_row(name, "d2e Writer (zstd-1, 1 MiB chunks)", s, payload_bytes, double(n), note());
  }
  ChunkSet cs = load_chunks(path);
  {
    ZSTD_CCtx* cctx = ZSTD_createCCtx();
    std::vector<uint8_t> out;
    Stamp t;
    for (auto& u : cs.uncompressed) {
      out.resize(ZSTD_compressBound(u.size()));
      size_t r = ZSTD_compressCCtx(cctx, out.data(), out.size(), u.data(), u.size(), 1);
      if (ZSTD_isError(r)) std::abort();
    }
    Span s = since(t);
    ZSTD_freeCCtx(cctx);
    char note[96];
    std::snprintf(note, sizeof note, "%zu chunks, %.1f MB records", cs.uncompressed.size(),
                  cs.uncompressed_bytes / 1e6);
    add_row(name, "baseline: ZSTD_compress chunks (lvl 1)", s, payload_bytes, double(n), note);
  }
  // The two CRCs the writer computes by default: chunk CRC over the uncompressed
  // records, data-section CRC over the written (compressed) bytes.
  {
    Stamp t;
    uLong a = 0;
    for (auto& u : cs.uncompressed) a = crc32(a, u.data(), uInt(u.size()));
    for (auto& c : cs.compressed) a = crc32(a, c.data(), uInt(c.size()));
    g_sink = g_sink + a;
    char note[96];
    std::snprintf(note, sizeof note, "%.1f MB hashed", (cs.uncompressed_bytes + cs.compressed_bytes) / 1e6);
    add_row(name, "baseline: zlib crc32 of records+compressed", since(t), payload_bytes, double(n), note);
  }
#ifdef D2E_HAVE_LIBDEFLATE
  {
    Stamp t;
    uint32_t a = 0;
    for (auto& u : cs.uncompressed) a = libdeflate_crc32(a, u.data(), u.size());
    for (auto& c : cs.compressed) a = libdeflate_crc32(a, c.data(), c.size());
    g_sink = g_sink + a;
    add_row(name, "baseline: libdeflate crc32 of the same", since(t), payload_bytes, double(n), "(PCLMUL)");
  }
#endif
  {
    ZSTD_DCtx* dctx = ZSTD_createDCtx();
    std::vector<uint8_t> out;
    Stamp t;
    for (size_t i = 0; i < cs.compressed.size(); ++i) {
      out.resize(cs.uncompressed[i].size());
      size_t r = ZSTD_decompressDCtx(dctx, out.data(), out.size(), cs.compressed[i].data(), cs.compressed[i].size());
      if (ZSTD_isError(r)) std::abort();
    }
    Span s = since(t);
    ZSTD_freeDCtx(dctx);
    add_row(name, "baseline: ZSTD_decompress chunks", s, payload_bytes, double(n));
  }
  // d2e indexed read, log-time order, touching every payload: CRC checks on (the default)
  // and off, best of 3 interleaved, and their ratio.
  {
    auto read_once = [&](bool crc, uint64_t& bytes_read) {
      Stamp t;
      mcap::ReaderOptions ro;
      ro.verify_crcs = crc;
      mcap::Reader r(path, ro);
      auto cursor = r.messages();
      mcap::MessageView v;
      size_t count = 0;
      uint64_t sum = 0;
      while (cursor.next(v)) {
        ++count;
        sum += v.message.data.size() + v.message.data[0];
      }
      Span s = since(t);
      if (count != n) std::fprintf(stderr, "indexed read got %zu messages, expected %zu\n", count, n);
      bytes_read = r.source().bytes_read();
      g_sink = g_sink + sum;
      return s;
    };
    Span on{1e9, 1e9, 0}, off{1e9, 1e9, 0};
    uint64_t bytes_read = 0;
    for (int rep = 0; rep < 3; ++rep) {
      Span a = read_once(true, bytes_read), b = read_once(false, bytes_read);
      if (a.cpu < on.cpu) on = a;
      if (b.cpu < off.cpu) off = b;
    }
    char ratio[64];
    std::snprintf(ratio, sizeof ratio, "CRC on/off time %.3fx", on.cpu / off.cpu);
    add_row(name, "d2e Reader (indexed, log-time, CRC on)", on, payload_bytes, double(n),
            mb_read(bytes_read) + "; " + ratio);
    add_row(name, "d2e Reader (indexed, log-time, CRC off)", off, payload_bytes, double(n), mb_read(bytes_read));
  }
  for (bool crc : {true, false}) {
    Stamp t;
    mcap::FileSource src(path);
    mcap::StreamOptions so;
    so.verify_crcs = crc;
    mcap::StreamReader sr(src, so);
    mcap::RecordRef rec;
    size_t count = 0;
    uint64_t sum = 0;
    while (sr.next(rec)) {
      if (rec.op() != mcap::Opcode::Message) continue;
      mcap::Message m = mcap::decode_message(rec.body);
      ++count;
      sum += m.data.size() + m.data[0];
    }
    Span s = since(t);
    if (count != n) std::fprintf(stderr, "streamed read got %zu messages, expected %zu\n", count, n);
    add_row(name, crc ? "d2e StreamReader (CRC checks on)" : "d2e StreamReader (CRC checks off)", s, payload_bytes,
            double(count));
    g_sink = g_sink + sum;
  }
}

// (c): one second from the middle of an hour at 1 kHz.
void latency(const std::string& path, double scale) {
  const uint64_t seconds = std::max<uint64_t>(10, uint64_t(3600 * scale));
  const uint64_t rate = 1000, n = seconds * rate, step = 1'000'000;  // 1 ms
  const uint64_t t0 = 1'700'000'000'000'000'000ull;
  Payloads pool = json_events(100'000, t0, step);
  double payload_bytes = 0;
  {
    Stamp t;
    mcap::Writer w(path, mcap::WriterOptions{});
    uint16_t s = w.add_schema("bench/Event", "jsonschema", {'{', '}'});
    uint16_t ch = w.add_channel("events", "json", s);
    for (uint64_t i = 0; i < n; ++i) {
      auto p = pool.at(i % pool.count());
      payload_bytes += double(p.size());
      w.write(ch, t0 + i * step, p, uint32_t(i));
    }
    w.close();
    char note[96];
    std::snprintf(note, sizeof note, "%llu s at 1 kHz, file %.1f MB", static_cast<unsigned long long>(seconds),
                  double(std::filesystem::file_size(path)) / 1e6);
    add_row("c", "d2e Writer (whole file)", since(t), payload_bytes, double(n), note);
  }
  const uint64_t start = t0 + (seconds / 2) * 1'000'000'000ull, end = start + 1'000'000'000ull;
  // d2e: open + first message + whole range, through a fresh Reader (page cache warm).
  for (int rep = 0; rep < 3; ++rep) {
    Stamp t;
    auto src = std::make_unique<mcap::FileSource>(path);
    mcap::Reader r(std::move(src));
    double open_s = since(t).cpu;
    mcap::ReadOptions opt;
    opt.start_time = start;
    opt.end_time = end;
    auto cursor = r.messages(opt);
    mcap::MessageView v;
    size_t count = 0;
    double first_s = 0;
    while (cursor.next(v)) {
      if (count++ == 0) first_s = since(t).cpu;
    }
    Span all_s = since(t);
    if (rep < 2) continue;  // the last of three runs is reported
    char note[160];
    std::snprintf(note, sizeof note, "%zu msgs; open %.2f ms, first msg %.2f ms; %.2f MB read of %.1f MB", count,
                  open_s * 1e3, first_s * 1e3, r.source().bytes_read() / 1e6, r.source().size() / 1e6);
    add_row("c", "d2e Reader: 1 s from the middle", all_s, 0, double(count), note);
    // baseline: pread + ZSTD_decompress of just the chunks that overlap the second
    Stamp tb;
    mcap::FileSource raw(path);
    ZSTD_DCtx* dctx = ZSTD_createDCtx();
    size_t chunks = 0;
    for (auto& ci : r.chunk_indexes()) {
      if (ci.message_end_time < start || ci.message_start_time >= end) continue;
      mcap::ByteBuffer rec(ci.chunk_length), out(ci.uncompressed_size);
      raw.read(ci.chunk_start_offset, ci.chunk_length, rec.data());
      mcap::ChunkHeader h = mcap::decode_chunk_header(mcap::ByteView(rec).subspan(9), ci.chunk_length - 9);
      size_t rr = ZSTD_decompressDCtx(dctx, out.data(), out.size(), rec.data() + 9 + h.records_offset, h.records_size);
      if (ZSTD_isError(rr)) std::abort();
      ++chunks;
    }
    ZSTD_freeDCtx(dctx);
    std::snprintf(note, sizeof note, "%zu chunks, %.2f MB read", chunks, raw.bytes_read() / 1e6);
    add_row("c", "baseline: pread+ZSTD_decompress those chunks", since(tb), 0, 0, note);
  }
}

void print_table() {
  std::printf("\n%-3s %-45s %9s %9s %8s %8s  %s\n", "", "operation", "cpu ms", "wall ms", "MB/s", "msg/s", "notes");
  std::string last;
  double base_write = 0, base_read = 0;
  for (auto& r : rows) {
    if (r.workload != last) {
      std::printf("\n");
      last = r.workload;
      base_write = base_read = 0;
      for (auto& b : rows) {
        if (b.workload != r.workload) continue;
        if (b.what.starts_with("baseline: ZSTD_compress")) base_write = b.seconds;
        if (b.what.starts_with("baseline: ZSTD_decompress") || b.what.starts_with("baseline: pread"))
          base_read = b.seconds;
      }
    }
    std::string note = r.note;
    char ratio[80] = "";
    if (r.what.starts_with("d2e Writer") && base_write > 0)
      std::snprintf(ratio, sizeof ratio, "%.2fx ZSTD_compress time; ", r.seconds / base_write);
    if ((r.what.starts_with("d2e Reader") || r.what.starts_with("d2e Stream")) && base_read > 0)
      std::snprintf(ratio, sizeof ratio, "%.2fx baseline time; ", r.seconds / base_read);
    char mbs[32] = "", mps[32] = "";
    if (r.bytes > 0) std::snprintf(mbs, sizeof mbs, "%.0f", r.bytes / 1e6 / r.seconds);
    double rate = r.messages / r.seconds;
    if (r.messages > 0) std::snprintf(mps, sizeof mps, rate >= 1e6 ? "%.2fM" : "%.0f", rate >= 1e6 ? rate / 1e6 : rate);
    std::printf("%-3s %-45s %9.1f %9.1f %8s %8s  %s%s\n", r.workload.c_str(), r.what.c_str(), r.seconds * 1e3,
                r.wall * 1e3, mbs, mps, ratio, note.c_str());
  }
  std::printf("\n(a) targets (fastest public C++ MCAP library on this machine): write 3.5 Mmsg/s, read 8 Mmsg/s.\n");
  std::printf("Rates and ratios use CPU time (one core); so do the open and first-message latencies in (c).\n");
  std::printf(
      "MB/s counts message payload bytes; reads come from the page cache. Ratios: writers against the\n"
      "ZSTD_compress row, readers against the ZSTD_decompress (or pread+decompress) row of their workload.\n");
}

}  // namespace

int main(int argc, char** argv) {
  std::string dir = "/tmp", only;
  double scale = 1.0;
  for (int i = 1; i < argc; ++i) {
    std::string a = argv[i];
    if (a == "--dir" && i + 1 < argc) dir = argv[++i];
    else if (a == "--scale" && i + 1 < argc) scale = std::stod(argv[++i]);
    else if (a == "--only" && i + 1 < argc) only = argv[++i];
    else {
      std::fprintf(stderr, "usage: mcap_bench [--dir DIR] [--scale S] [--only a|b|c]\n");
      return 2;
    }
  }
  try {
    std::string pa = dir + "/d2e_bench_a.mcap", pb = dir + "/d2e_bench_b.mcap", pc = dir + "/d2e_bench_c.mcap";
    if (only.empty() || only == "a") {
      size_t n = std::max<size_t>(1000, size_t(1'000'000 * scale));
      Payloads p = json_events(n, 1'700'000'000'000'000'000ull, 1'000'000);
      std::fprintf(stderr, "(a) %zu JSON messages, mean %.1f bytes\n", n, double(p.bytes.size()) / double(n));
      throughput("a", pa, p, n, 1'000'000, true);
      std::filesystem::remove(pa);
    }
    if (only.empty() || only == "b") {
      size_t n = std::max<size_t>(100, size_t(10'000 * scale));
      Payloads p = noisy_frames(64, 100'000);
      std::fprintf(stderr, "(b) %zu binary messages of 100 KB\n", n);
      throughput("b", pb, p, n, 33'000'000, false);
      std::filesystem::remove(pb);
    }
    if (only.empty() || only == "c") {
      std::fprintf(stderr, "(c) latency of one second from the middle of an hour at 1 kHz\n");
      latency(pc, scale);
      std::filesystem::remove(pc);
    }
    print_table();
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "mcap_bench: %s\n", e.what());
    return 1;
  }
}
