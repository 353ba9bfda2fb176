// Pass 1 of the force loop: which listed pairs of a block touch now.
//
// For each pair: minimum-image separation and the test |r12| < R_i + R_j. The touching ones are
// appended (slot in block, r12, |r12|^2) without a branch; a pair that does not touch now loses
// its history handle (so if it touches again it starts from u_t = 0). On AVX-512 machines eight
// pairs go at once (the partners' positions by eight loads each, load8) with a compress-store,
// the last group of a block with idle lanes; elsewhere (and in 2D) the scalar loop does the same
// operations in the same order.
//
// Per pair: reads pair_i, pair_j (8 B), positions (48 B, and radii unless all are equal; mostly
// cached after the reorder along the cell order), reads and writes the history handle (8 B).
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <vector>

#if defined(__AVX512F__) && defined(__AVX512VL__) && defined(__AVX512BW__)
#define DEM_TOUCH_SCAN_AVX512 1
#include "kernel/simd_double8.hpp"
#endif

#include "kernel/primitives/periodic_box.hpp"
#include "soa/particle_id.hpp"

namespace dem {

// Pairs per block: the scan, then the law on the block's touching pairs. Larger blocks amortise
// the switch between the two passes; beyond 2048 nothing more was gained (docs/performance.md).
// The block's hits (74 KB) live on the heap, not a thread's stack.
constexpr std::size_t k_touch_block = 2048;

// Sized one SIMD group beyond the block, so eight-lane loads past the last hit stay in bounds.
struct TouchingBlock {
  static constexpr std::size_t k_capacity = k_touch_block + 8;
  std::uint32_t slot[k_capacity];  // pair index relative to the block start
  double r_x[k_capacity], r_y[k_capacity], r_z[k_capacity], dist_sq[k_capacity];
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
};

struct TouchScanInput {
  const double* pos_x;
  const double* pos_y;
  const double* pos_z;
  const double* radius;
  const ParticleIndex* pair_i;
  const ParticleIndex* pair_j;
  std::uint32_t* history;
  std::vector<std::uint32_t>* free_handles;  // pool entries of contacts that ended, for reuse
  double length_x, length_y;
};

// Scans pairs [begin, end) (end - begin <= k_touch_block). ResetHistory: drop the history handles
// of pairs not touching (false for the setup force call, which must not change state).
// uniform_diameter > 0 says every particle has that diameter (the paper's monodisperse scenes):
// the contact distance is then a constant and the two radius gathers per pair are skipped.
template <int Dim, bool ResetHistory, bool Prefetch = false>
inline void scan_touching(const TouchScanInput& in, std::size_t begin, std::size_t end, TouchingBlock& out,
                          double uniform_diameter, LeadingEdgePrefetch* edge = nullptr) {
  std::size_t count = 0;
  std::size_t c = begin;
  const double lx = in.length_x, ly = in.length_y;
#ifdef DEM_TOUCH_SCAN_AVX512
  if constexpr (Dim == 3) {
    const __m512d v_lx = _mm512_set1_pd(lx), v_ly = _mm512_set1_pd(ly);
    const __m512d v_half_lx = _mm512_set1_pd(0.5 * lx), v_half_ly = _mm512_set1_pd(0.5 * ly);
    const __m512d v_neg_half_lx = _mm512_set1_pd(-0.5 * lx), v_neg_half_ly = _mm512_set1_pd(-0.5 * ly);
    const __m256i lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    // Locals, so that the pointers stay in registers across the stores below.
    const double* __restrict px = in.pos_x;
    const double* __restrict py = in.pos_y;
    const double* __restrict pz = in.pos_z;
    const ParticleIndex* __restrict pair_i = in.pair_i;
    const ParticleIndex* __restrict pair_j = in.pair_j;
    std::uint32_t* __restrict history = in.history;
    const bool uniform = uniform_diameter > 0.0;
    const __m512d v_uniform_reach_sq = _mm512_set1_pd(uniform_diameter * uniform_diameter);
    // Every pair goes through the vector code, the last group with idle lanes, so a pair's numbers
    // never depend on where a block or a thread's chunk begins (the scalar loop below is for
    // machines without AVX-512 and for 2D).
    for (; c < end; c += 8) {
      const __mmask8 live = static_cast<__mmask8>(end - c >= 8 ? 0xffu : (1u << (end - c)) - 1u);
      if constexpr (Prefetch) {
        const std::size_t last = std::min<std::size_t>(end - c, 8) - 1;
        edge->advance(pair_i[c + last], pair_j[c + last]);
        if (c + LeadingEdgePrefetch::k_pairs_ahead < edge->pair_end) {
          __builtin_prefetch(pair_i + c + LeadingEdgePrefetch::k_pairs_ahead, 0, 2);
          __builtin_prefetch(pair_j + c + LeadingEdgePrefetch::k_pairs_ahead, 0, 2);
          __builtin_prefetch(history + c + LeadingEdgePrefetch::k_pairs_ahead, 0, 2);
        }
      }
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
      // Rows are in slot order and short (3 to 4 pairs on a dense chute), so the group's i
      // usually lie within 8 consecutive slots: then one load of those slots and an in-register
      // permute give x_i, y_i, z_i (the same doubles) instead of 24 loads (SlotWindow; it also
      // takes spans up to 16 slots, which the scan rarely meets).
      const SlotWindow rows(i_at, static_cast<std::size_t>(__builtin_popcount(live)));
      const __m512d xi = rows.load(px), yi = rows.load(py), zi = rows.load(pz);
      __m512d dx = _mm512_sub_pd(xi, load8(j_at, px));
      __m512d dy = _mm512_sub_pd(yi, load8(j_at, py));
      const __m512d dz = _mm512_sub_pd(zi, load8(j_at, pz));
      // Minimum image exactly as PeriodicBox::min_image: one conditional shift per axis.
      dx = _mm512_mask_sub_pd(dx, _mm512_cmp_pd_mask(dx, v_half_lx, _CMP_GT_OQ), dx, v_lx);
      dx = _mm512_mask_add_pd(dx, _mm512_cmp_pd_mask(dx, v_neg_half_lx, _CMP_LT_OQ), dx, v_lx);
      dy = _mm512_mask_sub_pd(dy, _mm512_cmp_pd_mask(dy, v_half_ly, _CMP_GT_OQ), dy, v_ly);
      dy = _mm512_mask_add_pd(dy, _mm512_cmp_pd_mask(dy, v_neg_half_ly, _CMP_LT_OQ), dy, v_ly);
      // Same operation order as dot(): x*x + y*y + z*z, left to right.
      const __m512d d2 = _mm512_add_pd(_mm512_add_pd(_mm512_mul_pd(dx, dx), _mm512_mul_pd(dy, dy)), _mm512_mul_pd(dz, dz));
      __m512d reach_sq = v_uniform_reach_sq;
      if (!uniform) {
        const __m512d reach = _mm512_add_pd(load8(i_at, in.radius), load8(j_at, in.radius));
        reach_sq = _mm512_mul_pd(reach, reach);
      }
      const __mmask8 hit = _mm512_mask_cmp_pd_mask(live, d2, reach_sq, _CMP_LT_OQ);
      const __m256i slot = _mm256_add_epi32(lane, _mm256_set1_epi32(static_cast<int>(c - begin)));
      // Compress in registers, then store all eight lanes (a compress straight to memory is
      // microcoded on many x86 cores). Lanes past the hits are
      // overwritten later or never read (the block has room for eight past its last pair).
      _mm256_storeu_si256(reinterpret_cast<__m256i*>(out.slot + count), _mm256_maskz_compress_epi32(hit, slot));
      _mm512_storeu_pd(out.r_x + count, _mm512_maskz_compress_pd(hit, dx));
      _mm512_storeu_pd(out.r_y + count, _mm512_maskz_compress_pd(hit, dy));
      _mm512_storeu_pd(out.r_z + count, _mm512_maskz_compress_pd(hit, dz));
      _mm512_storeu_pd(out.dist_sq + count, _mm512_maskz_compress_pd(hit, d2));
      count += static_cast<std::size_t>(__builtin_popcount(hit));
      if constexpr (ResetHistory) {
        const __m256i old = _mm256_maskz_loadu_epi32(live, history + c);
        // Handles below k_touching_without_history (0xfffffffe) point into the pool.
        const __mmask8 pooled = _mm256_mask_cmplt_epu32_mask(live, old, _mm256_set1_epi32(-2));
        if (const unsigned ended = pooled & ~hit & 0xffu; ended != 0)
          for (unsigned b = ended; b != 0; b &= b - 1) in.free_handles->push_back(history[c + __builtin_ctz(b)]);
        // Only the pairs that stopped touching change (to k_not_touching, all ones), and only
        // then is the line written: a handle line left clean is not written back to memory,
        // which matters once the table outgrows the caches.
        const __mmask8 stopped = _mm256_mask_cmpneq_epu32_mask(static_cast<__mmask8>(live & ~hit), old,
                                                              _mm256_set1_epi32(-1));
        if (stopped != 0) _mm256_mask_storeu_epi32(history + c, stopped, _mm256_set1_epi32(-1));
      }
    }
    out.count = count;
    return;
  }
#endif
  for (; c < end; ++c) {
    const ParticleIndex i = in.pair_i[c], j = in.pair_j[c];
    if constexpr (Prefetch) edge->advance(i, j);
    const double dx = PeriodicBox::min_image(in.pos_x[i] - in.pos_x[j], lx);
    const double dy = Dim == 3 ? PeriodicBox::min_image(in.pos_y[i] - in.pos_y[j], ly) : 0.0;
    const double dz = in.pos_z[i] - in.pos_z[j];
    const double d2 = dx * dx + dy * dy + dz * dz;
    const double reach = uniform_diameter > 0.0 ? uniform_diameter : in.radius[i] + in.radius[j];
    const bool hit = d2 < reach * reach;
    out.slot[count] = static_cast<std::uint32_t>(c - begin);
    out.r_x[count] = dx;
    out.r_y[count] = dy;
    out.r_z[count] = dz;
    out.dist_sq[count] = d2;
    count += hit;
    if constexpr (ResetHistory) {
      if (!hit) {
        if (in.history[c] < 0xfffffffeu) in.free_handles->push_back(in.history[c]);
        in.history[c] = 0xffffffffu;  // ContactTable::k_not_touching
      }
    }
  }
  out.count = count;
}

}  // namespace dem
