#include "media/pixel_buffer.hpp"

#include <deque>
#include <mutex>

namespace d2e::media {

namespace {

constexpr size_t kLarge = 64 * 1024;  // smaller blocks go to the ordinary allocator
constexpr size_t kPage = 4096;
constexpr std::align_val_t kAlign{64};

struct Pool {
  std::mutex mu;
  std::deque<std::pair<size_t, void*>> free;  // (rounded size, block), most recently freed at the back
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

void* pool_allocate(size_t bytes) {
  if (bytes < kLarge) return ::operator new(bytes);
  size_t n = rounded(bytes);
  Pool& p = pool();
  {
    std::lock_guard lk(p.mu);
    ++p.allocations;
    for (auto it = p.free.rbegin(); it != p.free.rend(); ++it) {
      if (it->first == n) {
        void* b = it->second;
        p.free.erase(std::next(it).base());
        p.cached -= n;
        ++p.reused;
        return b;
      }
    }
  }
  return ::operator new(n, kAlign);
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
