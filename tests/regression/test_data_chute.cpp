// The fast kernel on LAMMPS's benchmark state data.chute (32 000 spheres, 912 frozen): forces and
// torques equal the O(N^2) reference before and after rebuilds and reorders, no frozen-frozen pair
// is listed, and a sphere thrown far above the surface costs no grid memory.
// data.chute is read from the shared reference folder beside the repository.
#include <doctest/doctest.h>

#include <cmath>
#include <filesystem>

#include "io/lammps_data.hpp"
#include "kernel/simulation.hpp"
#include "tests/support/brute_force.hpp"

using namespace dem;

namespace {

std::string data_chute() {
  return (std::filesystem::path(DEM_SOURCE_DIR) / ".." / "shared" / "reference" / "lammps-chute" / "data.chute").string();
}

SimulationSettings in_hooke(ForceShape shape) {
  SimulationSettings s;
  s.contact = contact_preset(shape == ForceShape::linear ? "lammps-chute-hooke" : "lammps-chute-hertz");
  s.body_force = BodyForce::chute(26.0);
  s.dt = 1e-4;
  return s;
}

}  // namespace

TEST_CASE("kernel forces on data.chute equal the brute-force reference, before and after rebuilds") {
  if (!std::filesystem::exists(data_chute())) {
    MESSAGE("data.chute not found at " << data_chute() << ": skipped");
    return;
  }
  for (ForceShape shape : {ForceShape::linear, ForceShape::hertz}) {
    LammpsData data = read_lammps_data(data_chute(), 2);
    Simulation<3> sim(std::move(data.particles), data.box, in_hooke(shape));
    CHECK(test::kernel_vs_reference_difference(sim) < 1e-12);
    sim.run(120);
    CHECK(sim.neighbors().builds() >= 3);
    CHECK(sim.neighbors().reorders() >= 3);
    CHECK(sim.neighbors().lost_history() == 0);
    CHECK(sim.contacts().touching_count() > 10000);
    const double diff = test::kernel_vs_reference_difference(sim);
    MESSAGE("shape " << static_cast<int>(shape) << ": relative difference after 120 steps " << diff);
    CHECK(diff < 1e-12);
    const auto& t = sim.contacts();
    std::size_t frozen_pairs = 0;
    for (std::size_t c = 0; c < t.size(); ++c) frozen_pairs += sim.particles().frozen[t.pair_i[c]] && sim.particles().frozen[t.pair_j[c]];
    CHECK(frozen_pairs == 0);
  }
}

TEST_CASE("a sphere thrown far above the surface neither grows the grid nor breaks the forces") {
  if (!std::filesystem::exists(data_chute())) return;
  LammpsData data = read_lammps_data(data_chute(), 2);
  const std::size_t n = data.particles.size();
  // Throw the last flowing sphere a million diameters up.
  data.particles.pos_z[n - 1] = 1e6;
  data.particles.vel_z[n - 1] = 100.0;
  Simulation<3> sim(std::move(data.particles), data.box, in_hooke(ForceShape::linear));
  sim.run(20);
  CHECK(sim.neighbors().uses_grid());
  // The grid holds at most ~2 cells per particle, whatever the z spread.
  const double per_particle = static_cast<double>(sim.memory().neighbors) / static_cast<double>(n);
  MESSAGE("neighbour state bytes per particle with a sphere at z = 1e6: " << per_particle);
  CHECK(per_particle < 64.0);
  CHECK(test::kernel_vs_reference_difference(sim) < 1e-12);
}
