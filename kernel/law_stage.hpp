// Pass 2 of the force loop: the contact law on a block's touching pairs (pass 1, the touch scan,
// found them: touch_scan.hpp). Eight contacts at a time on AVX-512 machines and four on AVX2
// ones (law_stage_lanes.hpp), in 3D and 2D; otherwise one at a time here. Either way each
// contact's new history and result go to `store(c, i, j, u_t, result)` in pair order.
//
// Per contact: reads velocities, spins, inverse masses and radii of i and j (up to 128 B, mostly
// cached after the reorder along the cell order) and its u_t (24 B).
#pragma once

#include <cstddef>
#include <cstdint>

#include "kernel/history_pool.hpp"
#include "kernel/law_stage_lanes.hpp"
#include "kernel/models/contact_kinematics.hpp"
#include "kernel/pair_loop_columns.hpp"
#include "kernel/touching_block.hpp"
#include "soa/particle_id.hpp"

namespace dem {

template <int Dim, class Law, bool UpdateHistory, class Store>
[[gnu::always_inline]] inline void law_on_hits_scalar(const PairLoopColumns& in, std::size_t block,
                                                      const TouchingBlock& hits, const HistoryPool& pool,
                                                      const Law& law, double dt, Store& store) {
  const double* __restrict vx = in.vel_x;
  const double* __restrict vy = in.vel_y;
  const double* __restrict vz = in.vel_z;
  const double* __restrict wx = in.omega_x;
  const double* __restrict wy = in.omega_y;
  const double* __restrict wz = in.omega_z;
  const double* __restrict radius = in.radius;
  const double* __restrict inv_mass = in.inv_mass;
  const std::uint32_t* __restrict history = in.history;
  for (std::size_t m = 0; m < hits.count; ++m) {
    const std::size_t c = block + hits.slot[m];
    const ParticleIndex i = in.pair_i[c], j = in.pair_j[c];
    ContactKinematics k;
    k.r12 = {hits.r_x[m], Dim == 3 ? hits.r_y[m] : 0.0, hits.r_z[m]};  // disks: the scan stores no y
    k.dist_sq = hits.dist_sq[m];
    k.radius_i = radius[i];
    k.radius_j = radius[j];
    k.inv_mass_i = inv_mass[i];
    k.inv_mass_j = inv_mass[j];
    if constexpr (Dim == 3) {
      k.v12 = {vx[i] - vx[j], vy[i] - vy[j], vz[i] - vz[j]};
      k.omega_i = {wx[i], wy[i], wz[i]};
      k.omega_j = {wx[j], wy[j], wz[j]};
    } else {
      k.v12 = {vx[i] - vx[j], 0.0, vz[i] - vz[j]};
      k.omega_i = {0.0, wy[i], 0.0};
      k.omega_j = {0.0, wy[j], 0.0};
    }
    Vec3 shear{};
    if constexpr (Law::k_has_history) {
      if (history[c] < k_touching_without_history) shear = pool.entries[history[c]];
    }
    ContactResult res;
    law.template evaluate<UpdateHistory>(k, shear, dt, res);
    store(c, i, j, shear, res);
  }
}

template <int Dim, class Law, bool UpdateHistory, class Store>
[[gnu::always_inline]] inline void law_on_hits(const PairLoopColumns& in, std::size_t block, const TouchingBlock& hits,
                                               const HistoryPool& pool, const Law& law, double dt, Store& store) {
#ifdef DEM_CONTACT_LANES
  // Every contact takes the lanes (a short last group runs with idle lanes), so a contact's
  // result never depends on where a thread's chunk begins: gather mode stays thread-count
  // independent.
  law_on_hits_lanes<Dim, Law, UpdateHistory>(in, block, hits, pool, law, dt, store);
#else
  law_on_hits_scalar<Dim, Law, UpdateHistory>(in, block, hits, pool, law, dt, store);
#endif
}

}  // namespace dem
