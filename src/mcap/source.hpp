// Random-access byte sources the readers read from.
#pragma once

#include "mcap/records.hpp"

#include <cstdint>
#include <memory>
#include <string>

namespace d2e::mcap {

class Source {
 public:
  virtual ~Source() = default;
  virtual uint64_t size() const = 0;
  // Reads exactly n bytes at offset into dst; throws mcap::Error on a short read.
  virtual void read(uint64_t offset, size_t n, uint8_t* dst) = 0;
  // Name for error messages (the path for files).
  virtual const std::string& name() const = 0;
  // Bytes read so far (for benchmarks and the KB-per-item figures).
  uint64_t bytes_read() const { return bytes_read_; }

 protected:
  uint64_t bytes_read_ = 0;
};

// A file read with pread(2); its size is taken when it is opened.
class FileSource final : public Source {
 public:
  explicit FileSource(std::string path);
  ~FileSource() override;
  uint64_t size() const override { return size_; }
  void read(uint64_t offset, size_t n, uint8_t* dst) override;
  const std::string& name() const override { return path_; }

 private:
  std::string path_;
  int fd_ = -1;
  uint64_t size_ = 0;
};

// Bytes in memory (not owned unless constructed from a buffer).
class MemorySource final : public Source {
 public:
  MemorySource(ByteView bytes, std::string name = "<memory>");
  explicit MemorySource(ByteBuffer bytes, std::string name = "<memory>");
  uint64_t size() const override { return view_.size(); }
  void read(uint64_t offset, size_t n, uint8_t* dst) override;
  const std::string& name() const override { return name_; }

 private:
  ByteBuffer owned_;
  ByteView view_;
  std::string name_;
};

std::unique_ptr<Source> open_file(const std::string& path);

}  // namespace d2e::mcap
