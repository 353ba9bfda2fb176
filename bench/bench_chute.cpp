// The chute macro benchmark: whole time steps on LAMMPS's benchmark state data.chute (32 000
// spheres, steady flow at 26 degrees) with the parameters of its in.hooke, Hooke and Hertz, as
// is and replicated in x and y (2 x 4: 256 000; 5 x 6: 960 000 spheres). The data file is found
// beside the repository (../shared/reference/lammps-chute/data.chute) or at $DEM_CHUTE_DATA.
// Counters: atom_steps_per_s, pairs per atom, bytes per particle, steps per neighbour build. The *_gather variants run
// the same steps in gather mode (ForceAccumulation::gather: the same bits for any thread count);
// the *_flow variants with the rebuild test in the mean flow's frame (NeighborSettings::flow_frame).
#include <benchmark/benchmark.h>

#include <memory>

#include "bench/support/chute_scene.hpp"
#include "bench/support/slowdown.hpp"

namespace {

using namespace dem;

void BM_ChuteStep(benchmark::State& state, ForceShape shape, ForceAccumulation accumulation, bool flow_frame = false) {
  const std::unique_ptr<Simulation<3>> simulation =
      bench::chute_simulation(static_cast<int>(state.range(0)), shape, accumulation, flow_frame);
  Simulation<3>& sim = *simulation;
  const std::uint64_t steps_per_iteration = 10;
  const std::size_t builds_before = sim.neighbors().builds();
  for (auto _ : state) {
    [[maybe_unused]] const bench::SlowdownScope slowdown;
    sim.run(steps_per_iteration);
  }
  const std::size_t builds = sim.neighbors().builds() - builds_before;
  const double n = static_cast<double>(sim.particles().size());
  state.counters["atoms"] = n;
  state.counters["atom_steps_per_s"] = benchmark::Counter(n * steps_per_iteration, benchmark::Counter::kIsIterationInvariantRate);
  state.counters["pairs_per_atom"] = static_cast<double>(sim.contacts().size()) / n;
  state.counters["bytes/particle"] = static_cast<double>(sim.bytes()) / n;
  state.counters["steps/build"] =
      builds > 0 ? static_cast<double>(state.iterations() * steps_per_iteration) / static_cast<double>(builds) : 0.0;
}

}  // namespace

BENCHMARK_CAPTURE(BM_ChuteStep, hooke, dem::ForceShape::linear, dem::ForceAccumulation::scatter)
    ->Arg(1)->Arg(8)->Arg(30)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_ChuteStep, hertz, dem::ForceShape::hertz, dem::ForceAccumulation::scatter)
    ->Arg(1)->Arg(8)->Arg(30)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_ChuteStep, hooke_flow, dem::ForceShape::linear, dem::ForceAccumulation::scatter, true)
    ->Arg(1)->Arg(8)->Arg(30)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_ChuteStep, hertz_flow, dem::ForceShape::hertz, dem::ForceAccumulation::scatter, true)
    ->Arg(1)->Arg(8)->Arg(30)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_ChuteStep, hooke_gather, dem::ForceShape::linear, dem::ForceAccumulation::gather)
    ->Arg(1)->Arg(8)->Arg(30)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_ChuteStep, hertz_gather, dem::ForceShape::hertz, dem::ForceAccumulation::gather)
    ->Arg(1)->Arg(8)->Arg(30)->Unit(benchmark::kMillisecond)->UseRealTime();
// main() in support/bench_main.cpp adds the build's context to every result.
