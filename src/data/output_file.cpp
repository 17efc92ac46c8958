#include "data/output_file.hpp"

#include "data/errors.hpp"

#include <fmt/format.h>

#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fcntl.h>
#include <unistd.h>

namespace d2e::data {

namespace {

std::string reason(int err) { return std::strerror(err); }

std::atomic<uint64_t> g_counter{0};

}  // namespace

OutputFile::OutputFile(std::string path) : path_(std::move(path)) {
  for (int attempt = 0;; ++attempt) {
    tmp_ = fmt::format("{}.tmp-{}-{}", path_, ::getpid(), g_counter.fetch_add(1));
    fd_ = ::open(tmp_.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
    if (fd_ >= 0) break;
    if (errno != EEXIST || attempt > 1000) {
      int e = errno;
      throw Error(fmt::format("{}: cannot create ({})", tmp_, reason(e)));
    }
  }
}

OutputFile::~OutputFile() {
  if (fd_ >= 0) {
    ::close(fd_);
    ::unlink(tmp_.c_str());
  }
}

void OutputFile::reserve(uint64_t bytes) {
  if (fd_ < 0) throw Error(path_ + ": already committed");
  if (bytes > 0) {
    int e = ::posix_fallocate(fd_, 0, static_cast<off_t>(bytes));
    if (e != 0) throw Error(fmt::format("{}: cannot reserve {} bytes ({})", path_, bytes, reason(e)));
  }
  reserved_ = bytes;
  has_reserve_ = true;
}

void OutputFile::write(const void* data, size_t size) {
  if (fd_ < 0) throw Error(path_ + ": already committed");
  const char* p = static_cast<const char*>(data);
  while (size > 0) {
    ssize_t n = ::write(fd_, p, size);
    if (n < 0) {
      if (errno == EINTR) continue;
      int e = errno;
      throw Error(fmt::format("{}: write failed at byte {} ({})", path_, written_.load(), reason(e)));
    }
    if (n == 0) throw Error(fmt::format("{}: write failed at byte {} (no progress)", path_, written_.load()));
    p += n, size -= static_cast<size_t>(n), written_ += static_cast<uint64_t>(n);
  }
}

void OutputFile::write_at(uint64_t offset, const void* data, size_t size) {
  if (fd_ < 0) throw Error(path_ + ": already committed");
  const char* p = static_cast<const char*>(data);
  while (size > 0) {
    ssize_t n = ::pwrite(fd_, p, size, static_cast<off_t>(offset));
    if (n < 0) {
      if (errno == EINTR) continue;
      int e = errno;
      throw Error(fmt::format("{}: write failed at byte {} ({})", path_, offset, reason(e)));
    }
    if (n == 0) throw Error(fmt::format("{}: write failed at byte {} (no progress)", path_, offset));
    p += n, size -= static_cast<size_t>(n), offset += static_cast<uint64_t>(n);
    written_ += static_cast<uint64_t>(n);
  }
}

void OutputFile::commit() {
  if (fd_ < 0) throw Error(path_ + ": already committed");
  if (has_reserve_ && written_ != reserved_)
    throw Error(fmt::format("{}: wrote {} bytes, reserved {} (internal error)", tmp_, written_.load(), reserved_));
  if (::close(fd_) != 0) {
    int e = errno;
    fd_ = -1;
    ::unlink(tmp_.c_str());
    throw Error(fmt::format("{}: cannot close ({})", tmp_, reason(e)));
  }
  fd_ = -1;
  if (std::rename(tmp_.c_str(), path_.c_str()) != 0) {
    int e = errno;
    ::unlink(tmp_.c_str());
    throw Error(fmt::format("{}: cannot rename to {} ({})", tmp_, path_, reason(e)));
  }
}

void write_file_atomically(const std::string& path, std::string_view text) {
  OutputFile f(path);
  f.reserve(text.size());
  f.write(text);
  f.commit();
}

}  // namespace d2e::data
