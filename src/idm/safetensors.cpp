#include "idm/safetensors.hpp"

#include "mcap/crc32.hpp"
#include "util/json_integer.hpp"

#include <fmt/format.h>

#include <cerrno>
#include <cstring>
#include <fcntl.h>
#include <fstream>
#include <stdexcept>
#include <unistd.h>
#include <vector>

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

namespace {

const char* kChecksumsFile = "checksums.json";
const char* kChecksumsFormat = "d2e-idm-checksums/1";

fs::path checksums_path(const fs::path& file) {
  return (file.parent_path().empty() ? fs::path(".") : file.parent_path()) / kChecksumsFile;
}

// The recorded checksums; throws when the file exists but is not a checksums file.
json read_checksums(const fs::path& sums) {
  std::ifstream in(sums);
  if (!in) return json::object();
  json j = json::parse(in, nullptr, false);
  if (j.is_discarded() || !j.is_object() || j.value("format", std::string()) != kChecksumsFormat ||
      !j.contains("files") || !j["files"].is_object())
    throw std::runtime_error(
        fmt::format("{}: not a {} file (corrupt?); the run's weights cannot be verified (remove it to skip the check)",
                    sums.string(), kChecksumsFormat));
  return j;
}

json checksum_entry(const FileChecksum& c) { return {{"size", c.size}, {"crc32", fmt::format("{:08x}", c.crc32)}}; }

void write_checksums(const fs::path& sums, json j) {
  j["format"] = kChecksumsFormat;
  j["note"] = "size and CRC-32 (zlib.crc32, hex) of each file when d2e wrote it; a file must match one entry";
  write_text_atomically(sums, j.dump(2) + "\n");
}

}  // namespace

FileChecksum file_checksum(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(fmt::format("{}: cannot open: {}", path.string(), std::strerror(errno)));
  FileChecksum c;
  std::vector<char> buf(1 << 20);
  while (in) {
    in.read(buf.data(), static_cast<std::streamsize>(buf.size()));
    const auto n = static_cast<size_t>(in.gcount());
    c.crc32 = mcap::crc32_update(c.crc32, buf.data(), n);
    c.size += n;
  }
  if (in.bad()) throw std::runtime_error(fmt::format("{}: read failed: {}", path.string(), std::strerror(errno)));
  return c;
}

bool verify_checksum(const fs::path& path) {
  const fs::path sums = checksums_path(path);
  std::error_code ec;
  if (!fs::exists(sums, ec)) return false;
  const json j = read_checksums(sums);
  const std::string name = path.filename().string();
  const json& files = j.at("files");
  if (!files.contains(name)) return false;
  const json& entries = files.at(name);
  const FileChecksum c = file_checksum(path);
  std::vector<std::string> recorded;
  if (entries.is_array())
    for (const auto& e : entries) {
      if (!e.is_object()) continue;
      const uint64_t size = e.value("size", uint64_t(0));
      const std::string crc = e.value("crc32", std::string());
      if (size == c.size && crc == fmt::format("{:08x}", c.crc32)) return true;
      recorded.push_back(fmt::format("{} bytes crc32 {}", size, crc));
    }
  throw std::runtime_error(
      fmt::format("{}: corrupt: {} bytes with crc32 {:08x}, but {} records {} (the file changed after d2e wrote it; "
                  "use an intact copy, or the run's other weights file)",
                  path.string(), c.size, c.crc32, sums.string(),
                  recorded.empty() ? std::string("no valid entry") : fmt::format("{}", fmt::join(recorded, " or "))));
}

void replace_file_atomically(const fs::path& path, const std::function<void(const fs::path& tmp)>& write,
                             bool record_checksum) {
  fs::path tmp = path;
  tmp += ".tmp";
  const fs::path sums = checksums_path(path);
  const std::string name = path.filename().string();
  json sums_json;
  bool renamed = false;
  try {
    write(tmp);
    fsync_path(tmp, false);
    if (record_checksum) {
      // before the rename: the current file's entry (if it verifies) and the new one
      try {
        sums_json = read_checksums(sums);
      } catch (const std::runtime_error&) {
        sums_json = json::object();  // an unreadable record is replaced
      }
      if (!sums_json.contains("files") || !sums_json["files"].is_object()) sums_json["files"] = json::object();
      // the current file matches one of the recorded entries (normally one; more after a crash between the
      // two writes of the record): keep the last few, so that it still verifies until the rename
      json keep = json::array();
      std::error_code ec;
      if (fs::exists(path, ec) && sums_json["files"].contains(name) && sums_json["files"][name].is_array()) {
        const json& old = sums_json["files"][name];
        for (size_t i = old.size() > 3 ? old.size() - 3 : 0; i < old.size(); ++i) keep.push_back(old[i]);
      }
      keep.push_back(checksum_entry(file_checksum(tmp)));
      sums_json["files"][name] = keep;
      write_checksums(sums, sums_json);
    }
    std::error_code ec;
    fs::rename(tmp, path, ec);
    if (ec) throw std::runtime_error(fmt::format("rename {} -> {}: {}", tmp.string(), path.string(), ec.message()));
    renamed = true;
    fsync_path(path.parent_path().empty() ? fs::path(".") : path.parent_path(), true);
  } catch (const std::exception& e) {
    if (!renamed) {
      std::error_code ec;
      fs::remove(tmp, ec);
      throw std::runtime_error(
          fmt::format("writing {} failed ({}); the previous file is unchanged", path.string(), e.what()));
    }
  }
  if (record_checksum) {
    // after the rename: only the new file's entry (on failure the two-entry record stays, which verifies too)
    json& entries = sums_json["files"][name];
    if (entries.size() > 1) {
      entries = json::array({entries.back()});
      try {
        write_checksums(sums, sums_json);
      } catch (const std::exception&) {
      }
    }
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
                       const std::map<std::string, std::string>& metadata, bool record_checksum) {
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
  replace_file_atomically(
      path,
      [&](const fs::path& tmp) {
        std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
        uint64_t n = hs.size();
        unsigned char len[8];
        for (int i = 0; i < 8; ++i) len[i] = static_cast<unsigned char>(n >> (8 * i));
        out.write(reinterpret_cast<const char*>(len), 8);
        out.write(hs.data(), static_cast<std::streamsize>(hs.size()));
        for (const auto* t : order)
          out.write(static_cast<const char*>(t->data), static_cast<std::streamsize>(t->bytes));
        out.flush();
        if (!out) throw std::runtime_error(fmt::format("{}: write failed: {}", tmp.string(), std::strerror(errno)));
      },
      record_checksum);
}

SafetensorsFile SafetensorsFile::read(const fs::path& path, bool with_data) {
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
  if (!in) throw fail("truncated header");
  if (!h.is_object()) throw fail("header is not a JSON object");
  SafetensorsFile f;
  const uint64_t data_size = size - 8 - n;
  if (with_data) {
    f.data.resize(data_size);
    in.read(reinterpret_cast<char*>(f.data.data()), static_cast<std::streamsize>(f.data.size()));
    if (!in) throw fail("truncated data");
  }
  for (auto it = h.begin(); it != h.end(); ++it) {
    if (it.key() == "__metadata__") {
      if (!it->is_object()) throw fail(fmt::format("__metadata__ is {}, not an object of strings", it->type_name()));
      for (auto m = it->begin(); m != it->end(); ++m) {
        if (!m->is_string()) throw fail(fmt::format("metadata value {} is not a string", m.key()));
        f.metadata[m.key()] = m->get<std::string>();
      }
      continue;
    }
    try {
      if (!it->is_object())
        throw fail(fmt::format("tensor {}: its entry is {}, not an object", it.key(), it->type_name()));
      SafeTensorEntry e;
      e.dtype = it->at("dtype").get<std::string>();
      // every dimension and offset a JSON integer that fits (an over-long literal is stored as a double)
      const json& shape = it->at("shape");
      if (!shape.is_array())
        throw fail(fmt::format("tensor {}: shape is {}, not an array", it.key(), shape.type_name()));
      for (const json& s : shape) {
        if (s.is_number_integer() && !s.is_number_unsigned() && s.get<int64_t>() < 0)
          throw fail(fmt::format("tensor {}: negative dimension", it.key()));
        auto d = json_integer<int64_t>(s);
        if (!d)
          throw fail(fmt::format("tensor {}: dimension {} is not an integer from 0 to 2^63-1", it.key(),
                                 s.dump().substr(0, 80)));
        e.shape.push_back(*d);
      }
      const json& offsets = it->at("data_offsets");
      std::vector<uint64_t> o;
      if (offsets.is_array())
        for (const json& x : offsets)
          if (auto u = json_integer<uint64_t>(x)) o.push_back(*u);
      if (!offsets.is_array() || o.size() != offsets.size())
        throw fail(
            fmt::format("tensor {}: data_offsets {} are not two byte offsets", it.key(), offsets.dump().substr(0, 80)));
      if (o.size() != 2 || o[0] > o[1] || o[1] > data_size)
        throw fail(fmt::format("tensor {}: data_offsets outside the data ({} bytes)", it.key(), data_size));
      e.begin = o[0];
      e.end = o[1];
      uint64_t cnt = 1, bytes = 0;
      for (auto s : e.shape) {
        if (s < 0) throw fail(fmt::format("tensor {}: negative dimension", it.key()));
        // (overflow-checked: a shape whose element count wraps around 2^64 must not pass as small)
        if (__builtin_mul_overflow(cnt, uint64_t(s), &cnt))
          throw fail(fmt::format("tensor {}: shape [{}] is larger than the file", it.key(), fmt::join(e.shape, ",")));
      }
      if (dtype_size(e.dtype) == 0 || __builtin_mul_overflow(cnt, uint64_t(dtype_size(e.dtype)), &bytes) ||
          bytes != e.end - e.begin)
        throw fail(fmt::format("tensor {}: {} bytes do not hold shape x {}", it.key(), e.end - e.begin, e.dtype));
      f.tensors[it.key()] = std::move(e);
    } catch (const json::exception& ex) {
      throw fail(fmt::format("tensor {}: {}", it.key(), ex.what()));
    }
  }
  return f;
}

}  // namespace d2e::idm
