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

template <Burst Kind>
void burst() {
  alignas(64) static double memory[8] = {1, 1, 1, 1, 1, 1, 1, 1};
  if constexpr (Kind == Burst::xmm_fma) {
    __m128d a = _mm_set1_pd(1.0), b = a, c = a, d = a;
    const __m128d m = _mm_set1_pd(0.999999), k = _mm_set1_pd(1e-7);
    for (long i = 0; i < k_burst_iterations; ++i) {
      a = _mm_fmadd_pd(a, m, k), b = _mm_fmadd_pd(b, m, k), c = _mm_fmadd_pd(c, m, k), d = _mm_fmadd_pd(d, m, k);
      asm volatile("" : "+v"(a), "+v"(b), "+v"(c), "+v"(d));
    }
  } else if constexpr (Kind == Burst::ymm_fma) {
    __m256d a = _mm256_set1_pd(1.0), b = a, c = a, d = a;
    const __m256d m = _mm256_set1_pd(0.999999), k = _mm256_set1_pd(1e-7);
    for (long i = 0; i < k_burst_iterations; ++i) {
      a = _mm256_fmadd_pd(a, m, k), b = _mm256_fmadd_pd(b, m, k), c = _mm256_fmadd_pd(c, m, k), d = _mm256_fmadd_pd(d, m, k);
      asm volatile("" : "+v"(a), "+v"(b), "+v"(c), "+v"(d));
    }
  } else if constexpr (Kind == Burst::zmm_load) {
    for (long i = 0; i < k_burst_iterations; ++i) {
      __m512d a = _mm512_load_pd(memory);
      asm volatile("" : "+v"(a));
    }
  } else if constexpr (Kind == Burst::zmm_fma) {
    __m512d a = _mm512_set1_pd(1.0), b = a, c = a, d = a;
    const __m512d m = _mm512_set1_pd(0.999999), k = _mm512_set1_pd(1e-7);
    for (long i = 0; i < k_burst_iterations; ++i) {
      a = _mm512_fmadd_pd(a, m, k), b = _mm512_fmadd_pd(b, m, k), c = _mm512_fmadd_pd(c, m, k), d = _mm512_fmadd_pd(d, m, k);
      asm volatile("" : "+v"(a), "+v"(b), "+v"(c), "+v"(d));
    }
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

BENCHMARK_MAIN();
