#include "mcap/source.hpp"

#include "mcap/errors.hpp"

#include <sys/stat.h>

#include <cerrno>
#include <cstring>
#include <fcntl.h>
#include <unistd.h>

namespace d2e::mcap {

FileSource::FileSource(std::string path) : path_(std::move(path)) {
  fd_ = ::open(path_.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd_ < 0) throw Error(std::string("cannot open: ") + std::strerror(errno), path_);
  struct stat st {};
  if (::fstat(fd_, &st) != 0) {
    int e = errno;
    ::close(fd_);
    throw Error(std::string("cannot stat: ") + std::strerror(e), path_);
  }
  if (S_ISDIR(st.st_mode)) {
    ::close(fd_);
    throw Error("is a directory, not an MCAP file", path_);
  }
  size_ = static_cast<uint64_t>(st.st_size);
}

FileSource::~FileSource() {
  if (fd_ >= 0) ::close(fd_);
}

void FileSource::read(uint64_t offset, size_t n, uint8_t* dst) {
  if (offset > size_ || n > size_ - offset)
    throw Error(
        "read of " + std::to_string(n) + " bytes runs past the end of the file (" + std::to_string(size_) + " bytes)",
        path_, offset);
  size_t done = 0;
  while (done < n) {
    ssize_t r = ::pread(fd_, dst + done, n - done, static_cast<off_t>(offset + done));
    if (r < 0) {
      if (errno == EINTR) continue;
      throw Error(std::string("read failed: ") + std::strerror(errno), path_, offset + done);
    }
    if (r == 0) throw Error("file ended early (was it truncated while open?)", path_, offset + done);
    done += static_cast<size_t>(r);
  }
  bytes_read_ += n;
}

MemorySource::MemorySource(ByteView bytes, std::string name) : view_(bytes), name_(std::move(name)) {}
MemorySource::MemorySource(ByteBuffer bytes, std::string name)
    : owned_(std::move(bytes)), view_(owned_), name_(std::move(name)) {}

void MemorySource::read(uint64_t offset, size_t n, uint8_t* dst) {
  if (offset > view_.size() || n > view_.size() - offset)
    throw Error(
        "read of " + std::to_string(n) + " bytes runs past the end (" + std::to_string(view_.size()) + " bytes)", name_,
        offset);
  if (n) std::memcpy(dst, view_.data() + offset, n);
  bytes_read_ += n;
}

std::unique_ptr<Source> open_file(const std::string& path) { return std::make_unique<FileSource>(path); }

}  // namespace d2e::mcap
