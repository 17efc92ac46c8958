#include "media/pixel_buffer.hpp"

#include <deque>
#include <mutex>
#include <unordered_map>

namespace d2e::media {

namespace {

constexpr size_t kLarge = 64 * 1024;  // smaller blocks go to the ordinary allocator
constexpr size_t kPage = 4096;
constexpr std::align_val_t kAlign{64};

struct Pool {
  std::mutex mu;
  std::deque<std::pair<size_t, void*>> free;  // (block size, block), most recently freed at the back
  std::unordered_map<void*, size_t> live;     // block -> its size, for blocks handed out
  size_t cached = 0;
  size_t limit = size_t{256} << 20;
  uint64_t allocations = 0, reused = 0;
};

Pool& pool() {
  static Pool* p = new Pool;  // never destroyed: buffers may be freed during static destruction
  return *p;
}

size_t rounded(size_t bytes) { return (bytes + kPage - 1) / kPage * kPage; }

}  // namespace

namespace detail {

// A free block serves a request of n bytes when it is at least n and at most n + n/4 bytes (the smallest such):
// buffers of nearby sizes (a frame loader's batches hold a varying number of frames) reuse each other's blocks.
// A block keeps its own size through reuse (`live`), so it goes back to the pool as what it is.
void* pool_allocate(size_t bytes) {
  if (bytes < kLarge) return ::operator new(bytes);
  size_t n = rounded(bytes);
  Pool& p = pool();
  {
    std::lock_guard lk(p.mu);
    ++p.allocations;
    auto best = p.free.end();
    for (auto it = p.free.begin(); it != p.free.end(); ++it)
      if (it->first >= n && it->first <= n + n / 4 && (best == p.free.end() || it->first < best->first)) best = it;
    if (best != p.free.end()) {
      auto [size, b] = *best;
      p.live.emplace(b, size);  // may throw: the block is still in the pool then
      p.free.erase(best);
      p.cached -= size;
      ++p.reused;
      return b;
    }
  }
  void* b = ::operator new(n, kAlign);
  try {
    std::lock_guard lk(p.mu);
    p.live.emplace(b, n);
  } catch (...) {
    ::operator delete(b, kAlign);
    throw;
  }
  return b;
}

void pool_deallocate(void* b, size_t bytes) noexcept {
  if (!b) return;
  if (bytes < kLarge) {
    ::operator delete(b);
    return;
  }
  size_t n = rounded(bytes);
  Pool& p = pool();
  std::deque<std::pair<size_t, void*>> drop;
  {
    std::lock_guard lk(p.mu);
    if (auto it = p.live.find(b); it != p.live.end()) {
      n = it->second;
      p.live.erase(it);
    }
    if (n <= p.limit) {
      try {
        p.free.emplace_back(n, b);
        p.cached += n;
        b = nullptr;
      } catch (...) {
      }
      while (p.cached > p.limit && !p.free.empty()) {  // drop the oldest
        p.cached -= p.free.front().first;
        try {
          drop.push_back(p.free.front());
        } catch (...) {
          ::operator delete(p.free.front().second, kAlign);
        }
        p.free.pop_front();
      }
    }
  }
  if (b) ::operator delete(b, kAlign);
  for (auto& [sz, blk] : drop) ::operator delete(blk, kAlign);
}

}  // namespace detail

PixelPoolStats pixel_pool_stats() {
  Pool& p = pool();
  std::lock_guard lk(p.mu);
  return {p.allocations, p.reused, p.cached};
}

size_t pool_limit() {
  Pool& p = pool();
  std::lock_guard lk(p.mu);
  return p.limit;
}

void set_pool_limit(size_t bytes) {
  Pool& p = pool();
  std::deque<std::pair<size_t, void*>> drop;
  {
    std::lock_guard lk(p.mu);
    p.limit = bytes;
    while (p.cached > p.limit && !p.free.empty()) {
      p.cached -= p.free.front().first;
      drop.push_back(p.free.front());
      p.free.pop_front();
    }
  }
  for (auto& [sz, blk] : drop) ::operator delete(blk, kAlign);
}

}  // namespace d2e::media
