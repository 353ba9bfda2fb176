// The fast kernel on LAMMPS's benchmark state data.chute (32 000 spheres, 912 frozen): forces and
// torques equal the O(N^2) reference before and after rebuilds and reorders, no frozen-frozen pair
// is listed, and a sphere thrown far above the surface costs no grid memory.
// data.chute is read from the shared reference folder beside the repository.
#include <doctest/doctest.h>

#include <cmath>
#include <filesystem>

#include "kernel/simulation.hpp"
#include "tests/support/brute_force.hpp"
#include "tools/lammps_data.hpp"

using namespace dem;

namespace {

std::string data_chute() {
  return (std::filesystem::path(DEM_SOURCE_DIR) / ".." / "shared" / "reference" / "lammps-chute" / "data.chute").string();
}

SimulationSettings in_hooke(ForceShape shape) {
  SimulationSettings s;
  s.contact.parametrization = Parametrization::lammps;
  s.contact.shape = shape;
  s.contact.k_n = 2e5;
  s.contact.k_t = 2.0 / 7.0 * 2e5;
  s.contact.damping_n = 50.0;
  s.contact.mu = 0.5;
  s.body_force = BodyForce::chute(26.0);
  s.dt = 1e-4;
  return s;
}

double max_relative_difference(Simulation<3>& sim) {
  sim.refresh_forces();
  const auto& p = sim.particles();
  double worst = 0.0, scale = 0.0;
  visit_contact_law(sim.settings().contact, [&](const auto& law) {
    const test::ReferenceForces ref = test::brute_force_forces<3>(p, sim.box(), law, sim.settings().body_force,
                                                                  test::history_by_id(p, sim.contacts()));
    for (std::size_t i = 0; i < p.size(); ++i) {
      const Vec3 f = ref.force.at(p.id[i].value), t = ref.torque.at(p.id[i].value);
      scale = std::max({scale, norm(f), norm(t)});
      worst = std::max(worst, norm(Vec3{p.force_x[i], p.force_y[i], p.force_z[i]} - f));
      worst = std::max(worst, norm(Vec3{p.torque_x[i], p.torque_y[i], p.torque_z[i]} - t));
    }
  });
  return worst / scale;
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
    CHECK(max_relative_difference(sim) < 1e-12);
    sim.run(120);
    CHECK(sim.neighbors().builds() >= 3);
    CHECK(sim.neighbors().reorders() >= 3);
    CHECK(sim.neighbors().lost_history() == 0);
    CHECK(sim.contacts().touching_count() > 10000);
    const double diff = max_relative_difference(sim);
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
  CHECK(max_relative_difference(sim) < 1e-12);
}
