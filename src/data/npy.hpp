// Internal to d2e_data: not part of its API.
// Also used by d2e_policy (it reads the sim demos' .npy files with Array) and fuzz/fuzz_npy_reader.cpp.
// Minimal NumPy .npy files: C-order arrays written (format 1.0) through a writable memory map and
// read back (formats 1.0, 2.0, 3.0) through a read-only one, so neither side copies the data.
#pragma once

#include "data/output_file.hpp"

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

namespace d2e::data::npy {

// The header bytes ("\x93NUMPY", version 1.0, dict, padded so the data starts 64-aligned).
std::string make_header(const std::string& descr, const std::vector<int64_t>& shape);

// A new .npy file of the given dtype ("<i4", "|u1", ...) and shape, mapped for writing.
// Space is reserved first (a full disk is an error here, not a SIGBUS later); written under a
// unique temporary name (see OutputFile); commit() flushes, unmaps and renames it to path.
class Writer {
 public:
  Writer(const std::string& path, const std::string& descr, const std::vector<int64_t>& shape, size_t item_size);
  ~Writer();
  Writer(const Writer&) = delete;
  Writer& operator=(const Writer&) = delete;
  void* data() { return data_; }
  void commit();

 private:
  std::string path_, tmp_;
  int fd_ = -1;
  void* map_ = nullptr;
  size_t map_size_ = 0;
  void* data_ = nullptr;
};

// A new .npy file written sequentially with large write() calls (no memory map, no page
// faults on the output): space for header + data is reserved by the constructor; write()
// appends data bytes; commit() checks the size and renames (see OutputFile).
class StreamWriter {
 public:
  StreamWriter(const std::string& path, const std::string& descr, const std::vector<int64_t>& shape, size_t item_size);
  void write(const void* data, size_t size) { file_.write(data, size); }
  // Writes data bytes at an offset into the data (thread-safe).
  void write_data_at(uint64_t offset, const void* data, size_t size) { file_.write_at(header_ + offset, data, size); }
  void commit() { file_.commit(); }
  const std::string& path() const { return file_.path(); }

 private:
  OutputFile file_;
  uint64_t header_ = 0;
};

// What a .npy file's header says, checked against the file: the magic, a version 1, 2 or 3, a
// header length inside the file, the header a Python dict of exactly 'descr' (a plain dtype such
// as '<f4', '|u1', '<i8': byte order, kind b/i/u/f/c, item size 1..16), 'fortran_order' (False)
// and 'shape' (a tuple of at most 32 non-negative integers), and the data exactly
// item size x product of the shape bytes long (no overflow). Throws data::Error naming `path`
// and what is wrong; never reads outside `bytes`.
struct Header {
  int version = 1;
  std::string descr;
  size_t item_size = 0;
  std::vector<int64_t> shape;
  size_t count = 0;        // elements (product of the shape)
  size_t data_offset = 0;  // where the data starts
  size_t data_size = 0;    // = count * item_size = bytes.size() - data_offset
};
Header parse_header(std::span<const unsigned char> bytes, const std::string& path);

// A .npy file mapped read-only (its header checked by parse_header).
class Array {
 public:
  Array() = default;
  explicit Array(const std::string& path);
  ~Array();
  Array(Array&& o) noexcept;
  Array& operator=(Array&& o) noexcept;
  Array(const Array&) = delete;
  Array& operator=(const Array&) = delete;

  const std::string& descr() const { return descr_; }
  const std::vector<int64_t>& shape() const { return shape_; }
  const void* data() const { return data_; }
  size_t data_size() const { return data_size_; }
  size_t count() const { return count_; }
  size_t item_size() const { return item_size_; }
  // Typed view; throws data::Error if the dtype is not `descr` (whose item size is sizeof(T)).
  template <class T>
  std::span<const T> as(const char* descr) const {
    check(descr, sizeof(T));
    return {static_cast<const T*>(data_), count_};
  }

 private:
  void check(const char* descr, size_t item) const;
  std::string path_, descr_;
  std::vector<int64_t> shape_;
  void* map_ = nullptr;
  size_t map_size_ = 0;
  const void* data_ = nullptr;
  size_t data_size_ = 0;
  size_t count_ = 0;  // elements, from the shape
  size_t item_size_ = 0;
};

}  // namespace d2e::data::npy
