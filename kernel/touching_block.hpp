// What the touch scan (touch_scan.hpp) hands to the law stage: a block's touching pairs, and the
// prefetch the scan drives as it advances through the pair list.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>

#include "soa/particle_id.hpp"

namespace dem {

// Pairs per block: the scan, then the law on the block's touching pairs. Larger blocks amortise
// the switch between the two passes; beyond 2048 nothing more was gained (docs/performance.md).
// The block's hits (74 KB) live on the heap, not a thread's stack.
constexpr std::size_t k_touch_block = 2048;

// Sized one SIMD group beyond the block, so full-width stores and loads past the last hit stay
// in bounds.
struct TouchingBlock {
  static constexpr std::size_t k_capacity = k_touch_block + 8;
  std::uint32_t slot[k_capacity];  // pair index relative to the block start
  double r_x[k_capacity], r_y[k_capacity], r_z[k_capacity], dist_sq[k_capacity];  // r_y: 3D only
  std::size_t count = 0;
};

// Prefetches for systems too large for the caches (force_stage.hpp), issued as the scan
// advances. The partners' leading edge: every column's lines up to `ahead` slots beyond the
// furthest partner seen, each line once; `next` is the first slot not yet prefetched, and a
// partner more than `far` slots beyond its row (across the periodic wrap) does not move the edge.
// And the scan's own three streams (pair_i, pair_j, history), k_pairs_ahead pairs ahead: with
// the columns' streams there are more than the hardware prefetcher follows.
struct LeadingEdgePrefetch {
  static constexpr std::size_t k_pairs_ahead = 512;
  const double* const* columns;
  std::size_t column_count;
  std::size_t next, limit, ahead, far;
  std::size_t pair_end;  // the table's size

  [[gnu::always_inline]] void advance(std::size_t row, std::size_t partner) {
    if (partner >= row + far) return;
    const std::size_t until = std::min(limit, partner + ahead);
    for (; next < until; next += 8)
      for (std::size_t k = 0; k < column_count; ++k) __builtin_prefetch(columns[k] + next, 0, 2);  // to L2
  }

  // A group of pairs from c on, the last of them at c + last: the edge, then the scan's streams.
  [[gnu::always_inline]] void group(const ParticleIndex* pair_i, const ParticleIndex* pair_j,
                                    const std::uint32_t* history, std::size_t c, std::size_t last) {
    advance(pair_i[c + last], pair_j[c + last]);
    if (c + k_pairs_ahead < pair_end) {
      __builtin_prefetch(pair_i + c + k_pairs_ahead, 0, 2);
      __builtin_prefetch(pair_j + c + k_pairs_ahead, 0, 2);
      __builtin_prefetch(history + c + k_pairs_ahead, 0, 2);
    }
  }
};

}  // namespace dem
