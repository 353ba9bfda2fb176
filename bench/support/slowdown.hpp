// Test only: a build configured with -DDEM_BENCH_SLOWDOWN=P (percent) makes every timed benchmark
// iteration P % longer by a busy wait after its work, so that bench/regress.sh can be shown to
// report a slower build. The wait is in the benchmark loop, never in the kernel; without the
// option the scope is empty and compiles to nothing.
#pragma once

#include <chrono>

#ifndef DEM_BENCH_SLOWDOWN
#define DEM_BENCH_SLOWDOWN 0
#endif

namespace dem::bench {

#if DEM_BENCH_SLOWDOWN > 0
class SlowdownScope {
 public:
  SlowdownScope() : start_(std::chrono::steady_clock::now()) {}
  ~SlowdownScope() {
    const auto worked = std::chrono::steady_clock::now() - start_;
    const auto until = start_ + worked + worked * DEM_BENCH_SLOWDOWN / 100;
    while (std::chrono::steady_clock::now() < until) {
    }
  }
  SlowdownScope(const SlowdownScope&) = delete;
  SlowdownScope& operator=(const SlowdownScope&) = delete;

 private:
  std::chrono::steady_clock::time_point start_;
};
#else
struct SlowdownScope {};
#endif

}  // namespace dem::bench
