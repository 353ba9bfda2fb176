// Structure-of-arrays particle storage.
//
// Units: the paper's reduced units (d = m = g = 1 for the paper's scenes; LAMMPS scenes keep their
// own density, so mass = rho * pi d^3 / 6). Dimension is a compile-time parameter: Dim = 3 holds
// spheres; Dim = 2 holds disks that move in the x-z plane and spin about y. The y position and
// velocity and the x and z spin columns exist in 2D too, stay zero, and are never read by the hot
// loops (which branch on Dim at compile time); keeping them makes every column name mean the same
// thing in both dimensions.
//
// Frozen particles carry inv_mass = inv_inertia = 0 and zero velocity, so the integrator moves them
// by nothing without a branch, and the LAMMPS effective mass 1 / (1/m_i + 1/m_j) becomes the mobile
// particle's mass, as LAMMPS defines it for contacts with frozen particles.
#pragma once

#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

#include "column.hpp"
#include "particle_id.hpp"
#include "vec3.hpp"

namespace dem {

template <int Dim>
struct ParticleColumns {
  static_assert(Dim == 2 || Dim == 3, "particles are 2D disks or 3D spheres");
  static constexpr int k_dim = Dim;

  Column<double> pos_x, pos_y, pos_z;
  Column<double> vel_x, vel_y, vel_z;
  Column<double> omega_x, omega_y, omega_z;
  Column<double> force_x, force_y, force_z;
  Column<double> torque_x, torque_y, torque_z;
  Column<double> radius, mass, inv_mass, inv_inertia;
  std::vector<ParticleId> id;
  std::vector<std::int32_t> image_x, image_y;  // periodic crossings: unwrapped = pos + image * L
  std::vector<std::uint8_t> frozen;

  std::size_t size() const { return pos_x.size(); }

  // Moment of inertia factor: solid sphere 2/5 m r^2, solid disk 1/2 m r^2.
  static constexpr double k_inertia_factor = Dim == 3 ? 0.4 : 0.5;

  // Appends a mobile particle of the given diameter and mass at rest; returns its slot.
  ParticleIndex add(ParticleId pid, double x, double y, double z, double diameter, double m) {
    if (!(diameter > 0.0)) throw std::invalid_argument("particle diameter must be > 0, got " + std::to_string(diameter));
    if (!(m > 0.0)) throw std::invalid_argument("particle mass must be > 0, got " + std::to_string(m));
    const double r = 0.5 * diameter;
    for_each_column([](auto& column) { column.emplace_back(); });
    const ParticleIndex i = static_cast<ParticleIndex>(size() - 1);
    pos_x[i] = x;
    pos_y[i] = Dim == 3 ? y : 0.0;
    pos_z[i] = z;
    radius[i] = r;
    mass[i] = m;
    inv_mass[i] = 1.0 / m;
    inv_inertia[i] = 1.0 / (k_inertia_factor * m * r * r);
    id[i] = pid;
    return i;
  }

  // Freezes a particle: it keeps its place and exerts forces but is never moved.
  void freeze(ParticleIndex i) {
    frozen[i] = 1;
    inv_mass[i] = 0.0;
    inv_inertia[i] = 0.0;
    vel_x[i] = vel_y[i] = vel_z[i] = 0.0;
    omega_x[i] = omega_y[i] = omega_z[i] = 0.0;
  }

  // Calls f on every column, in a fixed order (used for growth, reorder, hashing, checkpoints).
  template <class F>
  void for_each_column(F&& f) {
    f(pos_x); f(pos_y); f(pos_z);
    f(vel_x); f(vel_y); f(vel_z);
    f(omega_x); f(omega_y); f(omega_z);
    f(force_x); f(force_y); f(force_z);
    f(torque_x); f(torque_y); f(torque_z);
    f(radius); f(mass); f(inv_mass); f(inv_inertia);
    f(id); f(image_x); f(image_y); f(frozen);
  }
  template <class F>
  void for_each_column(F&& f) const {
    const_cast<ParticleColumns*>(this)->for_each_column([&](const auto& column) { f(column); });
  }

  // Moves every column so that new slot s holds what old slot new_to_old[s] held. A double column
  // is gathered (in parallel) into `scratch`, which then trades buffers with it: no copy and no
  // allocation per column; scratch keeps an old column's buffer for the next one and the next call.
  // The narrow columns (ids, images, flags) take a fresh buffer each.
  void apply_permutation(const std::vector<ParticleIndex>& new_to_old, Column<double>& scratch) {
    const std::size_t n = new_to_old.size();
    scratch.resize(n);
    for_each_column([&](auto& column) {
      using Storage = std::decay_t<decltype(column)>;
      auto gather_into = [&](Storage& to) {
#pragma omp parallel for schedule(static)
        for (std::size_t s = 0; s < n; ++s) to[s] = column[new_to_old[s]];
        column.swap(to);
      };
      if constexpr (std::is_same_v<Storage, Column<double>>) {
        gather_into(scratch);
      } else {
        Storage moved(n);
        gather_into(moved);
      }
    });
  }

  // Bytes held per particle by the columns (capacity, not size: what the process really holds).
  std::size_t bytes() const {
    std::size_t total = 0;
    for_each_column([&](const auto& column) { total += column.capacity() * sizeof(column[0]); });
    return total;
  }
};

// A vector column's value at slot i: 3D all axes, 2D x and z (y is zero there).
template <int Dim>
inline Vec3 load_vec(const Column<double>& x, const Column<double>& y, const Column<double>& z, std::size_t i) {
  if constexpr (Dim == 3) return {x[i], y[i], z[i]};
  return {x[i], 0.0, z[i]};
}

// A spin column's value at slot i: 3D all axes, 2D only about y.
template <int Dim>
inline Vec3 load_spin(const Column<double>& x, const Column<double>& y, const Column<double>& z, std::size_t i) {
  if constexpr (Dim == 3) return {x[i], y[i], z[i]};
  return {0.0, y[i], 0.0};
}

}  // namespace dem
