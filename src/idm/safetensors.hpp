// Internal to d2e_idm: not part of its API.
// safetensors files (no libtorch) and atomic file replacement.
//
// Layout (the public safetensors format): 8 bytes little-endian u64 N, then N bytes of UTF-8 JSON
// {"NAME": {"dtype": "F32", "shape": [..], "data_offsets": [begin, end]}, ...,
//  "__metadata__": {"key": "string value", ...}}, padded with spaces to a multiple of 8, then the
// raw little-endian tensor bytes; offsets are relative to the end of the header. d2e writes
// tensors in name order, contiguous, row-major. Python, numpy only:
//   n = int.from_bytes(f.read(8), "little"); h = json.loads(f.read(n)); base = 8 + n
//   a = np.frombuffer(buf, np.float32, count=..., offset=base + h[name]["data_offsets"][0]).reshape(h[name]["shape"])
#pragma once

#include <nlohmann/json.hpp>

#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <string>
#include <vector>

namespace d2e::idm {

struct SafeTensorView {
  std::string name;
  std::string dtype;  // "F32", "I64", ...
  std::vector<int64_t> shape;
  const void* data = nullptr;
  size_t bytes = 0;
};

// Writes atomically (temporary file, fsync, rename). Metadata values must be strings. With
// record_checksum, the file's CRC-32 is recorded in its folder's checksums.json (see below).
void write_safetensors(const std::filesystem::path& path, const std::vector<SafeTensorView>& tensors,
                       const std::map<std::string, std::string>& metadata, bool record_checksum = false);

struct SafeTensorEntry {
  std::string dtype;
  std::vector<int64_t> shape;
  size_t begin = 0, end = 0;  // into data
};
struct SafetensorsFile {
  std::map<std::string, SafeTensorEntry> tensors;
  std::map<std::string, std::string> metadata;
  std::vector<uint8_t> data;  // everything after the header
  // Reads and validates (header size, JSON, offsets inside the file and matching dtype x shape);
  // throws std::runtime_error naming the file and the problem. Without with_data only the header is
  // read (and checked against the file's size): `data` stays empty.
  static SafetensorsFile read(const std::filesystem::path& path, bool with_data = true);
};
size_t dtype_size(const std::string& dtype);  // 0 if unknown

// Replaces `path` atomically: `write` fills a temporary file next to it (path + ".tmp"), which
// is fsynced and renamed over `path`. On any failure (e.g. a full disk) the temporary is removed,
// `path` is untouched, and std::runtime_error is thrown. With record_checksum the new file's size and
// CRC-32 are recorded in checksums.json beside it (written before the rename with both the old and
// the new file's sums, after it with the new one's only, so that a crash anywhere leaves a file that
// verifies).
void replace_file_atomically(const std::filesystem::path& path,
                             const std::function<void(const std::filesystem::path& tmp)>& write,
                             bool record_checksum = false);

// Run files' checksums: FOLDER/checksums.json
//   {"format": "d2e-idm-checksums/1", "files": {"checkpoint.pt": [{"size": N, "crc32": "89abcdef"}], ...}}
// (CRC-32 as zlib.crc32 computes it, 8 hex digits). A file verifies when its size and CRC match one
// of its entries.
struct FileChecksum {
  uint64_t size = 0;
  uint32_t crc32 = 0;
};
FileChecksum file_checksum(const std::filesystem::path& path);  // reads the whole file
// Verifies `path` against the checksums.json of its folder. Returns false when there is nothing to
// verify against (no checksums.json, or no entry for the file: a run of an older d2e, or a copied
// file); throws std::runtime_error naming the file when it matches none of its entries (corrupt) or
// when checksums.json itself cannot be read.
bool verify_checksum(const std::filesystem::path& path);
void write_text_atomically(const std::filesystem::path& path, const std::string& text);

}  // namespace d2e::idm
