#include "data/npy.hpp"

#include "data/errors.hpp"

#include <fmt/format.h>
#include <sys/mman.h>
#include <sys/stat.h>

#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fcntl.h>
#include <unistd.h>

namespace d2e::data::npy {

std::string make_header(const std::string& descr, const std::vector<int64_t>& shape) {
  std::string sh = "(";
  for (size_t i = 0; i < shape.size(); ++i)
    sh += fmt::format("{}{}", shape[i], shape.size() == 1 ? "," : (i + 1 < shape.size() ? ", " : ""));
  sh += ")";
  std::string dict = fmt::format("{{'descr': '{}', 'fortran_order': False, 'shape': {}, }}", descr, sh);
  size_t total = 10 + dict.size() + 1;  // magic(6) + version(2) + len(2) + dict + '\n'
  size_t pad = (64 - total % 64) % 64;
  dict.append(pad, ' ');
  dict += '\n';
  std::string h = "\x93NUMPY";
  h += '\x01';
  h += '\x00';
  uint16_t len = static_cast<uint16_t>(dict.size());
  h += static_cast<char>(len & 0xFF);
  h += static_cast<char>(len >> 8);
  return h + dict;
}

static std::string sys_error(const std::string& what, const std::string& path) {
  return fmt::format("{}: {} ({})", path, what, std::strerror(errno));
}

Writer::Writer(const std::string& path, const std::string& descr, const std::vector<int64_t>& shape, size_t item_size)
    : path_(path) {
  std::string header = make_header(descr, shape);
  size_t n = item_size;
  for (auto s : shape) n *= static_cast<size_t>(s);
  map_size_ = header.size() + n;
  static std::atomic<uint64_t> counter{0};
  for (int attempt = 0;; ++attempt) {
    tmp_ = fmt::format("{}.tmp-{}-m{}", path, ::getpid(), counter.fetch_add(1));
    fd_ = ::open(tmp_.c_str(), O_RDWR | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
    if (fd_ >= 0 || errno != EEXIST || attempt > 1000) break;
  }
  if (fd_ < 0) throw Error(sys_error("cannot create", tmp_));
  if (int e = ::posix_fallocate(fd_, 0, static_cast<off_t>(map_size_)); e != 0) {
    ::close(fd_);
    fd_ = -1;
    ::unlink(tmp_.c_str());
    throw Error(fmt::format("{}: cannot reserve {} bytes ({})", path_, map_size_, std::strerror(e)));
  }
  map_ = ::mmap(nullptr, map_size_, PROT_READ | PROT_WRITE, MAP_SHARED, fd_, 0);
  if (map_ == MAP_FAILED) {
    map_ = nullptr;
    std::string msg = sys_error("cannot map", tmp_);
    ::close(fd_);
    fd_ = -1;
    ::unlink(tmp_.c_str());
    throw Error(msg);
  }
  std::memcpy(map_, header.data(), header.size());
  data_ = static_cast<char*>(map_) + header.size();
}

StreamWriter::StreamWriter(const std::string& path, const std::string& descr, const std::vector<int64_t>& shape,
                           size_t item_size)
    : file_(path) {
  std::string header = make_header(descr, shape);
  uint64_t n = item_size;
  for (auto s : shape) n *= static_cast<uint64_t>(s);
  file_.reserve(header.size() + n);
  file_.write(header);
  header_ = header.size();
}

void Writer::commit() {
  if (!map_) return;
  if (::msync(map_, map_size_, MS_SYNC) != 0) throw Error(sys_error("cannot flush", tmp_));
  ::munmap(map_, map_size_);
  map_ = nullptr;
  ::close(fd_);
  fd_ = -1;
  if (std::rename(tmp_.c_str(), path_.c_str()) != 0) {
    std::string msg = sys_error("cannot rename to " + path_, tmp_);
    ::unlink(tmp_.c_str());
    throw Error(msg);
  }
}

Writer::~Writer() {
  if (map_) ::munmap(map_, map_size_);
  if (fd_ >= 0) {
    ::close(fd_);
    ::unlink(tmp_.c_str());
  }
}

Array::Array(const std::string& path) : path_(path) {
  int fd = ::open(path.c_str(), O_RDONLY);
  if (fd < 0) throw Error(sys_error("cannot open", path));
  struct stat st {};
  if (::fstat(fd, &st) != 0) {
    ::close(fd);
    throw Error(sys_error("cannot stat", path));
  }
  map_size_ = static_cast<size_t>(st.st_size);
  if (map_size_ < 10) {
    ::close(fd);
    throw Error(path + ": too short for a .npy file");
  }
  map_ = ::mmap(nullptr, map_size_, PROT_READ, MAP_SHARED, fd, 0);
  ::close(fd);
  if (map_ == MAP_FAILED) {
    map_ = nullptr;
    throw Error(sys_error("cannot map", path));
  }
  const auto* p = static_cast<const unsigned char*>(map_);
  if (std::memcmp(p, "\x93NUMPY", 6) != 0) throw Error(path + ": not a .npy file (bad magic)");
  size_t hlen, hstart;
  if (p[6] == 1) {
    hlen = p[8] | (p[9] << 8);
    hstart = 10;
  } else if (p[6] == 2 || p[6] == 3) {
    if (map_size_ < 12) throw Error(path + ": truncated .npy header");
    hlen = p[8] | (p[9] << 8) | (p[10] << 16) | (static_cast<size_t>(p[11]) << 24);
    hstart = 12;
  } else {
    throw Error(fmt::format("{}: unsupported .npy version {}", path, p[6]));
  }
  if (hstart + hlen > map_size_) throw Error(path + ": truncated .npy header");
  std::string h(reinterpret_cast<const char*>(p + hstart), hlen);
  auto value_of = [&](const std::string& key) -> std::string {
    auto k = h.find("'" + key + "'");
    if (k == std::string::npos) throw Error(fmt::format("{}: .npy header lacks '{}'", path, key));
    auto c = h.find(':', k);
    return h.substr(c + 1);
  };
  std::string d = value_of("descr");
  auto q1 = d.find('\''), q2 = d.find('\'', q1 + 1);
  if (q1 == std::string::npos || q2 == std::string::npos) throw Error(path + ": bad descr in .npy header");
  descr_ = d.substr(q1 + 1, q2 - q1 - 1);
  std::string fo = value_of("fortran_order");
  if (fo.find("True") < fo.find(',')) throw Error(path + ": Fortran-order arrays are not supported");
  std::string s = value_of("shape");
  auto o = s.find('('), c = s.find(')');
  if (o == std::string::npos || c == std::string::npos) throw Error(path + ": bad shape in .npy header");
  std::string inner = s.substr(o + 1, c - o - 1);
  size_t count = 1;
  for (size_t i = 0; i < inner.size();) {
    while (i < inner.size() && (inner[i] == ' ' || inner[i] == ',')) ++i;
    if (i >= inner.size()) break;
    size_t j = i;
    while (j < inner.size() && inner[j] >= '0' && inner[j] <= '9') ++j;
    if (j == i) throw Error(path + ": bad shape in .npy header");
    shape_.push_back(std::stoll(inner.substr(i, j - i)));
    count *= static_cast<size_t>(shape_.back());
    i = j;
  }
  data_ = p + hstart + hlen;
  data_size_ = map_size_ - hstart - hlen;
  count_ = count;
}

void Array::check(const char* descr, size_t item) const {
  if (descr_ != descr) throw Error(fmt::format("{}: dtype is {}, expected {}", path_, descr_, descr));
  if (count_ * item > data_size_)
    throw Error(fmt::format("{}: file holds {} data bytes, shape needs {}", path_, data_size_, count_ * item));
}

Array::~Array() {
  if (map_) ::munmap(map_, map_size_);
}

Array::Array(Array&& o) noexcept { *this = std::move(o); }

Array& Array::operator=(Array&& o) noexcept {
  if (this != &o) {
    if (map_) ::munmap(map_, map_size_);
    path_ = std::move(o.path_);
    descr_ = std::move(o.descr_);
    shape_ = std::move(o.shape_);
    map_ = o.map_;
    map_size_ = o.map_size_;
    data_ = o.data_;
    data_size_ = o.data_size_;
    count_ = o.count_;
    o.map_ = nullptr;
    o.data_ = nullptr;
  }
  return *this;
}

}  // namespace d2e::data::npy
