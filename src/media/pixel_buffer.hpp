// Pixel memory for decoded frames, from a process-wide pool.
//
// A decoded frame is hundreds of KB; allocated fresh each time, glibc hands such blocks to
// mmap and back to the kernel on free, so every frame costs page faults (and the kernel's
// zero-fill) before a single pixel is written, and std::vector's resize zero-fills it once
// more. PixelBuffer is a std::vector<uint8_t> whose large blocks come from a pool of freed
// blocks (a freed block serves any later request of 80-100 % of its size, so that nearby sizes
// share blocks; at most pool_limit() bytes kept, oldest dropped) and whose resize() leaves new
// bytes uninitialized. Thread-safe.
#pragma once

#include <cstddef>
#include <cstdint>
#include <new>
#include <type_traits>
#include <utility>
#include <vector>

namespace d2e::media {

namespace detail {
void* pool_allocate(size_t bytes);
void pool_deallocate(void* p, size_t bytes) noexcept;
}  // namespace detail

struct PixelPoolStats {
  uint64_t allocations = 0;   // large blocks handed out
  uint64_t reused = 0;        // ... of which came from the pool
  uint64_t cached_bytes = 0;  // held by the pool now
};
PixelPoolStats pixel_pool_stats();
// Bytes of freed blocks the pool keeps for reuse (default 256 MiB); 0 disables pooling.
size_t pool_limit();
void set_pool_limit(size_t bytes);

template <class T>
struct PooledAllocator {
  using value_type = T;
  PooledAllocator() noexcept = default;
  template <class U>
  PooledAllocator(const PooledAllocator<U>&) noexcept {}
  T* allocate(size_t n) { return static_cast<T*>(detail::pool_allocate(n * sizeof(T))); }
  void deallocate(T* p, size_t n) noexcept { detail::pool_deallocate(p, n * sizeof(T)); }
  // Value-less construction default-initializes: resize() does not zero-fill.
  template <class U>
  void construct(U* p) noexcept(std::is_nothrow_default_constructible_v<U>) {
    ::new (static_cast<void*>(p)) U;
  }
  template <class U, class... Args>
  void construct(U* p, Args&&... args) {
    ::new (static_cast<void*>(p)) U(std::forward<Args>(args)...);
  }
  template <class U>
  bool operator==(const PooledAllocator<U>&) const noexcept {
    return true;
  }
};

using PixelBuffer = std::vector<uint8_t, PooledAllocator<uint8_t>>;

}  // namespace d2e::media
