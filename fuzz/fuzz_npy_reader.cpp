// libFuzzer target: the .npy reader (d2e::data::npy, which owl sim train reads the sim demos with and
// FslDataset its tokens with) on arbitrary bytes: parse_header on the bytes themselves, and npy::Array on
// them as a file (a memfd). Properties checked: no crash or sanitizer report; an input either parses or
// throws data::Error; what parses agrees with the input: the data is exactly count x item size bytes at
// the end of the input, count is the product of the shape (no overflow), and Array says the same.
#include "data/errors.hpp"
#include "data/npy.hpp"

#include <sys/mman.h>

#include <cstdint>
#include <cstdlib>
#include <string>
#include <unistd.h>

using namespace d2e::data;

namespace {

void check(const npy::Header& h, size_t size) {
  uint64_t count = 1;
  for (int64_t d : h.shape)
    if (d < 0 || __builtin_mul_overflow(count, static_cast<uint64_t>(d), &count)) std::abort();
  uint64_t bytes = 0;
  if (count != h.count || __builtin_mul_overflow(count, h.item_size, &bytes)) std::abort();
  if (h.item_size < 1 || h.item_size > 32 || h.shape.size() > 32) std::abort();
  if (h.data_offset > size || h.data_size != size - h.data_offset || bytes != h.data_size) std::abort();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  bool parsed = false;
  npy::Header h;
  try {
    h = npy::parse_header({data, size}, "fuzz.npy");
    check(h, size);
    parsed = true;
  } catch (const Error&) {
  }
  // The same bytes as a file: Array must agree with parse_header.
  static const int fd = memfd_create("fuzz_npy", 0);
  if (fd < 0) return 0;
  if (ftruncate(fd, 0) != 0 || pwrite(fd, data, size, 0) != static_cast<ssize_t>(size)) return 0;
  try {
    npy::Array a("/proc/self/fd/" + std::to_string(fd));
    if (!parsed || a.shape() != h.shape || a.descr() != h.descr || a.count() != h.count ||
        a.data_size() != h.data_size || a.item_size() != h.item_size)
      std::abort();
    // Touch every data byte (inside the mapping) and the typed views.
    const auto* p = static_cast<const unsigned char*>(a.data());
    unsigned sum = 0;
    for (size_t i = 0; i < a.data_size(); ++i) sum += p[i];
    if (a.descr() == "|u1" && a.as<uint8_t>("|u1").size() != a.count()) std::abort();
    if (a.descr() == "<f4" && a.as<float>("<f4").size() != a.count()) std::abort();
    if (a.descr() == "<i4" && a.as<int32_t>("<i4").size() != a.count()) std::abort();
    try {
      (void)a.as<double>("<f8");
      if (a.descr() != "<f8") std::abort();
    } catch (const Error&) {
    }
    (void)sum;
  } catch (const Error&) {
    if (parsed) std::abort();
  }
  return 0;
}
