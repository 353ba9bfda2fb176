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

namespace dem {

// All-lane gather of base[index[l]]. Written as a masked gather into zeros because GCC 12's
// unmasked _mm512_i32gather_pd starts from an "undefined" register that -Wmaybe-uninitialized
// reports in every caller.
inline __m512d gather8(__m256i index, const double* base) {
  return _mm512_mask_i32gather_pd(_mm512_setzero_pd(), static_cast<__mmask8>(0xff), index, base, 8);
}

struct Mask8 {
  __mmask8 m;
  friend Mask8 operator&(Mask8 a, Mask8 b) { return {static_cast<__mmask8>(a.m & b.m)}; }
};

struct Double8 {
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
};

}  // namespace dem
#endif
