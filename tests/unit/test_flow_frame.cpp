// The rebuild test in the frame of the mean flow (kernel/primitives/flow_profile.hpp): the measured profile,
// its shear bound, and the guarantee that matters, that no touching pair is ever missing from the
// table, on a packing sheared much faster than a chute.
#include <doctest/doctest.h>

#include <cmath>
#include <random>

#include "kernel/primitives/flow_profile.hpp"
#include "kernel/simulation.hpp"
#include "kernel/state_hash.hpp"
#include "scenes/packings.hpp"
#include "tests/support/brute_force.hpp"
#include "tests/support/table_checks.hpp"

using namespace dem;
using namespace dem::test;
using namespace dem::scenes;

namespace {

// Layers 0.96 apart of rows 1.4 apart in x, each layer offset by half a row spacing from the one
// below, so that neighbours in adjacent layers are 1.19 apart at rest (not listed: above
// d + skin) and collide after the shear has slid one layer 0.42 d over the next; the bottom
// layer frozen. Nearly pure shear (own velocities 0.01): the shear term of the
// rebuild test, not the particles' own motion, decides when to rebuild. 20 / tau across x is
// ~30 times a chute's largest shear rate.
Simulation<3> sheared_packing(bool flow_frame) {
  SimulationSettings s;
  s.contact = contact_preset("3d-hertz");
  s.body_force = BodyForce::chute(24.0);
  s.dt = 1e-4;
  s.neighbors.skin = 0.1;
  s.neighbors.flow_frame = flow_frame;
  constexpr int nx = 8, ny = 6, nz = 8;
  constexpr double spacing_x = 1.4, spacing_y = 1.01, layer = 0.96;
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  ParticleColumns<3> p;
  std::uint32_t id = 0;
  for (int z = 0; z < nz; ++z)
    for (int y = 0; y < ny; ++y)
      for (int x = 0; x < nx; ++x) {
        const ParticleIndex i = p.add(ParticleId{id++}, (x + 0.25 + 0.5 * (z % 2)) * spacing_x + 0.02 * u(rng),
                                      (y + 0.5) * spacing_y + 0.02 * u(rng), (z + 0.5) * layer + 0.02 * u(rng), 1.0, 1.0);
        if (z == 0) {
          p.freeze(i);
          continue;
        }
        p.vel_x[i] = 0.01 * u(rng) + 20.0 * (p.pos_z[i] - 0.5 * layer);  // at rest at the base
        p.vel_y[i] = 0.01 * u(rng) - 5.0 * (p.pos_z[i] - 0.5 * layer);
        p.vel_z[i] = 0.01 * u(rng);
      }
  return Simulation<3>(std::move(p), PeriodicBox(nx * spacing_x, ny * spacing_y), s);
}

}  // namespace

TEST_CASE("the measured flow profile of a linear shear is that shear, its bound the shear rate") {
  ParticleColumns<3> p = jittered_lattice<3>(6, 6, 24, 1.0, 0.45, false, 3);
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (p.frozen[i]) continue;
    p.vel_x[i] = 2.0 * p.pos_z[i] + 1.0;
    p.vel_y[i] = -0.5 * p.pos_z[i];
  }
  FlowProfile flow;
  flow.measure(p, 2.0);
  REQUIRE(flow.knots() >= 10);
  // Knots sit at bin centres, holding the bin's mean velocity (that of the mean height, which
  // the jitter keeps within a few hundredths of d of the centre).
  for (double z = 3.0; z < 21.0; z += 0.37) {
    double ux = 0.0, uy = 0.0;
    flow.velocity_at(z, ux, uy);
    CHECK(ux == doctest::Approx(2.0 * z + 1.0).epsilon(0.02));
    CHECK(uy == doctest::Approx(-0.5 * z).epsilon(0.02));
  }
  CHECK(flow.shear_bound() == doctest::Approx(std::hypot(2.0, 0.5)).epsilon(0.05));
}

TEST_CASE("the shear bound holds between any two heights, also for a ragged profile") {
  ParticleColumns<3> p = jittered_lattice<3>(4, 4, 30, 1.0, 0.45, true, 5);  // random velocities in [-1, 1]
  p.pos_z[p.size() - 1] = 500.0;  // one sphere thrown high: its bin has no knot of its own
  p.vel_x[p.size() - 1] = 1e4;
  FlowProfile flow;
  flow.measure(p, 1.5);
  REQUIRE(flow.knots() > 2);
  const double g = flow.shear_bound();
  CHECK(g < 10.0);  // the thrown sphere did not make a knot (it would give about 1e4 / 470)
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> height(-5.0, 520.0);
  double tightest = 0.0;
  for (int k = 0; k < 20000; ++k) {
    const double a = height(rng), b = height(rng);
    double ua_x, ua_y, ub_x, ub_y;
    flow.velocity_at(a, ua_x, ua_y);
    flow.velocity_at(b, ub_x, ub_y);
    const double du = std::hypot(ua_x - ub_x, ua_y - ub_y);
    CHECK(du <= g * std::fabs(a - b) + 1e-12);
    if (std::fabs(a - b) > 0.1) tightest = std::max(tightest, du / std::fabs(a - b));
  }
  CHECK(tightest > 0.5 * g);  // the bound is not vacuous
  double ux, uy;
  flow.velocity_at(500.0, ux, uy);
  CHECK(std::fabs(ux) < 2.0);  // the top knot's value, not the thrown sphere's
}

TEST_CASE("a sphere at an absurd height or a NaN height leaves the profile bounded and finite") {
  ParticleColumns<3> p = jittered_lattice<3>(4, 4, 10, 1.0, 0.2, true, 8);
  p.pos_z[p.size() - 1] = 1e300;
  FlowProfile flow;
  flow.measure(p, 2.0);
  CHECK(flow.knots() == FlowProfile::k_max_bins + 1);
  CHECK(std::isfinite(flow.shear_bound()));
  double ux = 0.0, uy = 0.0;
  flow.velocity_at(std::nan(""), ux, uy);  // a NaN height reads knot 0, not past the table
  CHECK(std::isfinite(ux));
  double u0x = 0.0, u0y = 0.0;
  flow.velocity_at(-1e9, u0x, u0y);
  CHECK(ux == u0x);
  CHECK(uy == u0y);
}

TEST_CASE("the flow frame is chosen for a sheared packing, not for one without mean flow") {
  CHECK(sheared_packing(true).neighbors().in_flow_frame());
  CHECK_FALSE(sheared_packing(false).neighbors().in_flow_frame());  // not asked for
  SimulationSettings s;
  s.contact = contact_preset("3d-hertz");
  s.neighbors.flow_frame = true;
  // Random velocities in [-1, 1], no mean flow: the profile is noise, its bound G spurious.
  Simulation<3> still(jittered_lattice<3>(8, 6, 8, 0.99, 0.05, true, 7), PeriodicBox(8 * 0.99, 6 * 0.99), s);
  CHECK_FALSE(still.neighbors().in_flow_frame());
  CHECK(still.neighbors().flow_profile().largest_residual_speed() > 0.5 * still.neighbors().flow_profile().largest_speed());
}

TEST_CASE("no mobile particle: no flow frame, the lab-frame test") {
  ParticleColumns<3> p = jittered_lattice<3>(3, 3, 1, 1.0, 0.1, true, 9);  // one layer, all frozen
  FlowProfile flow;
  flow.measure(p, 2.0);
  CHECK(flow.knots() == 0);
  CHECK(flow.shear_bound() == 0.0);
  double ux = 1.0, uy = 1.0;
  flow.velocity_at(0.5, ux, uy);
  CHECK(ux == 0.0);
  CHECK(uy == 0.0);
}

TEST_CASE("the sweep's carry of each slot is the profile at its build height, rounded to float") {
  const Simulation<3> sim = sheared_packing(true);
  const auto& neighbors = sim.neighbors();
  REQUIRE(neighbors.in_flow_frame());
  const FlowFrame frame = neighbors.displacement_frame(0.25);
  REQUIRE(frame.active());
  CHECK(frame.elapsed == 0.25);
  std::size_t moving = 0;
  for (std::size_t i = 0; i < sim.particles().size(); ++i) {
    double ux = 0.0, uy = 0.0;
    neighbors.flow_profile().velocity_at(neighbors.ref_z()[i], ux, uy);
    CHECK(frame.carry_x[i] == static_cast<float>(ux));
    CHECK(frame.carry_y[i] == static_cast<float>(uy));
    if (ux != 0.0) ++moving;
  }
  CHECK(moving > sim.particles().size() / 2);  // a real profile, not zeros
  // The lab frame keeps no carries.
  CHECK_FALSE(sheared_packing(false).neighbors().displacement_frame(0.25).active());
}

TEST_CASE("under fast shear the flow frame never misses a contact and rebuilds less than the lab frame") {
  Simulation<3> lab = sheared_packing(false);
  Simulation<3> flow = sheared_packing(true);
  for (int step = 0; step < 400; ++step) {
    flow.run(1);
    REQUIRE(missing_contacts(flow) == 0);
  }
  lab.run(400);
  CHECK(flow.neighbors().flow_profile().shear_bound() > 10.0);
  MESSAGE("builds over 400 steps: lab frame " << lab.neighbors().builds() << ", flow frame "
                                              << flow.neighbors().builds());
  CHECK(flow.neighbors().builds() * 3 < lab.neighbors().builds());
  CHECK(flow.neighbors().lost_history() == 0);
  CHECK(kernel_vs_reference_difference(flow) < 1e-12);
  // Same contacts at every step, so the two trajectories differ by rounding only (pair order).
  double largest = 0.0;
  for (std::size_t i = 0; i < lab.particles().size(); ++i) {
    const ParticleIndex j = flow.neighbors().slot_of_id()[lab.particles().id[i].value];
    largest = std::max(largest, std::fabs(lab.particles().vel_x[i] - flow.particles().vel_x[j]));
  }
  CHECK(largest < 1e-9);
}

TEST_CASE("in the flow frame a simulation rebuilt from a sync point continues bitwise equal to the original") {
  Simulation<3> original = sheared_packing(true);
  original.run(150);
  Simulation<3> resumed = resumed_at_sync_point(original);
  CHECK(resumed.neighbors().in_flow_frame() == original.neighbors().in_flow_frame());
  original.run(250);
  resumed.run(250);
  CHECK(state_hash(resumed.particles(), resumed.contacts()) == state_hash(original.particles(), original.contacts()));
  CHECK(resumed.neighbors().builds() == original.neighbors().builds());
  CHECK(original.neighbors().in_flow_frame());
}

TEST_CASE("in the flow frame reruns give the same state hash") {
  Simulation<3> a = sheared_packing(true), b = sheared_packing(true);
  a.run(300);
  b.run(300);
  CHECK(state_hash(a.particles(), a.contacts()) == state_hash(b.particles(), b.contacts()));
  CHECK(a.neighbors().builds() == b.neighbors().builds());
}
