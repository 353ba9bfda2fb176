// Energies for conservation checks and the driver's time series.
#pragma once

#include <cstddef>

#include "kernel/contact_table.hpp"
#include "kernel/primitives/periodic_box.hpp"

namespace dem {

struct KineticEnergy {
  double translational = 0.0, rotational = 0.0;
  double total() const { return translational + rotational; }
};

template <int Dim>
KineticEnergy kinetic_energy(const ParticleColumns<Dim>& p) {
  KineticEnergy e;
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (p.frozen[i]) continue;
    const double v2 = p.vel_x[i] * p.vel_x[i] + p.vel_y[i] * p.vel_y[i] + p.vel_z[i] * p.vel_z[i];
    const double w2 = p.omega_x[i] * p.omega_x[i] + p.omega_y[i] * p.omega_y[i] + p.omega_z[i] * p.omega_z[i];
    e.translational += 0.5 * p.mass[i] * v2;
    e.rotational += 0.5 * w2 / p.inv_inertia[i];
  }
  return e;
}

// Elastic energy of the normal springs of all touching pairs (exact potential of the force law).
template <int Dim, class Law>
double normal_spring_energy(const ParticleColumns<Dim>& p, const PeriodicBox& box, const ContactTable& table,
                            const Law& law) {
  double e = 0.0;
  for (std::size_t c = 0; c < table.size(); ++c) {
    const ParticleIndex i = table.pair_i[c], j = table.pair_j[c];
    const Vec3 r = box.separation<Dim>(p.pos_x[i], p.pos_y[i], p.pos_z[i], p.pos_x[j], p.pos_y[j], p.pos_z[j]);
    const double delta = p.radius[i] + p.radius[j] - norm(r);
    if (delta > 0.0) e += law.normal_energy(delta, p.radius[i], p.radius[j]);
  }
  return e;
}

}  // namespace dem
