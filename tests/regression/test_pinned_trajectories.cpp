// Pinned trajectories: the state hash (positions, velocities, spins, forces and contact history,
// by id: kernel/state_hash.hpp) after 1000 steps of data.chute, Hooke and Hertz, with the rebuild
// test in the lab and in the flow frame (and Hertz under Gear, Hooke in gather mode), after the first 4000 steps of the README's quick
// start (examples/quickstart.toml through the chute driver), and after 2000 steps of a dense 2D
// layer of disks sliding down a 22-degree chute (the paper's 2D law), equals a recorded value, at
// every thread count. A change
// to the kernel that moves one bit of any trajectory fails here; a change that is meant to (a new
// summation order, new arithmetic) says so in its commit and replaces the table below by the one
// this test prints.
//
// The bits depend on the arithmetic the kernel was compiled for (the lanes and the scalar loop may
// fuse multiplies and adds differently), so the values are keyed by it; a build without recorded
// values says so and checks nothing.
#include <doctest/doctest.h>

#include <cinttypes>
#include <cstdio>
#include <filesystem>
#include <string>

#include <atomic>
#include <fstream>
#include <sstream>

#include "io/lammps_data.hpp"
#include "kernel/contact_lanes.hpp"
#include "kernel/simulation.hpp"
#include "kernel/state_hash.hpp"
#include "scenes/packings.hpp"
#include "tests/support/scratch_directory.hpp"
#include "tools/chute/chute_run.hpp"

using namespace dem;

namespace {

std::string data_chute() {
  return (std::filesystem::path(DEM_SOURCE_DIR) / ".." / "shared" / "reference" / "lammps-chute" / "data.chute").string();
}

// The arithmetic the force loop was compiled for. The AVX-512 and the AVX2 lanes run the same law
// code on the same operations, one contact per lane, and give the same bits: one key, "lanes".
const char* instruction_set() {
#if defined(DEM_SIMD_DOUBLE8) || defined(DEM_SIMD_DOUBLE4)
  return "lanes";
#elif defined(__FMA__)
  return "scalar-fma";
#else
  return "scalar";
#endif
}

struct Pinned {
  const char* isa;
  const char* law;  // lammps-chute-hooke, lammps-chute-hertz, quickstart or 2d-layer
  bool flow_frame;
  const char* variant;  // "" (velocity Verlet, scatter), "gear3", or "gather"
  std::uint64_t hash;
};

// The table this test prints, from a build of the named arithmetic (lanes: AVX2 and AVX-512 hosts).
constexpr Pinned k_pinned[] = {
    {"lanes", "lammps-chute-hooke", false, "", 0x6c3d9fb438557248ULL},
    {"lanes", "lammps-chute-hooke", true, "", 0xbd96e6c540fbc75bULL},
    {"lanes", "lammps-chute-hertz", false, "", 0x7ac12559aee5d0b6ULL},
    {"lanes", "lammps-chute-hertz", true, "", 0x02610785a1c11d0dULL},
    {"lanes", "lammps-chute-hertz", false, "gear3", 0x37dddc6df2cf76e3ULL},
    {"lanes", "lammps-chute-hooke", true, "gather", 0xbd96e6c540fbc75bULL},
    {"lanes", "quickstart", false, "", 0xa733cf0bd0c2e73aULL},
    {"lanes", "2d-layer", false, "", 0xccc62d1419d0a7ddULL},
};

std::uint64_t data_chute_hash(const char* law, bool flow_frame, const std::string& variant, std::uint64_t steps) {
  LammpsData data = read_lammps_data(data_chute(), 2);
  SimulationSettings s;
  s.contact = contact_preset(law);
  s.body_force = BodyForce::chute(26.0);
  s.dt = 1e-4;
  s.neighbors.flow_frame = flow_frame;
  if (variant == "gear3") s.integrator = Integrator::gear3;
  if (variant == "gather") s.accumulation = ForceAccumulation::gather;
  Simulation<3> sim(std::move(data.particles), data.box, s);
  sim.run(steps);
  return state_hash(sim.particles(), sim.contacts());
}

// The quick start's first 4000 steps (the loose fill falling onto the base), from its config.
std::uint64_t quickstart_hash() {
  std::ifstream in(std::filesystem::path(DEM_SOURCE_DIR) / "examples" / "quickstart.toml");
  std::ostringstream text;
  text << in.rdbuf();
  const test::ScratchDirectory dir("pinned-quickstart");
  const ChuteConfig config =
      parse_chute_config(text.str(), "quickstart.toml",
                         {"run.steps=4000", "run.average_steps=2000", "output.checkpoint_every=0",
                          "output.snapshot_every=0", "output.directory=\"" + (dir / "run").string() + "\""});
  auto run = ChuteRun<3>::start(config);
  const std::atomic<bool> stop{false};
  run->run(stop);
  return state_hash(run->simulation().particles(), run->simulation().contacts());
}

// 1200 disks, 60 wide and 20 deep on a frozen bottom row, 2000 steps of the paper's 2D law at 22
// degrees: dense enough that most disks touch two or more others.
std::uint64_t layer_2d_hash() {
  SimulationSettings s;
  s.contact = contact_preset("2d-linear");
  s.body_force = BodyForce::chute(22.0);
  s.dt = 1e-4;
  Simulation<2> sim(scenes::jittered_lattice<2>(60, 1, 20, 0.97, 0.05, true, 17), PeriodicBox(60 * 0.97, 1.0), s);
  sim.run(2000);
  return state_hash(sim.particles(), sim.contacts());
}

std::uint64_t pinned_hash(const Pinned& pin) {
  if (std::string(pin.law) == "quickstart") return quickstart_hash();
  if (std::string(pin.law) == "2d-layer") return layer_2d_hash();
  return data_chute_hash(pin.law, pin.flow_frame, pin.variant, 1000);
}

}  // namespace

TEST_CASE("data.chute trajectories after 1000 steps equal the recorded state hashes") {
  const bool have_data_chute = std::filesystem::exists(data_chute());
  if (!have_data_chute) MESSAGE("data.chute not found at " << data_chute() << ": skipped");
  const std::string isa = instruction_set();
  bool recorded = false;
  for (const Pinned& pin : k_pinned) {
    if (isa != pin.isa) continue;
    if (!have_data_chute && std::string(pin.law).starts_with("lammps-chute")) continue;
#ifdef DEM_PGO_USE
    // The profile-guided build (tools/build_pgo.sh) fuses multiplies and adds elsewhere in the
    // paper's 2D law: its 2D trajectories differ from the default build's in the last bits.
    if (std::string(pin.law) == "2d-layer") {
      MESSAGE("2d-layer: not pinned for the profile-guided build (its 2D bits are its own)");
      continue;
    }
#endif
    recorded = true;
    const std::uint64_t hash = pinned_hash(pin);
    std::printf("    {\"%s\", \"%s\", %s, \"%s\", 0x%016" PRIx64 "ULL},\n", pin.isa, pin.law,
                pin.flow_frame ? "true" : "false", pin.variant, hash);
    CAPTURE(pin.law);
    CAPTURE(pin.flow_frame);
    CAPTURE(pin.variant);
    CHECK(hash == pin.hash);
  }
  if (!recorded) MESSAGE("no trajectories recorded for instruction set " << isa << ": nothing pinned");
}
