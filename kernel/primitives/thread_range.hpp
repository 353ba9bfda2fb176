// How work is cut between OpenMP threads: fixed contiguous ranges, the same for every run with the
// same thread count (the basis of bitwise repeatability). Compiles to one thread without OpenMP.
#pragma once

#include <cstddef>

#ifdef _OPENMP
#include <omp.h>
#endif

namespace dem {

inline int max_threads() {
#ifdef _OPENMP
  return omp_get_max_threads();
#else
  return 1;
#endif
}

inline int thread_id() {
#ifdef _OPENMP
  return omp_get_thread_num();
#else
  return 0;
#endif
}

// Below this many items a parallel region costs more than the sweep it would split.
inline constexpr std::size_t k_parallel_sweep_min = 4096;

// The size of the enclosing parallel region's team (one when the region is inactive, whatever
// the maximum thread count).
inline int team_size() {
#ifdef _OPENMP
  return omp_get_num_threads();
#else
  return 1;
#endif
}

struct IndexRange {
  std::size_t begin, end;
};

// Range t of `parts` near-equal contiguous pieces of [0, n); boundaries rounded to multiples of
// `align` (8 doubles = one cache line) so that threads never write the same line.
inline IndexRange split_range(std::size_t n, int parts, int t, std::size_t align = 8) {
  auto boundary = [&](int k) {
    if (k >= parts) return n;
    std::size_t b = n * static_cast<std::size_t>(k) / static_cast<std::size_t>(parts);
    b -= b % align;
    return b;
  };
  return {boundary(t), boundary(t + 1)};
}

}  // namespace dem
