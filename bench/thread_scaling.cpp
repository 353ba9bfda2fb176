// How much faster 2 threads step data.chute than 1, measured so that a shared, drifting host
// cancels out: one simulation alternates between 1 and 2 OpenMP threads every round of a few
// steps (the order flipped each round), and the ratio is taken round by round, each pair of
// neighbouring intervals seeing the same host state. Prints the median rate at each thread
// count and the median with quartiles of the per-round speed-up.
//
// Usage: thread_scaling [hooke|hertz] [copies: 1 | 8 | 30] [rounds] [steps per round]
// Each switch of the thread count re-cuts the pair list into chunks (partition_chunks), which the
// rounds include. It prints one line and records nothing else (no JSON, no commit): it answers a
// question on one build, and bench/regress.sh compares builds.
#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "bench/support/chute_scene.hpp"

namespace {

double quantile(std::vector<double> x, double q) {
  std::sort(x.begin(), x.end());
  return x[static_cast<std::size_t>(q * static_cast<double>(x.size() - 1) + 0.5)];
}

}  // namespace

int main(int argc, char** argv) {
  const std::string law = argc > 1 ? argv[1] : "hooke";
  const int copies = argc > 2 ? std::atoi(argv[2]) : 1;
  const int rounds = argc > 3 ? std::atoi(argv[3]) : 100;
  const int steps = argc > 4 ? std::atoi(argv[4]) : 40;
  if ((law != "hooke" && law != "hertz") || (copies != 1 && copies != 8 && copies != 30) || rounds < 1 || steps < 1) {
    std::fprintf(stderr, "usage: thread_scaling [hooke|hertz] [copies: 1 | 8 | 30] [rounds >= 1] [steps per round >= 1]\n");
    return 2;
  }
  const auto sim = dem::bench::chute_simulation(copies, law == "hooke" ? dem::ForceShape::linear : dem::ForceShape::hertz,
                                                dem::ForceAccumulation::scatter, true);
  const double atom_steps = static_cast<double>(sim->particles().size()) * steps;
  std::vector<double> rate[2], speedup;
  for (int r = 0; r < rounds; ++r) {
    double seconds[2];  // by threads - 1
    for (int k = 0; k < 2; ++k) {
      const int threads = (r % 2 == 0) == (k == 0) ? 1 : 2;  // 1 then 2, then 2 then 1
      omp_set_num_threads(threads);
      const auto began = std::chrono::steady_clock::now();
      sim->run(static_cast<std::uint64_t>(steps));
      seconds[threads - 1] = std::chrono::duration<double>(std::chrono::steady_clock::now() - began).count();
      rate[threads - 1].push_back(atom_steps / seconds[threads - 1]);
    }
    speedup.push_back(seconds[0] / seconds[1]);
  }
  std::printf("data.chute x%d, %s, flow frame, %d rounds of %d steps: 1 thread %.1f M, 2 threads %.1f M atom-steps/s "
              "(medians); 2 threads / 1 thread: median %.3f, quartiles %.3f-%.3f\n",
              copies, law.c_str(), rounds, steps, quantile(rate[0], 0.5) / 1e6, quantile(rate[1], 0.5) / 1e6,
              quantile(speedup, 0.5), quantile(speedup, 0.25), quantile(speedup, 0.75));
}
