#include "util/allocator.hpp"

#include <sys/mman.h>

#include <algorithm>
#include <climits>
#include <cstdint>
#include <cstdlib>
#include <initializer_list>
#include <malloc.h>
#include <unistd.h>
#include <vector>

namespace d2e {

namespace {

constexpr std::size_t kHugePage = std::size_t(2) << 20;

// MADV_HUGEPAGE on the whole 2 MiB pages inside [p, p + n). Advice only: it changes no contents,
// and a kernel with THP off ignores it.
void advise_huge(void* p, std::size_t n) {
  const auto a = reinterpret_cast<std::uintptr_t>(p);
  const std::uintptr_t lo = (a + kHugePage - 1) & ~(kHugePage - 1), hi = (a + n) & ~(kHugePage - 1);
  if (hi > lo) ::madvise(reinterpret_cast<void*>(lo), hi - lo, MADV_HUGEPAGE);
}

}  // namespace

void use_batch_allocator(uint64_t expected_heap_bytes) {
  // A user who tunes malloc by environment keeps their settings.
  for (const char* v :
       {"MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_", "MALLOC_TOP_PAD_", "MALLOC_ARENA_MAX", "GLIBC_TUNABLES"})
    if (std::getenv(v)) return;
  // The heap's next `reserve` bytes are advised for huge pages once: the many medium blocks of a batch
  // run (an episode's events, a few hundred KiB each) are then carved from 2 MiB pages. Virtual memory
  // only: pages count (and cost) when first touched. It is taken in blocks below the mmap threshold
  // (so from the heap), advised, and freed at once; the trim threshold above it keeps it in the heap.
  constexpr std::size_t kBlock = std::size_t(192) << 20, kMinReserve = kBlock;
  const long pages = ::sysconf(_SC_PHYS_PAGES), page = ::sysconf(_SC_PAGE_SIZE);
  const uint64_t ram = pages > 0 && page > 0 ? uint64_t(pages) * uint64_t(page) : uint64_t(8) << 30;
  // mallopt takes an int: the trim threshold, and so the reserve, stay below 2 GiB.
  constexpr uint64_t kMaxBlocks = (uint64_t(INT_MAX) - (uint64_t(320) << 20)) / kBlock;
  const uint64_t want = std::clamp<uint64_t>(expected_heap_bytes, kMinReserve,
                                             std::max<uint64_t>(kMinReserve, ram / 2));
  const uint64_t nblocks = std::min<uint64_t>((want + kBlock - 1) / kBlock, kMaxBlocks);
  mallopt(M_MMAP_THRESHOLD, 256 << 20);  // large blocks from the heap (reusable), not one mmap each
  // Freed memory stays for the next allocation: the trim threshold is above the reserve (+ top pad).
  const uint64_t trim = std::max<uint64_t>(uint64_t(512) << 20, nblocks * kBlock + (uint64_t(256) << 20));
  mallopt(M_TRIM_THRESHOLD, static_cast<int>(trim));
  mallopt(M_TOP_PAD, 64 << 20);  // grow the heap in large steps
  mallopt(M_ARENA_MAX, 1);       // worker threads allocate few, large blocks: from the one (advised) heap
  std::vector<void*> blocks;
  blocks.reserve(nblocks);
  for (uint64_t i = 0; i < nblocks; ++i) {
    void* p = std::malloc(kBlock);
    if (!p) break;
    advise_huge(p, kBlock);
    blocks.push_back(p);
  }
  for (auto it = blocks.rbegin(); it != blocks.rend(); ++it) std::free(*it);
}

}  // namespace d2e
