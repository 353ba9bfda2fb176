// The force stage: body force, every listed pair through the contact law, per-thread reduction.
//
// Template over the law (what physics is compiled in) and UpdateHistory (false only for the
// first force evaluation of a run, which must see the stored history without advancing it).
//
// Pair loop, per pair c: reads pair_i, pair_j (8 B), positions and radii of i and j (64 B, mostly
// cache hits after the Morton sort); a touching pair (about 1 in 7 on data.chute) also reads
// velocities, spins and inverse masses (112 B) and reads and writes u_t (48 B). A non-touching
// pair writes u_t = 0 (24 B): its contact ended or never began. No race: thread t writes only its
// own pairs' history and its own slab (thread 0: the force columns, which no thread reads here).
#pragma once

#include <algorithm>
#include <cstddef>

#include "integrators/body_force.hpp"
#include "kernel/contact_table.hpp"
#include "kernel/force_slabs.hpp"
#include "kernel/models/contact_kinematics.hpp"
#include "kernel/periodic_box.hpp"
#include "kernel/thread_range.hpp"

namespace dem {

template <int Dim>
inline Vec3 load_vec(const std::vector<double>& x, const std::vector<double>& y, const std::vector<double>& z,
                     std::size_t i) {
  if constexpr (Dim == 3) return {x[i], y[i], z[i]};
  return {x[i], 0.0, z[i]};
}

// Spin vector: 3D all axes, 2D only about y.
template <int Dim>
inline Vec3 load_spin(const std::vector<double>& x, const std::vector<double>& y, const std::vector<double>& z,
                      std::size_t i) {
  if constexpr (Dim == 3) return {x[i], y[i], z[i]};
  return {0.0, y[i], 0.0};
}

template <int Dim, class Law, bool UpdateHistory>
void compute_contact_forces(ParticleColumns<Dim>& p, const PeriodicBox& box, ContactTable& table, const Law& law,
                            double dt, const BodyForce& body, ForceSlabs& slabs) {
  const std::size_t n = p.size();
  const std::size_t pairs = table.size();
  const int threads = max_threads();
  slabs.prepare(n, threads);
#pragma omp parallel num_threads(threads)
  {
    const int t = thread_id();
    const IndexRange own = split_range(n, threads, t);
    for (std::size_t i = own.begin; i < own.end; ++i) {
      const double m = p.frozen[i] ? 0.0 : p.mass[i];
      p.force_x[i] = m * body.g_x;
      p.force_y[i] = m * body.g_y;
      p.force_z[i] = m * body.g_z;
      p.torque_x[i] = p.torque_y[i] = p.torque_z[i] = 0.0;
    }
#pragma omp barrier
    ForceSlab* slab = t == 0 ? nullptr : &slabs.slabs[t - 1];
    double* fx = slab ? slab->force_x.data() : p.force_x.data();
    double* fy = slab ? slab->force_y.data() : p.force_y.data();
    double* fz = slab ? slab->force_z.data() : p.force_z.data();
    double* tx = slab ? slab->torque_x.data() : p.torque_x.data();
    double* ty = slab ? slab->torque_y.data() : p.torque_y.data();
    double* tz = slab ? slab->torque_z.data() : p.torque_z.data();
    std::size_t touched_begin = n, touched_end = 0;
    const IndexRange chunk = split_range(pairs, threads, t);
    for (std::size_t c = chunk.begin; c < chunk.end; ++c) {
      const ParticleIndex i = table.pair_i[c], j = table.pair_j[c];
      ContactKinematics k;
      k.r12 = box.separation<Dim>(p.pos_x[i], p.pos_y[i], p.pos_z[i], p.pos_x[j], p.pos_y[j], p.pos_z[j]);
      k.dist_sq = dot(k.r12, k.r12);
      k.radius_i = p.radius[i];
      k.radius_j = p.radius[j];
      const double reach = k.radius_i + k.radius_j;
      if (k.dist_sq >= reach * reach) {
        if constexpr (Law::k_has_history) {
          if constexpr (UpdateHistory) table.shear_x[c] = table.shear_y[c] = table.shear_z[c] = 0.0;
        }
        continue;
      }
      k.inv_mass_i = p.inv_mass[i];
      k.inv_mass_j = p.inv_mass[j];
      k.v12 = load_vec<Dim>(p.vel_x, p.vel_y, p.vel_z, i) - load_vec<Dim>(p.vel_x, p.vel_y, p.vel_z, j);
      k.omega_i = load_spin<Dim>(p.omega_x, p.omega_y, p.omega_z, i);
      k.omega_j = load_spin<Dim>(p.omega_x, p.omega_y, p.omega_z, j);
      Vec3 shear{table.shear_x[c], table.shear_y[c], table.shear_z[c]};
      ContactResult res;
      law.template evaluate<UpdateHistory>(k, shear, dt, res);
      if constexpr (Law::k_has_history && UpdateHistory) {
        table.shear_x[c] = shear.x;
        table.shear_y[c] = shear.y;
        table.shear_z[c] = shear.z;
      }
      fx[i] += res.force_i.x;
      fz[i] += res.force_i.z;
      fx[j] -= res.force_i.x;
      fz[j] -= res.force_i.z;
      if constexpr (Dim == 3) {
        fy[i] += res.force_i.y;
        fy[j] -= res.force_i.y;
      }
      if constexpr (Law::k_makes_torque) {
        ty[i] += res.torque_i.y;
        ty[j] += res.torque_j.y;
        if constexpr (Dim == 3) {
          tx[i] += res.torque_i.x;
          tz[i] += res.torque_i.z;
          tx[j] += res.torque_j.x;
          tz[j] += res.torque_j.z;
        }
      }
      touched_begin = std::min<std::size_t>(touched_begin, i);
      touched_end = std::max<std::size_t>(touched_end, j + 1);
    }
    if (slab) {
      slab->touched_begin = touched_begin;
      slab->touched_end = std::max(touched_begin, touched_end);
    }
#pragma omp barrier
    for (ForceSlab& s : slabs.slabs) {
      const std::size_t begin = std::max(own.begin, s.touched_begin);
      const std::size_t end = std::min(own.end, s.touched_end);
      for (std::size_t i = begin; i < end; ++i) {
        p.force_x[i] += s.force_x[i];
        p.force_z[i] += s.force_z[i];
        p.torque_y[i] += s.torque_y[i];
        s.force_x[i] = s.force_z[i] = s.torque_y[i] = 0.0;
        if constexpr (Dim == 3) {
          p.force_y[i] += s.force_y[i];
          p.torque_x[i] += s.torque_x[i];
          p.torque_z[i] += s.torque_z[i];
          s.force_y[i] = s.torque_x[i] = s.torque_z[i] = 0.0;
        }
      }
    }
  }
}

}  // namespace dem
