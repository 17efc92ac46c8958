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
#include <initializer_list>
#include <string_view>
#include <unistd.h>
#include <utility>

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

namespace {

// A cursor over the header dict; every error names the file and the byte offset in it.
class HeaderParser {
 public:
  HeaderParser(std::string_view text, size_t file_offset, const std::string& path)
      : t_(text), base_(file_offset), path_(path) {}

  [[noreturn]] void fail(const std::string& what) const {
    throw Error(fmt::format("{}: .npy header: at byte {}: {}", path_, base_ + i_, what));
  }
  void ws() {
    while (i_ < t_.size() && (t_[i_] == ' ' || t_[i_] == '\t' || t_[i_] == '\n' || t_[i_] == '\r')) ++i_;
  }
  bool at_end() const { return i_ >= t_.size(); }
  char peek() const { return i_ < t_.size() ? t_[i_] : '\0'; }
  std::string shown() const {
    if (at_end()) return "the end of the header";
    unsigned char c = static_cast<unsigned char>(t_[i_]);
    return c >= 0x20 && c < 0x7f ? fmt::format("'{}'", static_cast<char>(c)) : fmt::format("byte 0x{:02x}", c);
  }
  void expect(char c, const char* what) {
    ws();
    if (peek() != c) fail(fmt::format("expected {}, found {}", what, shown()));
    ++i_;
  }
  // A Python string literal without escapes: 'text' or "text".
  std::string string_literal(const char* what) {
    ws();
    const char q = peek();
    if (q != '\'' && q != '"') fail(fmt::format("expected {} (a quoted string), found {}", what, shown()));
    const size_t start = ++i_;
    while (i_ < t_.size() && t_[i_] != q) {
      if (t_[i_] == '\\' || t_[i_] == '\n') fail(fmt::format("unsupported character in {}", what));
      ++i_;
    }
    if (at_end()) fail(fmt::format("unterminated string in {}", what));
    return std::string(t_.substr(start, i_++ - start));
  }
  bool boolean(const char* what) {
    ws();
    using Word = std::pair<std::string_view, bool>;
    for (auto [word, value] : std::initializer_list<Word>{{"True", true}, {"False", false}})
      if (t_.substr(i_, word.size()) == word) {
        i_ += word.size();
        return value;
      }
    fail(fmt::format("expected True or False for {}, found {}", what, shown()));
  }
  // A tuple of non-negative integers: (), (3,), (2, 3) (a Python 2 "3L" is accepted).
  std::vector<int64_t> shape() {
    std::vector<int64_t> dims;
    expect('(', "'(' starting the shape tuple");
    for (;;) {
      ws();
      if (peek() == ')') break;
      if (peek() < '0' || peek() > '9')
        fail(fmt::format("shape: expected a non-negative integer or ')', found {}", shown()));
      uint64_t v = 0;
      while (peek() >= '0' && peek() <= '9') {
        v = v * 10 + static_cast<uint64_t>(peek() - '0');
        if (v > static_cast<uint64_t>(INT64_MAX)) fail("shape: a dimension is larger than 2^63 - 1");
        ++i_;
      }
      if (peek() == 'L') ++i_;
      if (dims.size() == 32) fail("shape: more than 32 dimensions");
      dims.push_back(static_cast<int64_t>(v));
      ws();
      if (peek() == ',') {
        ++i_;
        continue;
      }
      if (peek() != ')') fail(fmt::format("shape: expected ',' or ')', found {}", shown()));
    }
    ++i_;
    return dims;
  }

 private:
  std::string_view t_;
  size_t base_, i_ = 0;
  const std::string& path_;
};

// The item size of a plain numeric dtype string ('<f4', '|u1', '>i8', ...), 0 if it is not one.
size_t dtype_item_size(const std::string& d) {
  if (d.size() < 3 || d.size() > 4 || std::strchr("<>|=", d[0]) == nullptr || d[0] == '\0') return 0;
  size_t n = 0;
  for (size_t i = 2; i < d.size(); ++i) {
    if (d[i] < '0' || d[i] > '9') return 0;
    n = n * 10 + static_cast<size_t>(d[i] - '0');
  }
  switch (d[1]) {
    case 'b': return n == 1 ? n : 0;
    case 'i':
    case 'u': return n == 1 || n == 2 || n == 4 || n == 8 ? n : 0;
    case 'f': return n == 2 || n == 4 || n == 8 || n == 16 ? n : 0;
    case 'c': return n == 8 || n == 16 || n == 32 ? n : 0;
  }
  return 0;
}

std::string shape_text(const std::vector<int64_t>& shape) {
  std::string s = "(";
  for (size_t i = 0; i < shape.size(); ++i) s += fmt::format("{}{}", i ? ", " : "", shape[i]);
  return s + (shape.size() == 1 ? ",)" : ")");
}

}  // namespace

Header parse_header(std::span<const unsigned char> bytes, const std::string& path) {
  const unsigned char* p = bytes.data();
  const size_t size = bytes.size();
  if (size < 10) throw Error(fmt::format("{}: {} bytes: too short for a .npy file (at least 10)", path, size));
  if (std::memcmp(p, "\x93NUMPY", 6) != 0) throw Error(path + ": not a .npy file (bad magic)");
  Header h;
  size_t hlen = 0, hstart = 0;
  if (p[7] != 0 || p[6] < 1 || p[6] > 3)
    throw Error(fmt::format("{}: unsupported .npy version {}.{} (1.0, 2.0 and 3.0 are read)", path, p[6], p[7]));
  h.version = p[6];
  if (p[6] == 1) {
    hlen = p[8] | (p[9] << 8);
    hstart = 10;
  } else {
    if (size < 12)
      throw Error(fmt::format("{}: {} bytes: truncated .npy header (version {} needs 12)", path, size, p[6]));
    hlen = p[8] | (p[9] << 8) | (p[10] << 16) | (static_cast<size_t>(p[11]) << 24);
    hstart = 12;
  }
  if (hlen > size - hstart)
    throw Error(fmt::format("{}: truncated .npy header: it claims {} bytes, the file has {} after byte {}", path, hlen,
                            size - hstart, hstart));
  HeaderParser hp(std::string_view(reinterpret_cast<const char*>(p + hstart), hlen), hstart, path);
  bool have_descr = false, have_order = false, have_shape = false, fortran = false;
  hp.expect('{', "'{' starting the header dict");
  for (;;) {
    hp.ws();
    if (hp.peek() == '}') break;
    const std::string key = hp.string_literal("a key");
    hp.expect(':', "':' after the key");
    bool* seen = nullptr;
    if (key == "descr") {
      seen = &have_descr;
      hp.ws();
      if (hp.peek() == '[') hp.fail("descr: structured dtypes are not supported (a plain one such as '<f4' is)");
      h.descr = hp.string_literal("descr");
      h.item_size = dtype_item_size(h.descr);
      if (!h.item_size)
        hp.fail(fmt::format("descr: unsupported dtype '{}' (expected a plain numeric one such as '<f4' or '|u1')",
                            h.descr.substr(0, 40)));
    } else if (key == "fortran_order") {
      seen = &have_order;
      fortran = hp.boolean("fortran_order");
    } else if (key == "shape") {
      seen = &have_shape;
      h.shape = hp.shape();
    } else {
      hp.fail(fmt::format("unexpected key '{}' (a .npy header has descr, fortran_order and shape)", key.substr(0, 40)));
    }
    if (*seen) hp.fail(fmt::format("key '{}' given twice", key));
    *seen = true;
    hp.ws();
    if (hp.peek() == ',') {
      hp.expect(',', "','");
      continue;
    }
    if (hp.peek() != '}') hp.fail(fmt::format("expected ',' or '}}' in the header dict, found {}", hp.shown()));
  }
  hp.expect('}', "'}'");
  hp.ws();
  if (!hp.at_end()) hp.fail(fmt::format("expected only padding after the header dict, found {}", hp.shown()));
  using Key = std::pair<bool, const char*>;
  for (auto [have, key] :
       std::initializer_list<Key>{{have_descr, "descr"}, {have_order, "fortran_order"}, {have_shape, "shape"}})
    if (!have) throw Error(fmt::format("{}: .npy header lacks '{}'", path, key));
  if (fortran) throw Error(path + ": Fortran-order arrays are not supported (C order is)");
  uint64_t count = 1, bytes_needed = 0;
  for (int64_t d : h.shape)
    if (__builtin_mul_overflow(count, static_cast<uint64_t>(d), &count))
      throw Error(fmt::format("{}: shape {} has more than 2^64 elements", path, shape_text(h.shape)));
  if (__builtin_mul_overflow(count, static_cast<uint64_t>(h.item_size), &bytes_needed))
    throw Error(fmt::format("{}: shape {} of {} needs more than 2^64 bytes", path, shape_text(h.shape), h.descr));
  h.count = static_cast<size_t>(count);
  h.data_offset = hstart + hlen;
  h.data_size = size - h.data_offset;
  if (bytes_needed != h.data_size)
    throw Error(fmt::format("{}: the file holds {} data bytes, but shape {} of {} needs {}{}", path, h.data_size,
                            shape_text(h.shape), h.descr, bytes_needed,
                            bytes_needed > h.data_size ? " (truncated, or a wrong header)" : ""));
  return h;
}

Array::Array(const std::string& path) : path_(path) {
  int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) throw Error(sys_error("cannot open", path));
  struct stat st {};
  if (::fstat(fd, &st) != 0) {
    std::string msg = sys_error("cannot stat", path);
    ::close(fd);
    throw Error(msg);
  }
  if (!S_ISREG(st.st_mode)) {
    ::close(fd);
    throw Error(path + ": not a regular file");
  }
  map_size_ = static_cast<size_t>(st.st_size);
  if (map_size_ < 10) {
    ::close(fd);
    throw Error(fmt::format("{}: {} bytes: too short for a .npy file (at least 10)", path, map_size_));
  }
  map_ = ::mmap(nullptr, map_size_, PROT_READ, MAP_SHARED, fd, 0);
  ::close(fd);
  if (map_ == MAP_FAILED) {
    map_ = nullptr;
    throw Error(sys_error("cannot map", path));
  }
  const auto* p = static_cast<const unsigned char*>(map_);
  Header h;
  try {
    h = parse_header({p, map_size_}, path);
  } catch (...) {
    ::munmap(map_, map_size_);
    map_ = nullptr;
    throw;
  }
  descr_ = std::move(h.descr);
  shape_ = std::move(h.shape);
  item_size_ = h.item_size;
  data_ = p + h.data_offset;
  data_size_ = h.data_size;
  count_ = h.count;
}

void Array::check(const char* descr, size_t item) const {
  if (descr_ != descr) throw Error(fmt::format("{}: dtype is {}, expected {}", path_, descr_, descr));
  if (item != item_size_ || count_ * item != data_size_)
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
    item_size_ = o.item_size_;
    o.map_ = nullptr;
    o.data_ = nullptr;
  }
  return *this;
}

}  // namespace d2e::data::npy
