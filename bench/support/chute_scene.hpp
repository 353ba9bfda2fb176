// data.chute as the benchmarks run it: replicated in x and y, the LAMMPS chute parameters of
// either law, tilt 26 degrees, dt 1e-4, settled for 50 steps.
#pragma once

#include <cstdlib>
#include <filesystem>
#include <memory>
#include <string>

#include "io/lammps_data.hpp"
#include "io/replicate.hpp"
#include "kernel/simulation.hpp"

namespace dem::bench {

// DEM_CHUTE_DATA, else the reference copy beside the repository.
inline std::string chute_data_path() {
  if (const char* env = std::getenv("DEM_CHUTE_DATA")) return env;
  return (std::filesystem::path(__FILE__).parent_path() / ".." / ".." / ".." / "shared" / "reference" / "lammps-chute" /
          "data.chute")
      .string();
}

// copies: 1 (32 000 spheres), 8 (2 x 4: 256 000) or 30 (5 x 6: 960 000).
inline std::unique_ptr<Simulation<3>> chute_simulation(int copies, ForceShape shape, ForceAccumulation accumulation,
                                                       bool flow_frame) {
  static const LammpsData data = read_lammps_data(chute_data_path(), 2);
  const int copies_x = copies == 1 ? 1 : (copies == 8 ? 2 : 5), copies_y = copies == 1 ? 1 : (copies == 8 ? 4 : 6);
  PeriodicBox box;
  SimulationSettings s;
  s.contact = contact_preset(shape == ForceShape::linear ? "lammps-chute-hooke" : "lammps-chute-hertz");
  s.body_force = BodyForce::chute(26.0);
  s.dt = 1e-4;
  s.accumulation = accumulation;
  s.neighbors.flow_frame = flow_frame;
  auto sim = std::make_unique<Simulation<3>>(replicate_xy(data.particles, data.box, copies_x, copies_y, box), box, s);
  sim->run(50);
  return sim;
}

}  // namespace dem::bench
