#include "idm/safetensors.hpp"

#include <fmt/format.h>

#include <cerrno>
#include <cstring>
#include <fcntl.h>
#include <fstream>
#include <stdexcept>
#include <unistd.h>

namespace d2e::idm {

namespace fs = std::filesystem;
using nlohmann::json;

size_t dtype_size(const std::string& d) {
  if (d == "F64" || d == "I64" || d == "U64") return 8;
  if (d == "F32" || d == "I32" || d == "U32") return 4;
  if (d == "F16" || d == "BF16" || d == "I16" || d == "U16") return 2;
  if (d == "I8" || d == "U8" || d == "BOOL") return 1;
  return 0;
}

namespace {
void fsync_path(const fs::path& p, bool dir) {
  int fd = ::open(p.c_str(), dir ? O_RDONLY | O_DIRECTORY : O_RDONLY);
  if (fd < 0) return;
  int rc = ::fsync(fd);
  int err = errno;
  ::close(fd);
  if (rc != 0 && !dir) throw std::runtime_error(fmt::format("{}: fsync failed: {}", p.string(), std::strerror(err)));
}
}  // namespace

void replace_file_atomically(const fs::path& path, const std::function<void(const fs::path& tmp)>& write) {
  fs::path tmp = path;
  tmp += ".tmp";
  try {
    write(tmp);
    fsync_path(tmp, false);
    std::error_code ec;
    fs::rename(tmp, path, ec);
    if (ec) throw std::runtime_error(fmt::format("rename {} -> {}: {}", tmp.string(), path.string(), ec.message()));
    fsync_path(path.parent_path().empty() ? fs::path(".") : path.parent_path(), true);
  } catch (const std::exception& e) {
    std::error_code ec;
    fs::remove(tmp, ec);
    throw std::runtime_error(
        fmt::format("writing {} failed ({}); the previous file is unchanged", path.string(), e.what()));
  }
}

void write_text_atomically(const fs::path& path, const std::string& text) {
  replace_file_atomically(path, [&](const fs::path& tmp) {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out.write(text.data(), static_cast<std::streamsize>(text.size()));
    out.flush();
    if (!out) throw std::runtime_error(fmt::format("{}: write failed: {}", tmp.string(), std::strerror(errno)));
  });
}

void write_safetensors(const fs::path& path, const std::vector<SafeTensorView>& tensors,
                       const std::map<std::string, std::string>& metadata) {
  std::vector<const SafeTensorView*> order;
  for (const auto& t : tensors) order.push_back(&t);
  std::sort(order.begin(), order.end(), [](auto* a, auto* b) { return a->name < b->name; });
  json h = json::object();
  size_t off = 0;
  for (const auto* t : order) {
    int64_t n = 1;
    for (auto s : t->shape) n *= s;
    if (dtype_size(t->dtype) == 0 || size_t(n) * dtype_size(t->dtype) != t->bytes)
      throw std::invalid_argument(
          fmt::format("safetensors: tensor {} has {} bytes, not {} x {}", t->name, t->bytes, n, t->dtype));
    h[t->name] = {{"dtype", t->dtype}, {"shape", t->shape}, {"data_offsets", {off, off + t->bytes}}};
    off += t->bytes;
  }
  if (!metadata.empty()) h["__metadata__"] = metadata;
  std::string hs = h.dump();
  while (hs.size() % 8) hs.push_back(' ');
  replace_file_atomically(path, [&](const fs::path& tmp) {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    uint64_t n = hs.size();
    unsigned char len[8];
    for (int i = 0; i < 8; ++i) len[i] = static_cast<unsigned char>(n >> (8 * i));
    out.write(reinterpret_cast<const char*>(len), 8);
    out.write(hs.data(), static_cast<std::streamsize>(hs.size()));
    for (const auto* t : order) out.write(static_cast<const char*>(t->data), static_cast<std::streamsize>(t->bytes));
    out.flush();
    if (!out) throw std::runtime_error(fmt::format("{}: write failed: {}", tmp.string(), std::strerror(errno)));
  });
}

SafetensorsFile SafetensorsFile::read(const fs::path& path) {
  auto fail = [&](const std::string& what) {
    return std::runtime_error(fmt::format("{}: not a valid safetensors file: {}", path.string(), what));
  };
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(fmt::format("{}: cannot open: {}", path.string(), std::strerror(errno)));
  const uint64_t size = fs::file_size(path);
  unsigned char len[8];
  if (size < 8 || !in.read(reinterpret_cast<char*>(len), 8)) throw fail("shorter than the 8-byte header length");
  uint64_t n = 0;
  for (int i = 0; i < 8; ++i) n |= uint64_t(len[i]) << (8 * i);
  if (n > size - 8 || n > (100u << 20))
    throw fail(fmt::format("header length {} exceeds the file ({} bytes)", n, size));
  std::string hs(n, '\0');
  in.read(hs.data(), static_cast<std::streamsize>(n));
  json h;
  try {
    h = json::parse(hs);
  } catch (const json::exception& e) {
    throw fail(fmt::format("header JSON at offset 8: {}", e.what()));
  }
  if (!h.is_object()) throw fail("header is not a JSON object");
  SafetensorsFile f;
  f.data.resize(size - 8 - n);
  in.read(reinterpret_cast<char*>(f.data.data()), static_cast<std::streamsize>(f.data.size()));
  if (!in) throw fail("truncated data");
  for (auto it = h.begin(); it != h.end(); ++it) {
    if (it.key() == "__metadata__") {
      for (auto m = it->begin(); m != it->end(); ++m) {
        if (!m->is_string()) throw fail(fmt::format("metadata value {} is not a string", m.key()));
        f.metadata[m.key()] = m->get<std::string>();
      }
      continue;
    }
    try {
      SafeTensorEntry e;
      e.dtype = it->at("dtype").get<std::string>();
      e.shape = it->at("shape").get<std::vector<int64_t>>();
      auto o = it->at("data_offsets").get<std::vector<uint64_t>>();
      if (o.size() != 2 || o[0] > o[1] || o[1] > f.data.size())
        throw fail(fmt::format("tensor {}: data_offsets outside the data ({} bytes)", it.key(), f.data.size()));
      e.begin = o[0];
      e.end = o[1];
      uint64_t cnt = 1;
      for (auto s : e.shape) {
        if (s < 0) throw fail(fmt::format("tensor {}: negative dimension", it.key()));
        cnt *= uint64_t(s);
      }
      if (dtype_size(e.dtype) == 0 || cnt * dtype_size(e.dtype) != e.end - e.begin)
        throw fail(fmt::format("tensor {}: {} bytes do not hold shape x {}", it.key(), e.end - e.begin, e.dtype));
      f.tensors[it.key()] = std::move(e);
    } catch (const json::exception& ex) {
      throw fail(fmt::format("tensor {}: {}", it.key(), ex.what()));
    }
  }
  return f;
}

}  // namespace d2e::idm
