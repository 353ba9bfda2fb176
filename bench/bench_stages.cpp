// One Google Benchmark per stage of the step, on dense jittered-lattice packings (fixed seed) of
// N = 8k, 32k, 256k, 1M spheres, Hooke and Hertz (LAMMPS chute parameters). Thread count comes
// from OMP_NUM_THREADS; bench/run_benchmarks.sh runs 1 and 2 and writes JSON.
// Counters, named for what they count: atom_steps_per_s (whole steps), pairs_per_s (listed pairs
// of a force evaluation), atoms_per_s (the per-atom stages), pairs_per_atom, bytes/particle.
#include <benchmark/benchmark.h>

#include <cmath>

#include "bench/support/slowdown.hpp"
#include "kernel/simulation.hpp"
#include "scenes/packings.hpp"

namespace {

using namespace dem;

// A dense packing of about n spheres: lattice 2:1:(n/200)^(1/3) aspect like the chute, spacing 1.02.
Simulation<3> dense_box(std::int64_t n, ForceShape shape) {
  const int nz = static_cast<int>(std::cbrt(static_cast<double>(n) / 8.0));
  const int ny = nz * 2 / 2 > 0 ? nz : 1;
  const int nx = static_cast<int>(n / (static_cast<std::int64_t>(ny) * nz));
  SimulationSettings s;
  s.contact = contact_preset(shape == ForceShape::linear ? "lammps-chute-hooke" : "lammps-chute-hertz");
  s.body_force = BodyForce::chute(26.0);
  s.dt = 1e-4;
  auto p = scenes::jittered_lattice<3>(nx, ny, nz, 1.0, 0.03, true, 42);
  for (std::size_t i = 0; i < p.size(); ++i) {
    p.vel_x[i] *= 0.3;
    p.vel_y[i] *= 0.3;
    p.vel_z[i] *= 0.3;
  }
  return Simulation<3>(std::move(p), PeriodicBox(nx * 1.0, ny * 1.0), s);
}

// rate_name: what one iteration's `per_iteration` items are, e.g. "pairs_per_s".
void set_counters(benchmark::State& state, const Simulation<3>& sim, const char* rate_name, double per_iteration) {
  const double n = static_cast<double>(sim.particles().size());
  state.counters["atoms"] = n;
  state.counters[rate_name] = benchmark::Counter(per_iteration, benchmark::Counter::kIsIterationInvariantRate);
  state.counters["pairs_per_atom"] = static_cast<double>(sim.contacts().size()) / n;
  state.counters["bytes/particle"] = static_cast<double>(sim.bytes()) / n;
}

void BM_FullStep(benchmark::State& state, ForceShape shape) {
  Simulation<3> sim = dense_box(state.range(0), shape);
  sim.run(200);  // past the start-up transient
  for (auto _ : state) {
    [[maybe_unused]] const bench::SlowdownScope slowdown;
    sim.run(1);
  }
  set_counters(state, sim, "atom_steps_per_s", static_cast<double>(sim.particles().size()));
}

void BM_ForceLoop(benchmark::State& state, ForceShape shape) {
  Simulation<3> sim = dense_box(state.range(0), shape);
  sim.run(200);
  for (auto _ : state) {
    [[maybe_unused]] const bench::SlowdownScope slowdown;
    sim.refresh_forces();
  }
  set_counters(state, sim, "pairs_per_s", static_cast<double>(sim.contacts().size()));
}

void BM_PairTableRebuild(benchmark::State& state) {
  Simulation<3> sim = dense_box(state.range(0), ForceShape::linear);
  for (auto _ : state) {
    [[maybe_unused]] const bench::SlowdownScope slowdown;
    sim.rebuild_neighbors();
  }
  set_counters(state, sim, "atoms_per_s", static_cast<double>(sim.particles().size()));
}

// in_flow_frame: the rebuild test measured in the frame of the mean flow (what chute runs use):
// the sweep then also subtracts each slot's carry t u(z_ref), as NeighborList stores it.
void BM_Integration(benchmark::State& state, bool in_flow_frame) {
  Simulation<3> sim = dense_box(state.range(0), ForceShape::linear);
  auto& p = sim.particles();
  for (std::size_t i = 0; i < p.size(); ++i) p.vel_x[i] += 0.5 * p.pos_z[i];  // a shear flow to measure
  FlowProfile profile;
  profile.measure(p, 2.0);
  Column<float> carry_x(p.size()), carry_y(p.size());  // as NeighborList keeps them
  profile.fill_carries(sim.neighbors().ref_z().data(), p.size(), carry_x.data(), carry_y.data());
  DisplacementReference ref{sim.neighbors().ref_x(), sim.neighbors().ref_y(), sim.neighbors().ref_z()};
  if (in_flow_frame) ref.flow = FlowFrame{carry_x.data(), carry_y.data(), 1e-3};
  const BodyForce body = BodyForce::chute(26.0);
  for (auto _ : state) {
    [[maybe_unused]] const bench::SlowdownScope slowdown;
    double moved = 0.0;
#pragma omp parallel reduction(max : moved)
    moved = velocity_verlet_between_steps(p, split_range(p.size(), max_threads(), thread_id()), 1e-4, ref, body);
    benchmark::DoNotOptimize(moved);
  }
  set_counters(state, sim, "atoms_per_s", static_cast<double>(p.size()));
}

void BM_CellGrid(benchmark::State& state) {
  Simulation<3> sim = dense_box(state.range(0), ForceShape::linear);
  CellGrid<3> grid;
  for (auto _ : state) {
    [[maybe_unused]] const bench::SlowdownScope slowdown;
    benchmark::DoNotOptimize(grid.build(sim.particles(), sim.box(), 1.1));
  }
  set_counters(state, sim, "atoms_per_s", static_cast<double>(sim.particles().size()));
}

void BM_Reorder(benchmark::State& state) {
  Simulation<3> sim = dense_box(state.range(0), ForceShape::linear);
  // The slots are already in cell order after the setup build, so the grid keeps no slot list to
  // permute by (an empty permutation emptied every column and timed nothing): reverse the slots.
  const std::size_t n = sim.particles().size();
  std::vector<ParticleIndex> shuffle(n);
  for (std::size_t s = 0; s < n; ++s) shuffle[s] = static_cast<ParticleIndex>(n - 1 - s);
  Column<double> scratch;  // as the neighbour list lends it
  for (auto _ : state) {
    [[maybe_unused]] const bench::SlowdownScope slowdown;
    sim.particles().apply_permutation(shuffle, scratch);
  }
  set_counters(state, sim, "atoms_per_s", static_cast<double>(sim.particles().size()));
}

const std::vector<std::int64_t> k_sizes{8000, 32000, 256000, 1000000};

}  // namespace

BENCHMARK_CAPTURE(BM_FullStep, hooke, dem::ForceShape::linear)->ArgsProduct({k_sizes})->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_FullStep, hertz, dem::ForceShape::hertz)->ArgsProduct({k_sizes})->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_ForceLoop, hooke, dem::ForceShape::linear)->ArgsProduct({k_sizes})->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_ForceLoop, hertz, dem::ForceShape::hertz)->ArgsProduct({k_sizes})->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_PairTableRebuild)->ArgsProduct({k_sizes})->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_Integration, lab, false)->ArgsProduct({k_sizes})->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_Integration, flow, true)->ArgsProduct({k_sizes})->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_CellGrid)->ArgsProduct({k_sizes})->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_Reorder)->ArgsProduct({k_sizes})->Unit(benchmark::kMillisecond)->UseRealTime();
// main() in support/bench_main.cpp adds the build's context to every result.
