// The main() of the Google Benchmark binaries: BENCHMARK_MAIN's steps, after adding to every
// result's context block what a later reader needs to compare it with another: the commit and
// whether the work tree was dirty when it was built, the compiler and its flags, the OpenMP
// thread count, and the CPU model (Google Benchmark itself records the CPU count, clock and caches).
#include <benchmark/benchmark.h>

#include <fstream>
#include <string>

#ifdef _OPENMP
#include <omp.h>
#endif

#include "bench_build_info.hpp"
#include "dem_git_info.hpp"

namespace {

std::string cpu_model() {
  std::ifstream cpuinfo("/proc/cpuinfo");
  for (std::string line; std::getline(cpuinfo, line);) {
    if (line.rfind("model name", 0) == 0) {
      const auto colon = line.find(':');
      if (colon != std::string::npos) return line.substr(line.find_first_not_of(' ', colon + 1));
    }
  }
  return "unknown";
}

bool cpu_has_flag(const std::string& flag) {
  std::ifstream cpuinfo("/proc/cpuinfo");
  for (std::string line; std::getline(cpuinfo, line);) {
    if (line.rfind("flags", 0) == 0) return (line + " ").find(" " + flag + " ") != std::string::npos;
  }
  return false;
}

int omp_threads() {
#ifdef _OPENMP
  return omp_get_max_threads();
#else
  return 1;
#endif
}

}  // namespace

int main(int argc, char** argv) {
  benchmark::AddCustomContext("git_commit", DEM_GIT_COMMIT);
  benchmark::AddCustomContext("git_dirty", DEM_GIT_DIRTY ? "true" : "false");
  benchmark::AddCustomContext("compiler", DEM_BENCH_COMPILER);
  benchmark::AddCustomContext("cxx_flags", DEM_BENCH_CXX_FLAGS);
  benchmark::AddCustomContext("omp_threads", std::to_string(omp_threads()));
  benchmark::AddCustomContext("cpu_model", cpu_model());
  benchmark::AddCustomContext("cpu_avx512f", cpu_has_flag("avx512f") ? "true" : "false");
#if DEM_BENCH_SLOWDOWN > 0
  benchmark::AddCustomContext("test_slowdown_percent", std::to_string(DEM_BENCH_SLOWDOWN));
#endif
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
