// Random dense packings for kernel-versus-reference tests (fixed seeds).
#pragma once

#include <cmath>
#include <random>

#include "soa/particle_columns.hpp"

namespace dem::scenes {

// Spheres (or disks) on a jittered cubic lattice of spacing `spacing` (< 1 gives overlaps) filling
// nx x ny x nz sites, random velocities and spins, the bottom layer frozen if asked.
template <int Dim>
ParticleColumns<Dim> jittered_lattice(int nx, int ny, int nz, double spacing, double jitter, bool freeze_bottom,
                                      std::uint64_t seed, bool polydisperse = false) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  ParticleColumns<Dim> p;
  std::uint32_t next_id = 0;
  for (int z = 0; z < nz; ++z)
    for (int y = 0; y < (Dim == 3 ? ny : 1); ++y)
      for (int x = 0; x < nx; ++x) {
        const double d = polydisperse ? 1.0 + 0.1 * u(rng) : 1.0;
        const ParticleIndex i = p.add(ParticleId{next_id++}, (x + 0.5) * spacing + jitter * u(rng),
                                      (y + 0.5) * spacing + jitter * u(rng), (z + 0.5) * spacing + jitter * u(rng), d,
                                      d * d * d);
        p.vel_x[i] = u(rng);
        p.vel_z[i] = u(rng);
        p.omega_y[i] = u(rng);
        if constexpr (Dim == 3) {
          p.vel_y[i] = u(rng);
          p.omega_x[i] = u(rng);
          p.omega_z[i] = u(rng);
        }
        if (freeze_bottom && z == 0) p.freeze(i);
      }
  // Wrap into the periodic box [0, n * spacing).
  for (std::size_t i = 0; i < p.size(); ++i) {
    p.pos_x[i] = std::fmod(p.pos_x[i] + nx * spacing, nx * spacing);
    if constexpr (Dim == 3) p.pos_y[i] = std::fmod(p.pos_y[i] + ny * spacing, ny * spacing);
  }
  return p;
}

}  // namespace dem::scenes
