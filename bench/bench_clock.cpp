// The core's clock right after a burst of vector work, by instruction class. Some x86 cores
// (Intel Skylake-SP among them) lower their clock for a while after wide or heavy vector
// instructions; a kernel that runs such instructions throughout runs at that lower clock, while
// scalar code (Debian's LAMMPS build) keeps the full one. Each iteration runs a burst of one class,
// then a chain of dependent integer adds (one per cycle on every x86 core we know) whose timed rate
// is the clock the burst left. Counter GHz: adds per second of the median chain / 1e9.
// Single-threaded.
//   none      no burst: the undisturbed clock
//   xmm_fma   128-bit fused multiply-adds, four independent chains
//   ymm_fma   256-bit, the same
//   zmm_load  512-bit loads only (no arithmetic)
//   zmm_fma   512-bit fused multiply-adds, the kernel's Double8 arithmetic
#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "kernel/simd_double8.hpp"

#ifdef DEM_SIMD_DOUBLE8
namespace {

enum class Burst { none, xmm_fma, ymm_fma, zmm_load, zmm_fma };

constexpr long k_burst_iterations = 20000;  // tens of microseconds of vector work
constexpr long k_chain_blocks = 20000;      // eight adds each: 160 000 cycles, under a millisecond

inline __m128d fused_multiply_add(__m128d a, __m128d m, __m128d k) { return _mm_fmadd_pd(a, m, k); }
inline __m256d fused_multiply_add(__m256d a, __m256d m, __m256d k) { return _mm256_fmadd_pd(a, m, k); }
inline __m512d fused_multiply_add(__m512d a, __m512d m, __m512d k) { return _mm512_fmadd_pd(a, m, k); }

// Four independent chains of fused multiply-adds of one width; one, m and k are that width's
// broadcasts of 1, 0.999999 and 1e-7.
template <class Vector>
void fma_burst(Vector one, Vector m, Vector k) {
  Vector a = one, b = one, c = one, d = one;
  for (long i = 0; i < k_burst_iterations; ++i) {
    a = fused_multiply_add(a, m, k), b = fused_multiply_add(b, m, k);
    c = fused_multiply_add(c, m, k), d = fused_multiply_add(d, m, k);
    asm volatile("" : "+v"(a), "+v"(b), "+v"(c), "+v"(d));
  }
}

template <Burst Kind>
void burst() {
  alignas(64) static double memory[8] = {1, 1, 1, 1, 1, 1, 1, 1};
  if constexpr (Kind == Burst::xmm_fma) {
    fma_burst(_mm_set1_pd(1.0), _mm_set1_pd(0.999999), _mm_set1_pd(1e-7));
  } else if constexpr (Kind == Burst::ymm_fma) {
    fma_burst(_mm256_set1_pd(1.0), _mm256_set1_pd(0.999999), _mm256_set1_pd(1e-7));
  } else if constexpr (Kind == Burst::zmm_load) {
    for (long i = 0; i < k_burst_iterations; ++i) {
      __m512d a = _mm512_load_pd(memory);
      asm volatile("" : "+v"(a));
    }
  } else if constexpr (Kind == Burst::zmm_fma) {
    fma_burst(_mm512_set1_pd(1.0), _mm512_set1_pd(0.999999), _mm512_set1_pd(1e-7));
  }
}

// The median chain of a repetition, not the mean: on a VM a descheduled vCPU stretches a few
// chains many times over.
template <Burst Kind>
void BM_ClockAfter(benchmark::State& state) {
  std::vector<double> chain_seconds;
  std::uint64_t x = 0;
  for (auto _ : state) {
    burst<Kind>();
    const auto began = std::chrono::steady_clock::now();
    for (long i = 0; i < k_chain_blocks; ++i)
      asm volatile("add $1, %0\n\tadd $1, %0\n\tadd $1, %0\n\tadd $1, %0\n\tadd $1, %0\n\tadd $1, %0\n\tadd $1, %0\n\tadd $1, %0"
                   : "+r"(x));
    chain_seconds.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - began).count());
  }
  benchmark::DoNotOptimize(x);
  const auto middle = chain_seconds.begin() + static_cast<std::ptrdiff_t>(chain_seconds.size() / 2);
  std::nth_element(chain_seconds.begin(), middle, chain_seconds.end());
  state.counters["GHz"] = 8.0 * static_cast<double>(k_chain_blocks) / *middle * 1e-9;
}

BENCHMARK_TEMPLATE(BM_ClockAfter, Burst::none)->Name("BM_ClockAfter/none");
BENCHMARK_TEMPLATE(BM_ClockAfter, Burst::xmm_fma)->Name("BM_ClockAfter/xmm_fma");
BENCHMARK_TEMPLATE(BM_ClockAfter, Burst::ymm_fma)->Name("BM_ClockAfter/ymm_fma");
BENCHMARK_TEMPLATE(BM_ClockAfter, Burst::zmm_load)->Name("BM_ClockAfter/zmm_load");
BENCHMARK_TEMPLATE(BM_ClockAfter, Burst::zmm_fma)->Name("BM_ClockAfter/zmm_fma");

}  // namespace
#endif

// main() in support/bench_main.cpp adds the build's context to every result.
