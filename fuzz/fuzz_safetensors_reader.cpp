// libFuzzer target: the safetensors reader (d2e::idm::SafetensorsFile::read, which loads IDM weights for
// owl idm and the VAPT policy's --init) on arbitrary bytes, given as a file (a memfd). src/idm/safetensors.cpp
// needs no libtorch, so it is compiled into this target (the fuzz build has no d2e_idm). Properties checked:
// no crash or sanitizer report; an input either reads or throws std::runtime_error; what reads agrees with
// the input: every tensor's byte range is inside the data and holds exactly product(shape) x dtype size
// bytes (no overflow).
#include "idm/safetensors.hpp"

#include <sys/mman.h>

#include <cstdint>
#include <cstdlib>
#include <stdexcept>
#include <string>
#include <unistd.h>

using namespace d2e;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const int fd = memfd_create("fuzz_safetensors", 0);
  if (fd < 0) return 0;
  if (ftruncate(fd, 0) != 0 || pwrite(fd, data, size, 0) != static_cast<ssize_t>(size)) return 0;
  const std::string path = "/proc/self/fd/" + std::to_string(fd);
  for (bool with_data : {true, false}) {  // the whole file, and the header-only read
    try {
      auto f = idm::SafetensorsFile::read(path, with_data);
      if (f.data.size() > size) std::abort();
      for (const auto& [name, t] : f.tensors) {
        uint64_t count = 1, bytes = 0;
        for (int64_t d : t.shape)
          if (d < 0 || __builtin_mul_overflow(count, static_cast<uint64_t>(d), &count)) std::abort();
        const size_t item = idm::dtype_size(t.dtype);
        if (item == 0 || __builtin_mul_overflow(count, item, &bytes)) std::abort();
        if (t.begin > t.end || t.end - t.begin != bytes || t.end > size) std::abort();
        if (with_data && t.end > f.data.size()) std::abort();
      }
    } catch (const std::runtime_error&) {
    }
  }
  return 0;
}
