// The contact law on eight touching contacts at a time, on AVX-512 Double8 lanes: gather each
// column's eight values, evaluate the same law code as the scalar path (written over a number
// type), scatter the results lane by lane through `store` in pair order. Defined only where
// AVX-512 is (simd_double8.hpp).
//
// Per group of eight: the rows, partners and handles lane by lane (idle lanes repeat lane 0), and
// each column's eight values by eight scalar loads paired into vectors (load8), which is faster
// than the gather instruction on the hosts measured (bench/bench_gather.cpp). The rows lie in slot
// order: one or two loads and a permute per column where they span fewer than 16 slots
// (SlotWindow), which holds for most groups on a dense chute.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>

#include "kernel/history_pool.hpp"
#include "kernel/models/contact_kinematics.hpp"
#include "kernel/pair_loop_columns.hpp"
#include "kernel/simd_double8.hpp"
#include "kernel/touch_scan.hpp"

#ifdef DEM_SIMD_DOUBLE8
namespace dem {

template <class Law, bool UpdateHistory, class Store>
[[gnu::always_inline]] inline void law_on_hits_lanes(const PairLoopColumns& in, std::size_t block,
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
  const ParticleIndex* __restrict pair_i = in.pair_i;
  const ParticleIndex* __restrict pair_j = in.pair_j;
  const std::uint32_t* __restrict history = in.history;
  const double uniform_radius = in.uniform_radius;
  for (std::size_t m = 0; m < hits.count; m += 8) {
    const std::size_t lanes = std::min<std::size_t>(8, hits.count - m);
    const __mmask8 live = static_cast<__mmask8>((1u << lanes) - 1u);
    alignas(32) std::uint32_t rows[8], partners[8];
    const double* shear_at[8];
    static constexpr double k_no_shear[3] = {0.0, 0.0, 0.0};
    const double* const base_u = reinterpret_cast<const double*>(pool.entries.data());
    for (std::size_t l = 0; l < 8; ++l) {
      const std::size_t c = block + hits.slot[m + (l < lanes ? l : 0)];
      rows[l] = pair_i[c];
      partners[l] = pair_j[c];
      // Handles below k_touching_without_history point into the pool (3 doubles each).
      const std::uint32_t h = history[c];
      shear_at[l] = h < k_touching_without_history ? base_u + 3 * std::size_t{h} : k_no_shear;
    }
    const SlotWindow row_window(rows, lanes);
    // Inlined by force: GCC otherwise calls these out of line.
    auto gather_i = [&](const double* column) __attribute__((always_inline)) {
      return Double8(row_window.load(column));
    };
    auto gather_j = [&](const double* column) __attribute__((always_inline)) {
      return Double8(load8(partners, column));
    };
    ContactKinematicsT<Double8> k;
    k.r12 = {_mm512_maskz_loadu_pd(live, hits.r_x + m), _mm512_maskz_loadu_pd(live, hits.r_y + m),
             _mm512_maskz_loadu_pd(live, hits.r_z + m)};
    // Idle lanes repeat lane 0's distance, so they compute finite numbers that are dropped.
    k.dist_sq = _mm512_mask_loadu_pd(_mm512_set1_pd(hits.dist_sq[m]), live, hits.dist_sq + m);
    if (uniform_radius > 0.0) {  // monodisperse: two gathers fewer (the same doubles)
      k.radius_i = k.radius_j = Double8(_mm512_set1_pd(uniform_radius));
    } else {
      k.radius_i = gather_i(radius);
      k.radius_j = gather_j(radius);
    }
    k.inv_mass_i = gather_i(inv_mass);
    k.inv_mass_j = gather_j(inv_mass);
    k.v12 = {gather_i(vx) - gather_j(vx), gather_i(vy) - gather_j(vy), gather_i(vz) - gather_j(vz)};
    k.omega_i = {gather_i(wx), gather_i(wy), gather_i(wz)};
    k.omega_j = {gather_j(wx), gather_j(wy), gather_j(wz)};
    Vec3T<Double8> shear;
    if constexpr (Law::k_has_history) {
      auto shear_part = [&](std::size_t axis) __attribute__((always_inline)) {
        return Double8(_mm512_setr_pd(shear_at[0][axis], shear_at[1][axis], shear_at[2][axis], shear_at[3][axis],
                                      shear_at[4][axis], shear_at[5][axis], shear_at[6][axis], shear_at[7][axis]));
      };
      shear = {shear_part(0), shear_part(1), shear_part(2)};
    }
    ContactResultT<Double8> res;
    law.template evaluate<UpdateHistory>(k, shear, dt, res);
    alignas(64) double out[12][8];
    const Double8* parts[12] = {&res.force_i.x,  &res.force_i.y,  &res.force_i.z,  &res.torque_i.x,
                                &res.torque_i.y, &res.torque_i.z, &res.torque_j.x, &res.torque_j.y,
                                &res.torque_j.z, &shear.x,        &shear.y,        &shear.z};
    for (int q = 0; q < 12; ++q) _mm512_store_pd(out[q], parts[q]->v);
    for (std::size_t l = 0; l < lanes; ++l) {
      const ContactResult r{{out[0][l], out[1][l], out[2][l]}, {out[3][l], out[4][l], out[5][l]},
                            {out[6][l], out[7][l], out[8][l]}};
      store(block + hits.slot[m + l], rows[l], partners[l], Vec3{out[9][l], out[10][l], out[11][l]}, r);
    }
  }
}

}  // namespace dem
#endif
