// Four doubles in an AVX2 register, the lane type of the contact loop on x86 machines without
// AVX-512 (where simd_double8.hpp's Double8 is used instead). The same operations as Double8, and
// the same promise: every operation is the IEEE operation of its scalar twin, lane by lane, and
// lanes never mix, so a contact's result does not depend on its lane or on its neighbours (the
// compiler may fuse a multiply and an add, as it may in scalar code, so vector and scalar results
// can differ in the last bit).
#pragma once

#if defined(__AVX2__) && defined(__FMA__) && !(defined(__AVX512F__) && defined(__AVX512VL__) && defined(__AVX512BW__))
#define DEM_SIMD_DOUBLE4 1
#include <immintrin.h>

#include <cstddef>
#include <cstdint>

namespace dem {

// Four doubles base[index[l]] by four scalar loads paired into one vector, as load8 does for
// Double8 (AVX2's gather instruction has not been measured against it).
[[gnu::always_inline]] inline __m256d load4(const std::uint32_t* index, const double* base) {
  const __m128d a = _mm_loadh_pd(_mm_load_sd(base + index[0]), base + index[1]);
  const __m128d b = _mm_loadh_pd(_mm_load_sd(base + index[2]), base + index[3]);
  return _mm256_insertf128_pd(_mm256_castpd128_pd256(a), b, 1);
}

// All ones in the first `lanes` 64-bit lanes (lanes <= 4): the mask of a short last group.
[[gnu::always_inline]] inline __m256i first_lanes4(std::size_t lanes) {
  return _mm256_cmpgt_epi64(_mm256_set1_epi64x(static_cast<long long>(lanes)), _mm256_setr_epi64x(0, 1, 2, 3));
}

// The rows of a group of four (the i of its pairs: in slot order, the idle lanes repeating
// index[0]), read as Double8's SlotWindow reads eight: where they span fewer than four slots, one
// masked load (which reads no slot past the last index) and a permute per column instead of four
// loads. Same values, so the same bits as four loads. In a dense pack the touch scan's groups of
// four pairs mostly name fewer than four rows.
class SlotWindow4 {
 public:
  SlotWindow4(const std::uint32_t* index, std::size_t count)
      : index_(index), first_(index[0]), span_(index[count - 1] - first_) {
    const __m128i lane = _mm_sub_epi32(_mm_loadu_si128(reinterpret_cast<const __m128i*>(index)),
                                       _mm_set1_epi32(static_cast<int>(first_)));
    // Lane l takes the window's double lane[l]: its 32-bit halves 2 lane[l] and 2 lane[l] + 1.
    const __m256i low_half = _mm256_slli_epi64(_mm256_cvtepu32_epi64(lane), 1);
    halves_ = _mm256_or_si256(low_half, _mm256_slli_epi64(_mm256_add_epi64(low_half, _mm256_set1_epi64x(1)), 32));
    live_ = first_lanes4(span_ < 4 ? span_ + 1 : 4);
  }
  [[gnu::always_inline]] __m256d load(const double* base) const {
    if (span_ >= 4) return load4(index_, base);
    const __m256d window = _mm256_maskload_pd(base + first_, live_);
    return _mm256_castps_pd(_mm256_permutevar8x32_ps(_mm256_castpd_ps(window), halves_));
  }

 private:
  const std::uint32_t* index_;
  std::uint32_t first_, span_;
  __m256i halves_, live_;
};

struct Mask4 {
  __m256d m;  // all ones or all zeros per lane, as the compare instructions leave it
  friend Mask4 operator&(Mask4 a, Mask4 b) { return {_mm256_and_pd(a.m, b.m)}; }
};

struct Double4 {
  static constexpr std::size_t k_width = 4;
  __m256d v;
  Double4() : v(_mm256_setzero_pd()) {}
  Double4(__m256d x) : v(x) {}
  Double4(double x) : v(_mm256_set1_pd(x)) {}  // NOLINT: broadcast, so constants mix with lanes

  friend Double4 operator+(Double4 a, Double4 b) { return _mm256_add_pd(a.v, b.v); }
  friend Double4 operator-(Double4 a, Double4 b) { return _mm256_sub_pd(a.v, b.v); }
  friend Double4 operator*(Double4 a, Double4 b) { return _mm256_mul_pd(a.v, b.v); }
  friend Double4 operator/(Double4 a, Double4 b) { return _mm256_div_pd(a.v, b.v); }
  friend Double4 operator-(Double4 a) { return _mm256_xor_pd(a.v, _mm256_set1_pd(-0.0)); }
  friend Mask4 operator>(Double4 a, Double4 b) { return {_mm256_cmp_pd(a.v, b.v, _CMP_GT_OQ)}; }
  friend Mask4 operator!=(Double4 a, Double4 b) { return {_mm256_cmp_pd(a.v, b.v, _CMP_NEQ_UQ)}; }
  friend Double4 sqrt(Double4 a) { return _mm256_sqrt_pd(a.v); }
  friend Double4 fabs(Double4 a) { return _mm256_andnot_pd(_mm256_set1_pd(-0.0), a.v); }
  friend Double4 select(Mask4 m, Double4 a, Double4 b) { return _mm256_blendv_pd(b.v, a.v, m.m); }

  // The lane moves of the contact loop (law_stage_lanes.hpp), one per kind of read or write.
  // base[index[l]] for each lane.
  [[gnu::always_inline]] static Double4 gather(const std::uint32_t* index, const double* base) {
    return load4(index, base);
  }
  // p[0..lanes), the idle lanes `fill`.
  [[gnu::always_inline]] static Double4 load_first(const double* p, std::size_t lanes, double fill) {
    if (lanes == k_width) return _mm256_loadu_pd(p);
    const __m256i live = first_lanes4(lanes);
    return _mm256_blendv_pd(_mm256_set1_pd(fill), _mm256_maskload_pd(p, live), _mm256_castsi256_pd(live));
  }
  // at[l][axis] for each lane.
  [[gnu::always_inline]] static Double4 from_rows(const double* const* at, std::size_t axis) {
    return _mm256_setr_pd(at[0][axis], at[1][axis], at[2][axis], at[3][axis]);
  }
  [[gnu::always_inline]] void store(double* out) const { _mm256_store_pd(out, v); }

  using Rows = SlotWindow4;
};

}  // namespace dem
#endif
