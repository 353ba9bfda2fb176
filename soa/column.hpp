// The storage of one particle column: a std::vector whose buffers start at staggered offsets
// within a 4 KiB page.
//
// Why: a particle's entries in the columns (pos_x[i], vel_x[i], force_x[i], ...) share an L1 set
// when the buffers share their offset within a page, and the hot loops touch 15 to 20 columns at
// once, more than the cache has ways. Large buffers come from mmap, always at the same offset, so
// without the stagger the loops thrash (docs/performance.md has the measurement).
#pragma once

#include <atomic>
#include <cstddef>
#include <cstdlib>
#include <new>
#include <type_traits>
#include <vector>

namespace dem {

template <class T>
struct StaggeredAllocator {
  using value_type = T;
  using is_always_equal = std::true_type;
  static constexpr std::size_t k_line = 64, k_page = 4096;

  StaggeredAllocator() = default;
  template <class U>
  StaggeredAllocator(const StaggeredAllocator<U>&) noexcept {}

  T* allocate(std::size_t n) {
    // Successive buffers step 5 cache lines through lines 1..63 of the page (5 and 63 are
    // coprime, so 63 buffers in a row all differ); the 8 bytes before the data keep the
    // allocation's base for free().
    static std::atomic<unsigned> next{0};
    const std::size_t offset = k_line * (1 + (5u * next.fetch_add(1, std::memory_order_relaxed)) % (k_page / k_line - 1));
    const std::size_t bytes = (offset + n * sizeof(T) + k_page - 1) / k_page * k_page;
    void* base = std::aligned_alloc(k_page, bytes);
    if (base == nullptr) throw std::bad_alloc();
    char* data = static_cast<char*>(base) + offset;
    reinterpret_cast<void**>(data)[-1] = base;
    return reinterpret_cast<T*>(data);
  }
  void deallocate(T* p, std::size_t) noexcept { std::free(reinterpret_cast<void**>(p)[-1]); }

  template <class U>
  bool operator==(const StaggeredAllocator<U>&) const noexcept { return true; }
  template <class U>
  bool operator!=(const StaggeredAllocator<U>&) const noexcept { return false; }
};

template <class T>
using Column = std::vector<T, StaggeredAllocator<T>>;

}  // namespace dem
