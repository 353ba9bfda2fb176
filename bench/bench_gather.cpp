// The eight-lane column read of the force loop (kernel/simd_double8.hpp) two ways: the AVX-512
// gather instruction, and eight scalar loads paired into one vector (load8, what the kernel
// uses). Three columns read at the same random slots, as the touch scan reads x, y, z of its
// partners; the span is how many slots the indices cover: 2 000 stay in L1, 30 000 in L2,
// 300 000 not. Single-threaded.
#include <benchmark/benchmark.h>

#include <cstdint>
#include <random>
#include <vector>

#include "kernel/simd_double8.hpp"

#ifdef DEM_SIMD_DOUBLE8
namespace {

struct ThreeColumns {
  std::vector<double> x, y, z;
  std::vector<std::uint32_t> index;
  explicit ThreeColumns(std::size_t span) : x(span, 1.0), y(span, 2.0), z(span, 3.0), index(1 << 16) {
    std::mt19937 random(7);
    for (std::uint32_t& i : index) i = static_cast<std::uint32_t>(random() % span);
  }
};

template <bool HardwareGather>
void BM_Gather8(benchmark::State& state) {
  const ThreeColumns data(static_cast<std::size_t>(state.range(0)));
  for (auto _ : state) {
    __m512d sx = _mm512_setzero_pd(), sy = sx, sz = sx;
    for (std::size_t k = 0; k < data.index.size(); k += 8) {
      const std::uint32_t* at = data.index.data() + k;
      if constexpr (HardwareGather) {
        const __m256i lanes = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(at));
        const __m512d zero = _mm512_setzero_pd();
        sx = _mm512_add_pd(sx, _mm512_mask_i32gather_pd(zero, 0xff, lanes, data.x.data(), 8));
        sy = _mm512_add_pd(sy, _mm512_mask_i32gather_pd(zero, 0xff, lanes, data.y.data(), 8));
        sz = _mm512_add_pd(sz, _mm512_mask_i32gather_pd(zero, 0xff, lanes, data.z.data(), 8));
      } else {
        sx = _mm512_add_pd(sx, dem::load8(at, data.x.data()));
        sy = _mm512_add_pd(sy, dem::load8(at, data.y.data()));
        sz = _mm512_add_pd(sz, dem::load8(at, data.z.data()));
      }
    }
    benchmark::DoNotOptimize(sx);
    benchmark::DoNotOptimize(sy);
    benchmark::DoNotOptimize(sz);
  }
  // one group: eight slots, three columns read
  state.counters["groups_per_s"] =
      benchmark::Counter(static_cast<double>(data.index.size() / 8), benchmark::Counter::kIsIterationInvariantRate);
}

BENCHMARK_TEMPLATE(BM_Gather8, true)->Name("BM_Gather8/hardware")->Arg(2000)->Arg(30000)->Arg(300000);
BENCHMARK_TEMPLATE(BM_Gather8, false)->Name("BM_Gather8/load8")->Arg(2000)->Arg(30000)->Arg(300000);

}  // namespace
#endif

// main() in support/bench_main.cpp adds the build's context to every result.
