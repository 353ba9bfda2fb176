// Eight doubles in an AVX-512 register, with just the operations the contact laws use, so a law
// written over a number type R runs on eight contacts at once. Every operation is the IEEE
// operation of its scalar twin, lane by lane, and lanes never mix, so a contact's result does not
// depend on its lane or on its neighbours (the compiler may fuse a multiply and an add, as it
// may in scalar code, so vector and scalar results can differ in the last bit).
// Defined only where AVX-512 (F, VL, BW) is available; elsewhere the scalar loop is used.
#pragma once

#if defined(__AVX512F__) && defined(__AVX512VL__) && defined(__AVX512BW__)
#define DEM_SIMD_DOUBLE8 1
// GCC 12's AVX-512 headers seed many intrinsics with a self-initialised "undefined" register,
// which its uninitialised-use warnings report in every caller; the warnings are about the
// header, not our code.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#include <immintrin.h>
#pragma GCC diagnostic pop

#include <cstddef>
#include <cstdint>

namespace dem {

// Eight doubles base[index[l]] by eight scalar loads paired into one vector, not by the AVX-512
// gather instruction, which is slower from L1 and L2 on the CPUs measured (bench/bench_gather.cpp
// shows it for a new one). The same doubles either way.
[[gnu::always_inline]] inline __m512d load8(const std::uint32_t* index, const double* base) {
  const __m128d a = _mm_loadh_pd(_mm_load_sd(base + index[0]), base + index[1]);
  const __m128d b = _mm_loadh_pd(_mm_load_sd(base + index[2]), base + index[3]);
  const __m128d c = _mm_loadh_pd(_mm_load_sd(base + index[4]), base + index[5]);
  const __m128d d = _mm_loadh_pd(_mm_load_sd(base + index[6]), base + index[7]);
  const __m256d low = _mm256_insertf128_pd(_mm256_castpd128_pd256(a), b, 1);
  const __m256d high = _mm256_insertf128_pd(_mm256_castpd128_pd256(c), d, 1);
  return _mm512_insertf64x4(_mm512_castpd256_pd512(low), high, 1);
}

// Eight doubles base[index[l]] for indices in slot order (the rows of a group of pairs: the table
// lists pairs row by row). Where they span fewer than 16 slots, one or two vector loads of the
// slots from the first index on and an in-register permute, instead of eight scalar loads; else
// load8. The same doubles either way. Lanes of slots between the indices are loaded and dropped.
class SlotWindow {
 public:
  // index: eight indices, the first `count` in slot order, the rest repeating index[0]; it must
  // outlive the window (load8 reads it for spans of 16 slots or more).
  SlotWindow(const std::uint32_t* index, std::size_t count)
      : index_(index),
        first_(index[0]),
        span_(index[count - 1] - first_),
        lane_(_mm512_cvtepu32_epi64(_mm256_sub_epi32(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(index)),
                                                     _mm256_set1_epi32(static_cast<int>(first_))))),
        low_(static_cast<__mmask8>(span_ < 8 ? (2u << span_) - 1u : 0xffu)),
        high_(static_cast<__mmask8>(span_ < 8 || span_ >= 16 ? 0u : (2u << (span_ - 8)) - 1u)) {}
  // Masked loads: no slot past the last index is read.
  [[gnu::always_inline]] __m512d load(const double* base) const {
    if (span_ >= 16) return load8(index_, base);
    const __m512d low = _mm512_maskz_loadu_pd(low_, base + first_);
    if (span_ < 8) return _mm512_permutexvar_pd(lane_, low);
    return _mm512_permutex2var_pd(low, lane_, _mm512_maskz_loadu_pd(high_, base + first_ + 8));
  }

 private:
  const std::uint32_t* index_;
  std::uint32_t first_, span_;
  __m512i lane_;
  __mmask8 low_, high_;
};

struct Mask8 {
  __mmask8 m;
  friend Mask8 operator&(Mask8 a, Mask8 b) { return {static_cast<__mmask8>(a.m & b.m)}; }
};

struct Double8 {
  static constexpr std::size_t k_width = 8;
  __m512d v;
  Double8() : v(_mm512_setzero_pd()) {}
  Double8(__m512d x) : v(x) {}
  Double8(double x) : v(_mm512_set1_pd(x)) {}  // NOLINT: broadcast, so constants mix with lanes

  friend Double8 operator+(Double8 a, Double8 b) { return _mm512_add_pd(a.v, b.v); }
  friend Double8 operator-(Double8 a, Double8 b) { return _mm512_sub_pd(a.v, b.v); }
  friend Double8 operator*(Double8 a, Double8 b) { return _mm512_mul_pd(a.v, b.v); }
  friend Double8 operator/(Double8 a, Double8 b) { return _mm512_div_pd(a.v, b.v); }
  friend Double8 operator-(Double8 a) { return _mm512_xor_pd(a.v, _mm512_set1_pd(-0.0)); }
  friend Mask8 operator>(Double8 a, Double8 b) { return {_mm512_cmp_pd_mask(a.v, b.v, _CMP_GT_OQ)}; }
  friend Mask8 operator!=(Double8 a, Double8 b) { return {_mm512_cmp_pd_mask(a.v, b.v, _CMP_NEQ_UQ)}; }
  friend Double8 sqrt(Double8 a) { return _mm512_sqrt_pd(a.v); }
  friend Double8 fabs(Double8 a) { return _mm512_abs_pd(a.v); }
  friend Double8 select(Mask8 m, Double8 a, Double8 b) { return _mm512_mask_blend_pd(m.m, b.v, a.v); }

  // The lane moves of the contact loop (law_stage_lanes.hpp), one per kind of read or write.
  // base[index[l]] for each lane.
  [[gnu::always_inline]] static Double8 gather(const std::uint32_t* index, const double* base) {
    return load8(index, base);
  }
  // p[0..lanes), the idle lanes `fill`.
  [[gnu::always_inline]] static Double8 load_first(const double* p, std::size_t lanes, double fill) {
    return _mm512_mask_loadu_pd(_mm512_set1_pd(fill), static_cast<__mmask8>((1u << lanes) - 1u), p);
  }
  // at[l][axis] for each lane.
  [[gnu::always_inline]] static Double8 from_rows(const double* const* at, std::size_t axis) {
    return _mm512_setr_pd(at[0][axis], at[1][axis], at[2][axis], at[3][axis], at[4][axis], at[5][axis],
                          at[6][axis], at[7][axis]);
  }
  [[gnu::always_inline]] void store(double* out) const { _mm512_store_pd(out, v); }

  // The rows' columns of a group (the i of each pair), through a window of their slots.
  using Rows = SlotWindow;
};

}  // namespace dem
#endif
