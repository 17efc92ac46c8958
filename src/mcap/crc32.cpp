#include "mcap/crc32.hpp"

#include <zlib.h>

#include <algorithm>
#include <limits>

namespace mcap {

uint32_t crc32_update(uint32_t crc, const void* data, size_t size) {
  auto p = static_cast<const Bytef*>(data);
  uLong c = crc;
  while (size > 0) {
    auto n = static_cast<uInt>(std::min<size_t>(size, std::numeric_limits<uInt>::max()));
    c = ::crc32(c, p, n);
    p += n;
    size -= n;
  }
  return static_cast<uint32_t>(c);
}

}  // namespace mcap
