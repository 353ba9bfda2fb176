// The contact law on several touching contacts at a time, on the build's lanes (ContactLanes:
// Double8 with AVX-512, Double4 with AVX2): gather each column's values, evaluate the same law code
// as the scalar path (written over a number type), scatter the results lane by lane through
// `store` in pair order. Defined only where lanes are (contact_lanes.hpp).
//
// Per group: the rows, partners and handles lane by lane (idle lanes repeat lane 0), and each
// column's values by scalar loads paired into vectors (Lanes::gather), which for Double8 is
// faster than the gather instruction on the hosts measured (bench/bench_gather.cpp). The rows lie
// in slot order: on Double8 one or two loads and a permute per column where they span fewer than
// 16 slots (SlotWindow), which holds for most groups on a dense chute; on Double4 one masked load
// and a permute where they span fewer than 4 (SlotWindow4).
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>

#include "kernel/history_pool.hpp"
#include "kernel/models/contact_kinematics.hpp"
#include "kernel/pair_loop_columns.hpp"
#include "kernel/contact_lanes.hpp"
#include "kernel/touching_block.hpp"

#ifdef DEM_CONTACT_LANES
namespace dem {

// Each lane's result and new u_t to `store`, in pair order. Disks: force and u_t in x-z, torque
// about y; the other parts are zeros that no column takes (u_t's y is +0 exactly, as the law
// leaves it), so they are neither stored nor read.
template <int Dim, class Lanes, class Store>
[[gnu::always_inline]] inline void hand_over_lanes(const ContactResultT<Lanes>& res, const Vec3T<Lanes>& shear,
                                                   std::size_t lanes, std::size_t block, const std::uint32_t* slot,
                                                   const std::uint32_t* rows, const std::uint32_t* partners,
                                                   Store& store) {
  constexpr std::size_t W = Lanes::k_width;
  alignas(64) double out[12][W];
  const Lanes* parts[12] = {&res.force_i.x,  &res.force_i.y,  &res.force_i.z,  &res.torque_i.x,
                            &res.torque_i.y, &res.torque_i.z, &res.torque_j.x, &res.torque_j.y,
                            &res.torque_j.z, &shear.x,        &shear.y,        &shear.z};
  constexpr bool k_planar[12] = {true, false, true, false, true, false, false, true, false, true, false, true};
  for (int q = 0; q < 12; ++q)
    if (Dim == 3 || k_planar[q]) parts[q]->store(out[q]);
  for (std::size_t l = 0; l < lanes; ++l) {
    if constexpr (Dim == 3) {
      const ContactResult r{{out[0][l], out[1][l], out[2][l]}, {out[3][l], out[4][l], out[5][l]},
                            {out[6][l], out[7][l], out[8][l]}};
      store(block + slot[l], rows[l], partners[l], Vec3{out[9][l], out[10][l], out[11][l]}, r);
    } else {
      const ContactResult r{{out[0][l], 0.0, out[2][l]}, {0.0, out[4][l], 0.0}, {0.0, out[7][l], 0.0}};
      store(block + slot[l], rows[l], partners[l], Vec3{out[9][l], 0.0, out[11][l]}, r);
    }
  }
}

template <int Dim, class Law, bool UpdateHistory, class Store, class Lanes = ContactLanes>
[[gnu::always_inline]] inline void law_on_hits_lanes(const PairLoopColumns& in, std::size_t block,
                                                     const TouchingBlock& hits, const HistoryPool& pool,
                                                     const Law& law, double dt, Store& store) {
  constexpr std::size_t W = Lanes::k_width;
  const double* __restrict vx = in.vel_x;
  const double* __restrict vy = in.vel_y;
  const double* __restrict vz = in.vel_z;
  const double* __restrict wx = in.omega_x;
  const double* __restrict wy = in.omega_y;
  const double* __restrict wz = in.omega_z;
  const double* __restrict radius = in.radius;
  const double* __restrict inv_mass = in.inv_mass;
  const ParticleIndex* __restrict pair_i = in.pair_i;
  const ParticleIndex* __restrict pair_j = in.pair_j;
  const std::uint32_t* __restrict history = in.history;
  const double uniform_radius = in.uniform_radius;
  for (std::size_t m = 0; m < hits.count; m += W) {
    const std::size_t lanes = std::min<std::size_t>(W, hits.count - m);
    alignas(32) std::uint32_t rows[W], partners[W];
    const double* shear_at[W];
    static constexpr double k_no_shear[3] = {0.0, 0.0, 0.0};
    const double* const base_u = reinterpret_cast<const double*>(pool.entries.data());
    for (std::size_t l = 0; l < W; ++l) {
      const std::size_t c = block + hits.slot[m + (l < lanes ? l : 0)];
      rows[l] = pair_i[c];
      partners[l] = pair_j[c];
      // Handles below k_touching_without_history point into the pool (3 doubles each).
      const std::uint32_t h = history[c];
      shear_at[l] = h < k_touching_without_history ? base_u + 3 * std::size_t{h} : k_no_shear;
    }
    const typename Lanes::Rows row_window(rows, lanes);
    // Inlined by force: GCC otherwise calls these out of line.
    auto gather_i = [&](const double* column) __attribute__((always_inline)) { return row_window.load(column); };
    auto gather_j = [&](const double* column) __attribute__((always_inline)) {
      return Lanes::gather(partners, column);
    };
    ContactKinematicsT<Lanes> k;
    k.r12 = {Lanes::load_first(hits.r_x + m, lanes, 0.0),
             Dim == 3 ? Lanes::load_first(hits.r_y + m, lanes, 0.0) : Lanes(0.0),  // disks: the scan stores no y
             Lanes::load_first(hits.r_z + m, lanes, 0.0)};
    // Idle lanes repeat lane 0's distance, so they compute finite numbers that are dropped.
    k.dist_sq = Lanes::load_first(hits.dist_sq + m, lanes, hits.dist_sq[m]);
    if (uniform_radius > 0.0) {  // monodisperse: two gathers fewer (the same doubles)
      k.radius_i = k.radius_j = Lanes(uniform_radius);
    } else {
      k.radius_i = gather_i(radius);
      k.radius_j = gather_j(radius);
    }
    k.inv_mass_i = gather_i(inv_mass);
    k.inv_mass_j = gather_j(inv_mass);
    if constexpr (Dim == 3) {
      k.v12 = {gather_i(vx) - gather_j(vx), gather_i(vy) - gather_j(vy), gather_i(vz) - gather_j(vz)};
      k.omega_i = {gather_i(wx), gather_i(wy), gather_i(wz)};
      k.omega_j = {gather_j(wx), gather_j(wy), gather_j(wz)};
    } else {  // disks move in x-z and spin about y: the other columns are not read
      k.v12 = {gather_i(vx) - gather_j(vx), Lanes(0.0), gather_i(vz) - gather_j(vz)};
      k.omega_i = {Lanes(0.0), gather_i(wy), Lanes(0.0)};
      k.omega_j = {Lanes(0.0), gather_j(wy), Lanes(0.0)};
    }
    Vec3T<Lanes> shear;
    if constexpr (Law::k_has_history)
      shear = {Lanes::from_rows(shear_at, 0), Lanes::from_rows(shear_at, 1), Lanes::from_rows(shear_at, 2)};
    ContactResultT<Lanes> res;
    law.template evaluate<UpdateHistory>(k, shear, dt, res);
    hand_over_lanes<Dim>(res, shear, lanes, block, hits.slot + m, rows, partners, store);
  }
}

}  // namespace dem
#endif
