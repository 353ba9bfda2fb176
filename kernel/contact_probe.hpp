// Each touching contact of the pair table with its force, for measurements (the stress tensor,
// coordination): the law evaluated on the stored history without advancing it, one contact at a
// time. Not the hot loop: the driver calls it once per sample.
#pragma once

#include <cstddef>

#include "kernel/models/contact_kinematics.hpp"
#include "kernel/contact_table.hpp"
#include "kernel/primitives/periodic_box.hpp"
#include "soa/particle_columns.hpp"

namespace dem {

// The kinematics of the pair (i, j) as the law sees them, with r12 = r_i - r_j by minimum image.
template <int Dim>
ContactKinematics pair_kinematics(const ParticleColumns<Dim>& p, const PeriodicBox& box, std::size_t i, std::size_t j) {
  ContactKinematics k;
  k.r12 = box.separation<Dim>(p.pos_x[i], p.pos_y[i], p.pos_z[i], p.pos_x[j], p.pos_y[j], p.pos_z[j]);
  k.dist_sq = dot(k.r12, k.r12);
  k.radius_i = p.radius[i];
  k.radius_j = p.radius[j];
  k.inv_mass_i = p.inv_mass[i];
  k.inv_mass_j = p.inv_mass[j];
  k.v12 = load_vec<Dim>(p.vel_x, p.vel_y, p.vel_z, i) - load_vec<Dim>(p.vel_x, p.vel_y, p.vel_z, j);
  k.omega_i = load_spin<Dim>(p.omega_x, p.omega_y, p.omega_z, i);
  k.omega_j = load_spin<Dim>(p.omega_x, p.omega_y, p.omega_z, j);
  return k;
}

// Calls visit(i, j, kinematics, result) for every listed pair that overlaps now, in pair order.
// The velocities are those stored in the columns (after a full step, not the mid-step ones the
// step's own force saw), so the dashpot part can differ from the step's force by O(dt).
template <int Dim, class Law, class Visit>
void for_each_contact(const ParticleColumns<Dim>& p, const PeriodicBox& box, const ContactTable& table, const Law& law,
                      Visit&& visit) {
  for (std::size_t c = 0; c < table.size(); ++c) {
    const std::size_t i = table.pair_i[c], j = table.pair_j[c];
    const ContactKinematics k = pair_kinematics(p, box, i, j);
    const double reach = k.radius_i + k.radius_j;
    if (k.dist_sq >= reach * reach) continue;
    Vec3 shear = table.shear(c);
    ContactResult r;
    law.template evaluate<false>(k, shear, 0.0, r);
    visit(i, j, k, r);
  }
}

}  // namespace dem
