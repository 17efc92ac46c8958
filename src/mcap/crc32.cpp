#include "mcap/crc32.hpp"

// libdeflate's CRC-32 uses carry-less multiplication (PCLMULQDQ) where the CPU
// has it: about 7x zlib's speed here, and CRCs are on the write and read paths.
#include <libdeflate.h>

namespace d2e::mcap {

uint32_t crc32_update(uint32_t crc, const void* data, size_t size) { return libdeflate_crc32(crc, data, size); }

}  // namespace d2e::mcap
