// The touch scan (touch_scan.hpp) four pairs at a time on AVX2: the partners' four values of each
// column by paired scalar loads (load4), the rows' by a window where they fit one (SlotWindow4),
// the test on four lanes, and the hits packed to the front of the
// block through a table of lane permutations (AVX2 has no compress). 2D skips the y axis. The
// same operations in the same order as the scalar scan.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "kernel/pair_loop_columns.hpp"
#include "kernel/primitives/periodic_box.hpp"
#include "kernel/simd_double4.hpp"
#include "kernel/touching_block.hpp"

#ifdef DEM_SIMD_DOUBLE4
namespace dem {

// For each 4-bit hit mask, the lanes that hit, in order, then lane 0 (a dropped lane): as lane
// numbers, and as the 32-bit halves of those doubles for _mm256_permutevar8x32_ps.
struct CompressTable4 {
  alignas(16) std::uint32_t lanes[16][4];
  alignas(32) std::uint32_t halves[16][8];
  constexpr CompressTable4() : lanes{}, halves{} {
    for (unsigned mask = 0; mask < 16; ++mask) {
      unsigned k = 0;
      for (unsigned l = 0; l < 4; ++l)
        if (mask & (1u << l)) lanes[mask][k++] = l;
      for (unsigned q = 0; q < 4; ++q) {
        halves[mask][2 * q] = 2 * lanes[mask][q];
        halves[mask][2 * q + 1] = 2 * lanes[mask][q] + 1;
      }
    }
  }
};
inline constexpr CompressTable4 k_compress4{};

[[gnu::always_inline]] inline void store_compressed4(double* out, __m256d v, __m256i halves) {
  _mm256_storeu_pd(out, _mm256_castps_pd(_mm256_permutevar8x32_ps(_mm256_castpd_ps(v), halves)));
}

// Minimum image exactly as PeriodicBox::min_image: one conditional shift per axis.
[[gnu::always_inline]] inline __m256d min_image4(__m256d d, double length) {
  const __m256d l = _mm256_set1_pd(length);
  d = _mm256_blendv_pd(d, _mm256_sub_pd(d, l), _mm256_cmp_pd(d, _mm256_set1_pd(0.5 * length), _CMP_GT_OQ));
  return _mm256_blendv_pd(d, _mm256_add_pd(d, l), _mm256_cmp_pd(d, _mm256_set1_pd(-0.5 * length), _CMP_LT_OQ));
}

// Drops the handles of the pairs at c.. in `ended` (live, not touching), as the scalar scan does:
// the pooled ones go back to the pool's free list, and only a handle that changes is written.
// Only the live lanes' handles are read (the last group's idle lanes may lie past the table).
[[gnu::always_inline]] inline void drop_ended4(std::uint32_t* history, std::size_t c, std::size_t lanes, unsigned ended,
                                               std::vector<std::uint32_t>& free_handles) {
  const __m128i live = _mm_cmpgt_epi32(_mm_set1_epi32(static_cast<int>(lanes)), _mm_setr_epi32(0, 1, 2, 3));
  const __m128i old = _mm_maskload_epi32(reinterpret_cast<const int*>(history + c), live);
  const unsigned already = static_cast<unsigned>(_mm_movemask_ps(_mm_castsi128_ps(_mm_cmpeq_epi32(old, _mm_set1_epi32(-1)))));
  for (unsigned b = ended & ~already; b != 0; b &= b - 1) {
    const std::size_t at = c + static_cast<std::size_t>(__builtin_ctz(b));
    if (history[at] < 0xfffffffeu) free_handles.push_back(history[at]);
    history[at] = 0xffffffffu;  // ContactTable::k_not_touching
  }
}

template <int Dim, bool ResetHistory, bool Prefetch>
inline void scan_touching_lanes4(const PairLoopColumns& in, const PeriodicBox& box,
                                 std::vector<std::uint32_t>& free_handles, std::size_t begin, std::size_t end,
                                 TouchingBlock& out, LeadingEdgePrefetch* edge) {
  const double* __restrict px = in.pos_x;
  const double* __restrict py = in.pos_y;
  const double* __restrict pz = in.pos_z;
  const ParticleIndex* __restrict pair_i = in.pair_i;
  const ParticleIndex* __restrict pair_j = in.pair_j;
  std::uint32_t* __restrict history = in.history;
  const bool uniform = in.uniform_radius > 0.0;
  const __m256d v_uniform_reach_sq = _mm256_set1_pd((2.0 * in.uniform_radius) * (2.0 * in.uniform_radius));
  std::size_t count = 0;
  // Every pair goes through the vector code, the last group with idle lanes that test its first
  // pair again (never another thread's particles) and are masked off.
  for (std::size_t c = begin; c < end; c += 4) {
    const std::size_t lanes = std::min<std::size_t>(end - c, 4);
    if constexpr (Prefetch) edge->group(pair_i, pair_j, history, c, lanes - 1);
    std::uint32_t last_rows[4], last_partners[4];
    const std::uint32_t* i_at = pair_i + c;
    const std::uint32_t* j_at = pair_j + c;
    if (lanes < 4) {
      for (std::size_t l = 0; l < 4; ++l) {
        last_rows[l] = pair_i[c + (l < lanes ? l : 0)];
        last_partners[l] = pair_j[c + (l < lanes ? l : 0)];
      }
      i_at = last_rows;
      j_at = last_partners;
    }
    const SlotWindow4 rows(i_at, lanes);
    const __m256d dx = min_image4(_mm256_sub_pd(rows.load(px), load4(j_at, px)), box.length_x);
    __m256d dy = _mm256_setzero_pd();
    if constexpr (Dim == 3) dy = min_image4(_mm256_sub_pd(rows.load(py), load4(j_at, py)), box.length_y);
    const __m256d dz = _mm256_sub_pd(rows.load(pz), load4(j_at, pz));
    // Same operation order as the scalar scan: x*x + y*y + z*z, left to right.
    const __m256d d2 = _mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)), _mm256_mul_pd(dz, dz));
    __m256d reach_sq = v_uniform_reach_sq;
    if (!uniform) {
      const __m256d reach = _mm256_add_pd(rows.load(in.radius), load4(j_at, in.radius));
      reach_sq = _mm256_mul_pd(reach, reach);
    }
    const unsigned live = (1u << lanes) - 1u;
    const unsigned hit = live & static_cast<unsigned>(_mm256_movemask_pd(_mm256_cmp_pd(d2, reach_sq, _CMP_LT_OQ)));
    // All four lanes are stored; lanes past the hits are overwritten later or never read.
    const __m128i hit_lanes = _mm_load_si128(reinterpret_cast<const __m128i*>(k_compress4.lanes[hit]));
    _mm_storeu_si128(reinterpret_cast<__m128i*>(out.slot + count),
                     _mm_add_epi32(hit_lanes, _mm_set1_epi32(static_cast<int>(c - begin))));
    const __m256i halves = _mm256_load_si256(reinterpret_cast<const __m256i*>(k_compress4.halves[hit]));
    store_compressed4(out.r_x + count, dx, halves);
    if constexpr (Dim == 3) store_compressed4(out.r_y + count, dy, halves);
    store_compressed4(out.r_z + count, dz, halves);
    store_compressed4(out.dist_sq + count, d2, halves);
    count += static_cast<std::size_t>(__builtin_popcount(hit));
    if constexpr (ResetHistory) {
      if (const unsigned ended = live & ~hit; ended != 0) drop_ended4(history, c, lanes, ended, free_handles);
    }
  }
  out.count = count;
}

}  // namespace dem
#endif
