// Energy conservation of an undamped, frictionless dense packing: with tau_n = 0 and mu = 0 the
// contact force (Eqs. 1 and 5 without the dashpot) is conservative, so kinetic plus normal-spring
// energy is a constant of the motion, which velocity Verlet keeps up to bounded O(dt^2)
// fluctuations. Units: d = m = 1, no gravity.
//
// The scene is 500 spheres on a jittered FCC lattice compressed to a neighbour distance of
// 0.999 d, periodic in x and y and held in z between two frozen FCC planes, so it stays a dense
// packing. Open in z (as the kernel's box is) a compressed packing blows apart into a collisional
// gas within ~0.5 time units, and a simple-cubic lattice has no shear stiffness under central
// forces. In such a gas every contact edge costs a velocity-Verlet energy error of order
// (omega dt)^2 of the collision energy (the force is not smooth at delta = 0) and these errors
// random-walk: on a 10 x 10 x 5 jittered cubic lattice, open in z, the drift measured as below is
// 0.7e-6 to 1.1e-6 (linear) and 1.4e-6 (Hertz), and it falls about 4x per halving of dt, which is
// truncation, not a leak. In the confined packing the contacts persist, and the test asserts
// that they do.
#include <doctest/doctest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "kernel/energy.hpp"
#include "kernel/simulation.hpp"
#include "tests/support/brute_force.hpp"

using namespace dem;

namespace {

constexpr int k_cells = 5;                 // 5 x 5 x 5 FCC cells of 4 spheres: 500 mobile
constexpr double k_neighbour_distance = 0.999;  // 1e-3 d overlap per contact

struct Scene {
  ParticleColumns<3> particles;
  PeriodicBox box;
};

// The mobile (001) planes sit at z = a/2, a, ..., k_cells a (a the cubic cell edge), the frozen
// ones a/2 below and above, with the in-plane offsets FCC stacking gives them: the walls continue
// the lattice, so every sphere has its 12 neighbours.
Scene confined_fcc_packing() {
  const double a = k_neighbour_distance * std::sqrt(2.0);  // cubic cell edge
  std::mt19937_64 rng(20240611);
  std::uniform_real_distribution<double> jitter(-2e-4, 2e-4), velocity(-0.1, 0.1);
  constexpr double basis[4][3] = {{0.0, 0.0, 0.0}, {0.5, 0.5, 0.0}, {0.5, 0.0, 0.5}, {0.0, 0.5, 0.5}};
  Scene s{{}, PeriodicBox(k_cells * a, k_cells * a)};
  ParticleColumns<3>& p = s.particles;
  std::uint32_t next_id = 0;
  for (int k = 0; k < k_cells; ++k)
    for (int j = 0; j < k_cells; ++j)
      for (int i = 0; i < k_cells; ++i)
        for (const auto& b : basis) {
          const ParticleIndex m = p.add(ParticleId{next_id++}, (i + b[0] + 0.25) * a + jitter(rng),
                                        (j + b[1] + 0.25) * a + jitter(rng), (k + b[2] + 0.5) * a + jitter(rng), 1.0,
                                        1.0);
          p.vel_x[m] = velocity(rng);
          p.vel_y[m] = velocity(rng);
          p.vel_z[m] = velocity(rng);
        }
  // Bottom plane z = 0 continues the planes with offsets (1/2, 0), (0, 1/2); top plane
  // z = (k_cells + 1/2) a continues those with (0, 0), (1/2, 1/2).
  for (int wall = 0; wall < 2; ++wall)
    for (int j = 0; j < k_cells; ++j)
      for (int i = 0; i < k_cells; ++i)
        for (int q = 0; q < 2; ++q) {
          const double ox = q ? 0.5 : 0.0;
          const double oy = wall == 0 ? (q ? 0.0 : 0.5) : ox;
          const double z = wall == 0 ? 0.0 : (k_cells + 0.5) * a;
          p.freeze(p.add(ParticleId{next_id++}, (i + ox + 0.25) * a, (j + oy + 0.25) * a, z, 1.0, 1.0));
        }
  return s;
}

struct EnergyRecord {
  double relative_drift = 0.0;  // |mean of last 10% - mean of first 10%| / E(0)
  double max_relative_fluctuation = 0.0;
  double initial_energy = 0.0, kinetic_share_min = 1.0, kinetic_share_max = 0.0;
  std::size_t touching_min = 0, touching_max = 0;
  double seconds = 0.0;
};

EnergyRecord run_energy_check(ForceShape shape) {
  ContactModel model;
  model.shape = shape;
  model.k_n = 2e5;
  model.damping_n = 0.0;
  model.mu = 0.0;  // compiles the tangential force, history and torque out
  Scene scene = confined_fcc_packing();
  SimulationSettings settings;
  settings.contact = model;
  settings.body_force = BodyForce::none();
  settings.dt = 1e-4;
  Simulation<3> sim(std::move(scene.particles), scene.box, settings);

  EnergyRecord r;
  r.touching_min = static_cast<std::size_t>(-1);
  std::vector<double> samples;
  auto sample = [&] {
    const auto& p = sim.particles();
    const auto& table = sim.contacts();
    const std::size_t touching = test::overlapping_pairs(sim);
    r.touching_min = std::min(r.touching_min, touching);
    r.touching_max = std::max(r.touching_max, touching);
    const double kinetic = kinetic_energy(p).total();
    const double spring = visit_contact_law(
        model, [&](const auto& law) { return normal_spring_energy(p, sim.box(), table, law); });
    const double total = kinetic + spring;
    r.kinetic_share_min = std::min(r.kinetic_share_min, kinetic / total);
    r.kinetic_share_max = std::max(r.kinetic_share_max, kinetic / total);
    samples.push_back(total);
  };
  sample();
  const auto start = std::chrono::steady_clock::now();
  constexpr int k_steps = 100000, k_every = 100;
  for (int s = 0; s < k_steps / k_every; ++s) {
    sim.run(k_every);
    sample();
  }
  r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  r.initial_energy = samples.front();
  const std::size_t window = samples.size() / 10;
  double first = 0.0, last = 0.0;
  for (std::size_t k = 0; k < window; ++k) {
    first += samples[k];
    last += samples[samples.size() - window + k];
  }
  r.relative_drift = std::fabs(last - first) / static_cast<double>(window) / r.initial_energy;
  for (double e : samples)
    r.max_relative_fluctuation = std::max(r.max_relative_fluctuation, std::fabs(e - r.initial_energy) / r.initial_energy);
  return r;
}

}  // namespace

TEST_CASE("undamped frictionless dense packing conserves energy over 1e5 steps at dt = 1e-4") {
  for (ForceShape shape : {ForceShape::linear, ForceShape::hertz}) {
    const EnergyRecord r = run_energy_check(shape);
    const std::string name = shape == ForceShape::linear ? "linear" : "hertz";
    MESSAGE(name << ": E(0) = " << r.initial_energy << ", relative drift = " << r.relative_drift
                 << ", max relative fluctuation = " << r.max_relative_fluctuation << ", kinetic share "
                 << r.kinetic_share_min << " .. " << r.kinetic_share_max << ", touching pairs " << r.touching_min
                 << " .. " << r.touching_max << ", " << r.seconds << " s");
    // The check means something only if energy really moves between springs and motion, and the
    // packing stays a packing: 12 contacts per mobile sphere, 4 per wall sphere, and at any sample
    // at most 1% of them open (none do with linear springs; the softer Hertz contacts open a few).
    constexpr std::size_t lattice_contacts = (500 * 12 + 100 * 4) / 2;
    CHECK(r.kinetic_share_max - r.kinetic_share_min > 0.005);
    CHECK(r.touching_max == lattice_contacts);
    CHECK(r.touching_min >= lattice_contacts - lattice_contacts / 100);
    CHECK(r.relative_drift < 1e-6);
  }
}
