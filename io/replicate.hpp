// Periodic replication of a scene in x and y, for benchmarks at larger N (data.chute 2 x 4 is
// 256 000 spheres, 5 x 6 is 960 000). Velocities, spins and frozen flags are copied; ids are
// renumbered copy by copy so they stay unique.
#pragma once

#include <cstdint>

#include "kernel/primitives/periodic_box.hpp"
#include "soa/particle_columns.hpp"

namespace dem {

template <int Dim>
ParticleColumns<Dim> replicate_xy(const ParticleColumns<Dim>& p, const PeriodicBox& box, int copies_x, int copies_y,
                                  PeriodicBox& replicated_box) {
  ParticleColumns<Dim> out;
  std::uint32_t max_id = 0;
  for (ParticleId id : p.id) max_id = max_id > id.value ? max_id : id.value;
  std::uint32_t copy = 0;
  for (int cy = 0; cy < (Dim == 3 ? copies_y : 1); ++cy)
    for (int cx = 0; cx < copies_x; ++cx, ++copy)
      for (std::size_t i = 0; i < p.size(); ++i) {
        const ParticleIndex k = out.add(ParticleId{p.id[i].value + copy * (max_id + 1)}, p.pos_x[i] + cx * box.length_x,
                                        p.pos_y[i] + cy * box.length_y, p.pos_z[i], 2.0 * p.radius[i], p.mass[i]);
        out.vel_x[k] = p.vel_x[i];
        out.vel_y[k] = p.vel_y[i];
        out.vel_z[k] = p.vel_z[i];
        out.omega_x[k] = p.omega_x[i];
        out.omega_y[k] = p.omega_y[i];
        out.omega_z[k] = p.omega_z[i];
        if (p.frozen[i]) out.freeze(k);
      }
  replicated_box = PeriodicBox(box.length_x * copies_x, box.length_y * (Dim == 3 ? copies_y : 1));
  return out;
}

}  // namespace dem
