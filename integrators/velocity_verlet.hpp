// Velocity Verlet for translation and rotation (the kick-drift-kick form LAMMPS's nve/sphere uses):
//   first half:  v += dt/2 F/m,  w += dt/2 T/I,  x += dt v   (then wrap x, y into the box)
//   forces at the new positions with the mid-step velocities
//   second half: v += dt/2 F/m,  w += dt/2 T/I
// Frozen particles have inv_mass = inv_inertia = 0 and zero velocity: they are updated by nothing,
// without a branch. Spheres need no orientation for a central-force law, so none is integrated.
//
// Per particle: first half reads F, T, 1/m, 1/I and x_ref (88 B) and reads and writes v, w, x and
// the image counters (152 B); second half reads 64 B and rewrites v, w (48 B). Each thread updates
// its own slots: no race.
#pragma once

#include <algorithm>
#include <cstddef>
#include <vector>

#include "kernel/periodic_box.hpp"
#include "soa/particle_columns.hpp"

namespace dem {

// Returns the largest squared displacement from the reference positions (last neighbour build).
// With FinishPreviousStep, the previous step's second half-kick is applied first in the same pass:
// the same operations in the same order per particle, so the same bits as two passes, with one
// sweep over the columns instead of two.
template <int Dim, bool FinishPreviousStep = false>
double velocity_verlet_first_half(ParticleColumns<Dim>& p, const PeriodicBox& box, double dt,
                                  const std::vector<double>& ref_x, const std::vector<double>& ref_y,
                                  const std::vector<double>& ref_z) {
  const std::size_t n = p.size();
  const double half_dt = 0.5 * dt;
  double max_disp_sq = 0.0;
#pragma omp parallel for schedule(static) reduction(max : max_disp_sq)
  for (std::size_t i = 0; i < n; ++i) {
    const double a = half_dt * p.inv_mass[i];
    const double b = half_dt * p.inv_inertia[i];
    if constexpr (FinishPreviousStep) {
      p.vel_x[i] += a * p.force_x[i];
      p.vel_z[i] += a * p.force_z[i];
      p.omega_y[i] += b * p.torque_y[i];
      if constexpr (Dim == 3) {
        p.vel_y[i] += a * p.force_y[i];
        p.omega_x[i] += b * p.torque_x[i];
        p.omega_z[i] += b * p.torque_z[i];
      }
    }
    p.vel_x[i] += a * p.force_x[i];
    p.vel_z[i] += a * p.force_z[i];
    p.omega_y[i] += b * p.torque_y[i];
    p.pos_x[i] += dt * p.vel_x[i];
    p.pos_z[i] += dt * p.vel_z[i];
    PeriodicBox::wrap(p.pos_x[i], p.image_x[i], box.length_x);
    const double dx = PeriodicBox::min_image(p.pos_x[i] - ref_x[i], box.length_x);
    const double dz = p.pos_z[i] - ref_z[i];
    double disp_sq = dx * dx + dz * dz;
    if constexpr (Dim == 3) {
      p.vel_y[i] += a * p.force_y[i];
      p.omega_x[i] += b * p.torque_x[i];
      p.omega_z[i] += b * p.torque_z[i];
      p.pos_y[i] += dt * p.vel_y[i];
      PeriodicBox::wrap(p.pos_y[i], p.image_y[i], box.length_y);
      const double dy = PeriodicBox::min_image(p.pos_y[i] - ref_y[i], box.length_y);
      disp_sq += dy * dy;
    }
    max_disp_sq = std::max(max_disp_sq, disp_sq);
  }
  return max_disp_sq;
}

template <int Dim>
void velocity_verlet_second_half(ParticleColumns<Dim>& p, double dt) {
  const std::size_t n = p.size();
  const double half_dt = 0.5 * dt;
#pragma omp parallel for schedule(static)
  for (std::size_t i = 0; i < n; ++i) {
    const double a = half_dt * p.inv_mass[i];
    const double b = half_dt * p.inv_inertia[i];
    p.vel_x[i] += a * p.force_x[i];
    p.vel_z[i] += a * p.force_z[i];
    p.omega_y[i] += b * p.torque_y[i];
    if constexpr (Dim == 3) {
      p.vel_y[i] += a * p.force_y[i];
      p.omega_x[i] += b * p.torque_x[i];
      p.omega_z[i] += b * p.torque_z[i];
    }
  }
}

}  // namespace dem
