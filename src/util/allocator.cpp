#include "util/allocator.hpp"

#include <sys/mman.h>

#include <algorithm>
#include <atomic>
#include <climits>
#include <cstdint>
#include <cstdlib>
#include <initializer_list>
#include <malloc.h>
#include <new>
#include <unistd.h>
#include <vector>

namespace d2e {

namespace {

// Set by use_batch_allocator(): large blocks from operator new are advised for transparent huge
// pages (2 MiB), so growing a vector of millions of events faults 2 MiB at a time, not 4 KiB.
std::atomic<bool> g_huge_blocks{false};

constexpr std::size_t kHugePage = std::size_t(2) << 20;
[[maybe_unused]] constexpr std::size_t kHugeMin = 2 * kHugePage;  // below this a block spans at most one huge page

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
  g_huge_blocks.store(true, std::memory_order_relaxed);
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

// The program's operator new (replaceable, [new.delete.single]): malloc, as libstdc++'s own, so its
// operator delete (free) still matches; after use_batch_allocator(), blocks of 4 MiB and more are
// advised for huge pages. Not under sanitizers, whose runtimes provide operator new themselves.
#if defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(memory_sanitizer) || __has_feature(thread_sanitizer)
#define D2E_SANITIZED_NEW 1
#endif
#endif
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define D2E_SANITIZED_NEW 1
#endif
#ifndef D2E_SANITIZED_NEW
void* operator new(std::size_t n) {
  if (n == 0) n = 1;
  for (;;) {
    if (void* p = std::malloc(n)) {
      if (n >= d2e::kHugeMin && d2e::g_huge_blocks.load(std::memory_order_relaxed)) d2e::advise_huge(p, n);
      return p;
    }
    std::new_handler h = std::get_new_handler();
    if (!h) throw std::bad_alloc();
    h();
  }
}
#endif
