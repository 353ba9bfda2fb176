// The touch scan (touch_scan.hpp) eight pairs at a time on AVX-512: the partners' positions by
// eight loads each (load8), the rows' through a window of their slots, and the hits stored by
// compress. 2D disks skip the y column (dy = 0, as in the scalar scan). The same operations in the
// same order as the scalar scan.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "kernel/pair_loop_columns.hpp"
#include "kernel/primitives/periodic_box.hpp"
#include "kernel/simd_double8.hpp"
#include "kernel/touching_block.hpp"

#ifdef DEM_SIMD_DOUBLE8
namespace dem {

// Minimum image exactly as PeriodicBox::min_image: one conditional shift per axis.
[[gnu::always_inline]] inline __m512d min_image8(__m512d d, double length) {
  const __m512d l = _mm512_set1_pd(length);
  d = _mm512_mask_sub_pd(d, _mm512_cmp_pd_mask(d, _mm512_set1_pd(0.5 * length), _CMP_GT_OQ), d, l);
  return _mm512_mask_add_pd(d, _mm512_cmp_pd_mask(d, _mm512_set1_pd(-0.5 * length), _CMP_LT_OQ), d, l);
}

// Drops the handles of the live pairs at c.. that do not touch (touch_scan.hpp says why).
[[gnu::always_inline]] inline void drop_ended8(std::uint32_t* history, std::size_t c, __mmask8 live, __mmask8 hit,
                                               std::vector<std::uint32_t>& free_handles) {
  const __m256i old = _mm256_maskz_loadu_epi32(live, history + c);
  // Handles below k_touching_without_history (0xfffffffe) point into the pool.
  const __mmask8 pooled = _mm256_mask_cmplt_epu32_mask(live, old, _mm256_set1_epi32(-2));
  if (const unsigned ended = pooled & ~hit & 0xffu; ended != 0)
    for (unsigned b = ended; b != 0; b &= b - 1) free_handles.push_back(history[c + __builtin_ctz(b)]);
  // Only the pairs that stopped touching change (to k_not_touching, all ones), and only then is
  // the line written: a handle line left clean is not written back to memory, which matters once
  // the table outgrows the caches.
  const __mmask8 stopped =
      _mm256_mask_cmpneq_epu32_mask(static_cast<__mmask8>(live & ~hit), old, _mm256_set1_epi32(-1));
  if (stopped != 0) _mm256_mask_storeu_epi32(history + c, stopped, _mm256_set1_epi32(-1));
}

template <int Dim, bool ResetHistory, bool Prefetch>
inline void scan_touching_lanes8(const PairLoopColumns& in, const PeriodicBox& box,
                                 std::vector<std::uint32_t>& free_handles, std::size_t begin, std::size_t end,
                                 TouchingBlock& out, LeadingEdgePrefetch* edge) {
  const __m256i lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
  // Locals, so that the pointers stay in registers across the stores below.
  const double* __restrict px = in.pos_x;
  const double* __restrict py = in.pos_y;
  const double* __restrict pz = in.pos_z;
  const ParticleIndex* __restrict pair_i = in.pair_i;
  const ParticleIndex* __restrict pair_j = in.pair_j;
  std::uint32_t* __restrict history = in.history;
  const bool uniform = in.uniform_radius > 0.0;
  const __m512d v_uniform_reach_sq = _mm512_set1_pd((2.0 * in.uniform_radius) * (2.0 * in.uniform_radius));
  std::size_t count = 0;
  // Every pair goes through the vector code, the last group with idle lanes, so a pair's numbers
  // never depend on where a block or a thread's chunk begins.
  for (std::size_t c = begin; c < end; c += 8) {
    const __mmask8 live = static_cast<__mmask8>(end - c >= 8 ? 0xffu : (1u << (end - c)) - 1u);
    if constexpr (Prefetch) edge->group(pair_i, pair_j, history, c, std::min<std::size_t>(end - c, 8) - 1);
    // Idle lanes test the group's first pair again (never another thread's particles, which it
    // may be integrating meanwhile), and their result is masked off.
    const __m256i vi = _mm256_mask_loadu_epi32(_mm256_set1_epi32(static_cast<int>(pair_i[c])), live, pair_i + c);
    const __m256i vj = _mm256_mask_loadu_epi32(_mm256_set1_epi32(static_cast<int>(pair_j[c])), live, pair_j + c);
    // The group's slots for load8: read in place, but for the last group, whose idle lanes
    // repeat the first pair's (stored once here for every column read below).
    alignas(32) std::uint32_t last_rows[8], last_partners[8];
    const std::uint32_t* i_at = pair_i + c;
    const std::uint32_t* j_at = pair_j + c;
    if (live != 0xffu) {
      _mm256_store_si256(reinterpret_cast<__m256i*>(last_rows), vi);
      _mm256_store_si256(reinterpret_cast<__m256i*>(last_partners), vj);
      i_at = last_rows;
      j_at = last_partners;
    }
    // Rows are in slot order and short (3 to 4 pairs on a dense chute), so the group's i usually
    // lie within 8 consecutive slots: one load of those slots and an in-register permute give
    // x_i, y_i, z_i (the same doubles) instead of 24 loads (SlotWindow).
    const SlotWindow rows(i_at, static_cast<std::size_t>(__builtin_popcount(live)));
    const __m512d dx = min_image8(_mm512_sub_pd(rows.load(px), load8(j_at, px)), box.length_x);
    __m512d dy = _mm512_setzero_pd();
    if constexpr (Dim == 3) dy = min_image8(_mm512_sub_pd(rows.load(py), load8(j_at, py)), box.length_y);
    const __m512d dz = _mm512_sub_pd(rows.load(pz), load8(j_at, pz));
    // Same operation order as dot(): x*x + y*y + z*z, left to right.
    const __m512d d2 = _mm512_add_pd(_mm512_add_pd(_mm512_mul_pd(dx, dx), _mm512_mul_pd(dy, dy)), _mm512_mul_pd(dz, dz));
    __m512d reach_sq = v_uniform_reach_sq;
    if (!uniform) {
      const __m512d reach = _mm512_add_pd(rows.load(in.radius), load8(j_at, in.radius));
      reach_sq = _mm512_mul_pd(reach, reach);
    }
    const __mmask8 hit = _mm512_mask_cmp_pd_mask(live, d2, reach_sq, _CMP_LT_OQ);
    const __m256i slot = _mm256_add_epi32(lane, _mm256_set1_epi32(static_cast<int>(c - begin)));
    // Compress in registers, then store all eight lanes (a compress straight to memory is
    // microcoded on many x86 cores). Lanes past the hits are overwritten later or never read.
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(out.slot + count), _mm256_maskz_compress_epi32(hit, slot));
    _mm512_storeu_pd(out.r_x + count, _mm512_maskz_compress_pd(hit, dx));
    if constexpr (Dim == 3) _mm512_storeu_pd(out.r_y + count, _mm512_maskz_compress_pd(hit, dy));
    _mm512_storeu_pd(out.r_z + count, _mm512_maskz_compress_pd(hit, dz));
    _mm512_storeu_pd(out.dist_sq + count, _mm512_maskz_compress_pd(hit, d2));
    count += static_cast<std::size_t>(__builtin_popcount(hit));
    if constexpr (ResetHistory) drop_ended8(history, c, live, hit, free_handles);
  }
  out.count = count;
}

}  // namespace dem
#endif
