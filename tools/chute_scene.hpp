// Chute scenes: a frozen rough base and loose flowing particles above it (reduced units, d = m = 1).
//
// The base here is a random sequential deposit of non-overlapping frozen spheres (disks) in a
// layer one diameter thick: rough at the particle scale, which is what stops slip at the bottom.
// (The paper cuts its 3D base from a random close packing; that generator belongs to the driver.)
#pragma once

#include <cmath>
#include <cstdint>
#include <random>
#include <stdexcept>
#include <string>

#include "kernel/periodic_box.hpp"
#include "soa/particle_columns.hpp"

namespace dem {

struct ChuteSceneSpec {
  double length_x = 18.6, length_y = 9.3;  // the paper's 3D cell
  std::size_t flowing = 8000;
  double base_areal_fraction = 0.6;        // projected area of base spheres per unit area (3D)
  std::uint64_t seed = 1;
};

template <int Dim>
ParticleColumns<Dim> make_chute_scene(const ChuteSceneSpec& spec) {
  if (spec.length_x < 3.0 || (Dim == 3 && spec.length_y < 3.0))
    throw std::invalid_argument("chute scene: box must be at least 3 d wide in each periodic direction");
  std::mt19937_64 rng(spec.seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  ParticleColumns<Dim> p;
  std::uint32_t next_id = 0;
  // Base: random sequential deposit, rejecting overlaps (periodic in x, y).
  const double area = Dim == 3 ? spec.length_x * spec.length_y : spec.length_x;
  const double per_particle = Dim == 3 ? 0.25 * 3.14159265358979 : 1.0;
  const std::size_t base_target = static_cast<std::size_t>(spec.base_areal_fraction * area / per_particle);
  const PeriodicBox box(spec.length_x, Dim == 3 ? spec.length_y : 1.0);
  for (std::size_t attempt = 0; attempt < 200 * base_target && p.size() < base_target; ++attempt) {
    const double x = u(rng) * spec.length_x, y = Dim == 3 ? u(rng) * spec.length_y : 0.0, z = 0.5 * u(rng);
    bool free = true;
    for (std::size_t j = 0; j < p.size() && free; ++j) {
      const Vec3 r = box.separation<Dim>(x, y, z, p.pos_x[j], p.pos_y[j], p.pos_z[j]);
      free = dot(r, r) >= 1.0;
    }
    if (!free) continue;
    p.freeze(p.add(ParticleId{next_id++}, x, y, z, 1.0, 1.0));
  }
  // Flowing particles: a loose lattice of spacing 1.1 above the base, slightly jittered.
  const double spacing = 1.1;
  const int nx = static_cast<int>(spec.length_x / spacing), ny = Dim == 3 ? static_cast<int>(spec.length_y / spacing) : 1;
  const double sx = spec.length_x / nx, sy = Dim == 3 ? spec.length_y / ny : 0.0;
  for (std::size_t k = 0; k < spec.flowing; ++k) {
    const std::size_t layer = k / (static_cast<std::size_t>(nx) * ny), in_layer = k % (static_cast<std::size_t>(nx) * ny);
    const double x = (static_cast<double>(in_layer % nx) + 0.5) * sx + 0.02 * (u(rng) - 0.5);
    const double y = Dim == 3 ? (static_cast<double>(in_layer / nx) + 0.5) * sy + 0.02 * (u(rng) - 0.5) : 0.0;
    const double z = 1.6 + spacing * static_cast<double>(layer);
    p.add(ParticleId{next_id++}, x, y, z, 1.0, 1.0);
  }
  return p;
}

}  // namespace dem
