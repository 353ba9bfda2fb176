// The columns the force loop reads, as plain pointers for the touch scan and the law stage: the
// particles' state (read only during the loop) and the pair list with its history handles.
// Callees copy them into __restrict locals, which lets the compiler keep them in registers across
// the force columns' stores.
#pragma once

#include <cstdint>

#include "kernel/contact_table.hpp"
#include "soa/particle_columns.hpp"

namespace dem {

struct PairLoopColumns {
  const double* pos_x;
  const double* pos_y;
  const double* pos_z;
  const double* vel_x;
  const double* vel_y;
  const double* vel_z;
  const double* omega_x;
  const double* omega_y;
  const double* omega_z;
  const double* radius;
  const double* inv_mass;
  const ParticleIndex* pair_i;
  const ParticleIndex* pair_j;
  std::uint32_t* history;
  double uniform_radius;  // > 0: every particle has this radius (exact: the diameter is 2 R)

  template <int Dim>
  PairLoopColumns(const ParticleColumns<Dim>& p, ContactTable& table)
      : pos_x(p.pos_x.data()), pos_y(p.pos_y.data()), pos_z(p.pos_z.data()), vel_x(p.vel_x.data()),
        vel_y(p.vel_y.data()), vel_z(p.vel_z.data()), omega_x(p.omega_x.data()), omega_y(p.omega_y.data()),
        omega_z(p.omega_z.data()), radius(p.radius.data()), inv_mass(p.inv_mass.data()),
        pair_i(table.pair_i.data()), pair_j(table.pair_j.data()), history(table.history.data()),
        uniform_radius(0.5 * table.uniform_diameter) {}
};

}  // namespace dem
