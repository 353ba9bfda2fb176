// Positions brought back into the periodic box. Between builds a particle may stand a fraction of
// d outside (the pair loop's minimum image absorbs it); the neighbour build wraps every particle
// and counts the crossings in the image columns, as LAMMPS does at its reneighbouring.
#pragma once

#include <cstddef>

#include "kernel/primitives/periodic_box.hpp"
#include "soa/particle_columns.hpp"

namespace dem {

// Brings every particle back into [0, L) in x (and y), counting crossings in the image columns.
template <int Dim>
void wrap_into_box(ParticleColumns<Dim>& p, const PeriodicBox& box) {
  const std::size_t n = p.size();
#pragma omp parallel for schedule(static)
  for (std::size_t i = 0; i < n; ++i) {
    PeriodicBox::wrap(p.pos_x[i], p.image_x[i], box.length_x);
    if constexpr (Dim == 3) PeriodicBox::wrap(p.pos_y[i], p.image_y[i], box.length_y);
  }
}

}  // namespace dem
