// The force stage: body force, every listed pair through the contact law, per-thread reduction.
//
// Template over the law (what physics is compiled in) and UpdateHistory (false only for the
// first force evaluation of a run, which must see the stored history without advancing it).
//
// Pair loop, per pair c: reads pair_i, pair_j (8 B), positions and radii of i and j (64 B, mostly
// cache hits after the reorder along the cell order) and its history handle (4 B); a touching pair (about 1 in 7
// on data.chute) also reads velocities, spins and inverse masses (112 B) and reads and writes u_t
// in its chunk's pool (48 B). No race: thread t writes only its own chunk's handles and pool and
// its own slab (thread 0: the force columns, which no thread reads here).
#pragma once

#include <algorithm>
#include <vector>
#include <cstddef>
#include <cstdint>

#include "integrators/body_force.hpp"
#include "integrators/velocity_verlet.hpp"
#include "kernel/contact_table.hpp"
#include "kernel/force_slabs.hpp"
#include "kernel/models/contact_kinematics.hpp"
#include "kernel/periodic_box.hpp"
#include "kernel/thread_range.hpp"
#include "kernel/simd_double8.hpp"
#include "kernel/touch_scan.hpp"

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

// Gather mode's reduction: particle i adds its row's results (as pair_i), then its column's (as
// pair_j), each in ascending pair order, whatever the thread count.
template <int Dim>
void gather_pair_results(ParticleColumns<Dim>& p, const ContactTable& table, IndexRange own) {
  for (std::size_t i = own.begin; i < own.end; ++i) {
    Vec3 f{p.force_x[i], p.force_y[i], p.force_z[i]}, tq{p.torque_x[i], p.torque_y[i], p.torque_z[i]};
    for (std::uint32_t c = table.row_start[i]; c < table.row_start[i + 1]; ++c) {
      if (!table.touching(c)) continue;
      f += table.pair_result[c].force_i;
      tq += table.pair_result[c].torque_i;
    }
    for (std::uint32_t k = table.col_start[i]; k < table.col_start[i + 1]; ++k) {
      const std::uint32_t c = table.col_pairs[k];
      if (!table.touching(c)) continue;
      f -= table.pair_result[c].force_i;
      tq += table.pair_result[c].torque_j;
    }
    p.force_x[i] = f.x;
    p.force_z[i] = f.z;
    p.torque_y[i] = tq.y;
    if constexpr (Dim == 3) {
      p.force_y[i] = f.y;
      p.torque_x[i] = tq.x;
      p.torque_z[i] = tq.z;
    }
  }
}

// Particle ranges for the reduction-and-sweep phase, of equal estimated cost: a particle costs
// 1 for the integration sweep plus 0.75 for each slab that covers it (measured on data.chute:
// 5.3 ns and 3.9 ns). With two threads the second would otherwise sum the first's whole slab on
// top of an equal share of the sweep. Boundaries at multiples of 8 slots (one cache line).
inline std::vector<std::size_t> split_by_sweep_cost(std::size_t n, int threads, const ForceSlabs& slabs) {
  constexpr double k_slab_cost = 0.75;
  auto covering = [&](std::size_t i) {
    int k = 0;
    for (const ForceSlab& s : slabs.slabs) k += i >= s.base && i < s.base + s.force_x.size();
    return k;
  };
  // The cover count changes only at slab ends: walk those pieces.
  std::vector<std::size_t> edges{0, n};
  for (const ForceSlab& s : slabs.slabs) {
    edges.push_back(std::min(n, s.base));
    edges.push_back(std::min(n, s.base + s.force_x.size()));
  }
  std::sort(edges.begin(), edges.end());
  double total = 0.0;
  for (std::size_t e = 0; e + 1 < edges.size(); ++e)
    total += static_cast<double>(edges[e + 1] - edges[e]) * (1.0 + k_slab_cost * covering(edges[e]));
  std::vector<std::size_t> start(static_cast<std::size_t>(threads) + 1, n);
  start[0] = 0;
  double cost = 0.0;
  int next = 1;
  for (std::size_t e = 0; e + 1 < edges.size() && next < threads; ++e) {
    const double per = 1.0 + k_slab_cost * covering(edges[e]);
    const double piece = static_cast<double>(edges[e + 1] - edges[e]) * per;
    while (next < threads && cost + piece >= total * next / threads) {
      std::size_t cut = edges[e] + static_cast<std::size_t>((total * next / threads - cost) / per);
      cut -= cut % 8;
      start[next] = std::max(cut, start[next - 1]);
      ++next;
    }
    cost += piece;
  }
  return start;
}

// No-op for callers that only want the forces.
struct NothingAfterReduce {
  void operator()(int, IndexRange) const {}
};

// How pair forces reach the particles.
//   slabs:  each thread adds both particles' shares into its own slab, then slabs are summed per
//           particle (fastest; bitwise repeatable for a fixed thread count).
//   gather: each pair's result is stored; each particle then sums its pairs in pair order (its
//           row, then its column). The same bits for any thread count, for 72 B more per pair.
enum class ForceAccumulation { slabs, gather };

// reset_forces: start from the body force (false when the previous step's integration sweep has
// already reset them). after_reduce(t, range) runs on each thread right after it has reduced the
// forces of a block of its own slots (blocks in slot order), still inside the parallel region: the
// step puts its integration there.
template <int Dim, class Law, bool UpdateHistory, ForceAccumulation Mode = ForceAccumulation::slabs,
          class AfterReduce = NothingAfterReduce>
void compute_contact_forces(ParticleColumns<Dim>& p, const PeriodicBox& box, ContactTable& table, const Law& law,
                            double dt, const BodyForce& body, ForceSlabs& slabs, bool reset_forces = true,
                            AfterReduce&& after_reduce = {}) {
  const std::size_t n = p.size();
  const int threads = max_threads();
  slabs.resize(threads);
  if (table.chunks() != static_cast<std::size_t>(threads)) partition_chunks(table, threads);
  auto chunk_of = [&](int t) { return IndexRange{table.chunk_start[t], table.chunk_start[t + 1]}; };
  if constexpr (Mode == ForceAccumulation::slabs) {
    for (int t = 1; t < threads; ++t) {
      const IndexRange chunk = chunk_of(t);
      slabs.slabs[t - 1].cover(chunk.begin < chunk.end ? table.pair_i[chunk.begin] : n, n);
    }
  }
  const std::vector<std::size_t> own_start = Mode == ForceAccumulation::slabs
                                                  ? split_by_sweep_cost(n, threads, slabs)
                                                  : std::vector<std::size_t>{};
#pragma omp parallel num_threads(threads)
  {
    const int t = thread_id();
    const IndexRange own = Mode == ForceAccumulation::slabs ? IndexRange{own_start[t], own_start[t + 1]}
                                                            : split_range(n, threads, t);
    if (reset_forces) {
      for (std::size_t i = own.begin; i < own.end; ++i) reset_to_body_force(p, i, body);
#pragma omp barrier
    }
    ForceSlab* slab = t == 0 || Mode == ForceAccumulation::gather ? nullptr : &slabs.slabs[t - 1];
    const std::size_t base = slab ? slab->base : 0;  // slot i is entry i - base of fx..tz
    double* __restrict fx = slab ? slab->force_x.data() : p.force_x.data();
    double* __restrict fy = slab ? slab->force_y.data() : p.force_y.data();
    double* __restrict fz = slab ? slab->force_z.data() : p.force_z.data();
    double* __restrict tx = slab ? slab->torque_x.data() : p.torque_x.data();
    double* __restrict ty = slab ? slab->torque_y.data() : p.torque_y.data();
    double* __restrict tz = slab ? slab->torque_z.data() : p.torque_z.data();
    // Column pointers in locals: the compiler then keeps them in registers instead of reloading
    // them from the columns after every store through fx..tz.
    const double* __restrict px = p.pos_x.data();
    const double* __restrict py = p.pos_y.data();
    const double* __restrict pz = p.pos_z.data();
    const double* __restrict vx = p.vel_x.data();
    const double* __restrict vy = p.vel_y.data();
    const double* __restrict vz = p.vel_z.data();
    const double* __restrict wx = p.omega_x.data();
    const double* __restrict wy = p.omega_y.data();
    const double* __restrict wz = p.omega_z.data();
    const double* __restrict radius = p.radius.data();
    const double* __restrict inv_mass = p.inv_mass.data();
    const ParticleIndex* __restrict pair_i = table.pair_i.data();
    const ParticleIndex* __restrict pair_j = table.pair_j.data();
    std::uint32_t* __restrict history = table.history.data();
    std::vector<Vec3>& pool = table.pools[t];
    std::vector<std::uint32_t>& free_handles = table.free_handles[t];
    const TouchScanInput scan{px, py, pz, radius, pair_i, pair_j, history, &free_handles, box.length_x, box.length_y};
    std::size_t touched_begin = n, touched_end = 0;
    const IndexRange chunk = chunk_of(t);
    // Two passes per block of pairs. Pass 1 (touch_scan.hpp) finds the touching pairs (about 1 in
    // 7 on a dense chute) without a branch; pass 2 runs the law on those only. A branch on
    // "touching" would mispredict often and flush the pipeline, serialising the long sqrt and
    // divide chains of consecutive contacts; without it the out-of-order core overlaps them.
    TouchingBlock block_hits;
    for (std::size_t block = chunk.begin; block < chunk.end; block += k_touch_block) {
      scan_touching<Dim, UpdateHistory>(scan, block, std::min(block + k_touch_block, chunk.end), block_hits,
                                        table.uniform_diameter);
      // Keeps one contact's new history and adds its forces (thread-private: slab or column).
      auto store = [&](std::size_t c, ParticleIndex i, ParticleIndex j, const Vec3& shear, const ContactResult& res) {
        std::uint32_t& handle = history[c];
        if constexpr (UpdateHistory) {
          if constexpr (Law::k_has_history) {
            if (handle < ContactTable::k_touching_without_history) {
              pool[handle] = shear;
            } else if (!free_handles.empty()) {  // a new contact: its u_t began at zero this step
              handle = free_handles.back();
              free_handles.pop_back();
              pool[handle] = shear;
            } else {
              pool.push_back(shear);
              handle = static_cast<std::uint32_t>(pool.size() - 1);
            }
          } else {
            handle = ContactTable::k_touching_without_history;
          }
        }
        if constexpr (Mode == ForceAccumulation::gather) {
          table.pair_result[c] = res;
          return;
        }
        const std::size_t si = i - base, sj = j - base;
        fx[si] += res.force_i.x;
        fz[si] += res.force_i.z;
        fx[sj] -= res.force_i.x;
        fz[sj] -= res.force_i.z;
        if constexpr (Dim == 3) {
          fy[si] += res.force_i.y;
          fy[sj] -= res.force_i.y;
        }
        if constexpr (Law::k_makes_torque) {
          ty[si] += res.torque_i.y;
          ty[sj] += res.torque_j.y;
          if constexpr (Dim == 3) {
            tx[si] += res.torque_i.x;
            tz[si] += res.torque_i.z;
            tx[sj] += res.torque_j.x;
            tz[sj] += res.torque_j.z;
          }
        }
        touched_begin = std::min<std::size_t>(touched_begin, i);
        touched_end = std::max<std::size_t>(touched_end, j + 1);
      };
#ifdef DEM_SIMD_DOUBLE8
      if constexpr (Dim == 3) {
        // Eight contacts at a time through the same law code on Double8 lanes; every 3D contact
        // takes this path (a short last group runs with idle lanes), so a contact's result never
        // depends on where a thread's chunk begins: gather mode stays thread-count independent.
        for (std::size_t m = 0; m < block_hits.count; m += 8) {
          const std::size_t lanes = std::min<std::size_t>(8, block_hits.count - m);
          const __mmask8 live = static_cast<__mmask8>((1u << lanes) - 1u);
          alignas(32) std::int32_t lane_i[8], lane_j[8], lane_h[8];
          std::size_t lane_c[8];
          for (std::size_t l = 0; l < 8; ++l) {
            const std::size_t c = block + block_hits.slot[m + (l < lanes ? l : 0)];
            lane_c[l] = c;
            lane_i[l] = static_cast<std::int32_t>(pair_i[c]);
            lane_j[l] = static_cast<std::int32_t>(pair_j[c]);
            lane_h[l] = Law::k_has_history && history[c] < ContactTable::k_touching_without_history
                            ? static_cast<std::int32_t>(3 * history[c])
                            : -1;
          }
          const __m256i vi = _mm256_load_si256(reinterpret_cast<const __m256i*>(lane_i));
          const __m256i vj = _mm256_load_si256(reinterpret_cast<const __m256i*>(lane_j));
          auto gather = [](__m256i index, const double* column) { return Double8(gather8(index, column)); };
          ContactKinematicsT<Double8> k;
          k.r12 = {_mm512_maskz_loadu_pd(live, block_hits.r_x + m), _mm512_maskz_loadu_pd(live, block_hits.r_y + m),
                   _mm512_maskz_loadu_pd(live, block_hits.r_z + m)};
          // Idle lanes repeat lane 0's distance, so they compute finite numbers that are dropped.
          k.dist_sq = _mm512_mask_loadu_pd(_mm512_set1_pd(block_hits.dist_sq[m]), live, block_hits.dist_sq + m);
          k.radius_i = gather(vi, radius);
          k.radius_j = gather(vj, radius);
          k.inv_mass_i = gather(vi, inv_mass);
          k.inv_mass_j = gather(vj, inv_mass);
          k.v12 = {gather(vi, vx) - gather(vj, vx), gather(vi, vy) - gather(vj, vy), gather(vi, vz) - gather(vj, vz)};
          k.omega_i = {gather(vi, wx), gather(vi, wy), gather(vi, wz)};
          k.omega_j = {gather(vj, wx), gather(vj, wy), gather(vj, wz)};
          Vec3T<Double8> shear;
          if constexpr (Law::k_has_history) {
            const __m256i vh = _mm256_load_si256(reinterpret_cast<const __m256i*>(lane_h));
            const __mmask8 kept = _mm256_cmpge_epi32_mask(vh, _mm256_setzero_si256());
            const double* base_u = reinterpret_cast<const double*>(pool.data());
            const __m512d zero = _mm512_setzero_pd();
            shear = {_mm512_mask_i32gather_pd(zero, kept, vh, base_u, 8),
                     _mm512_mask_i32gather_pd(zero, kept, vh, base_u + 1, 8),
                     _mm512_mask_i32gather_pd(zero, kept, vh, base_u + 2, 8)};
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
            store(lane_c[l], pair_i[lane_c[l]], pair_j[lane_c[l]], Vec3{out[9][l], out[10][l], out[11][l]}, r);
          }
        }
        continue;
      }
#endif
      for (std::size_t m = 0; m < block_hits.count; ++m) {
        const std::size_t c = block + block_hits.slot[m];
        const ParticleIndex i = pair_i[c], j = pair_j[c];
        ContactKinematics k;
        k.r12 = {block_hits.r_x[m], block_hits.r_y[m], block_hits.r_z[m]};
        k.dist_sq = block_hits.dist_sq[m];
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
          if (history[c] < ContactTable::k_touching_without_history) shear = pool[history[c]];
        }
        ContactResult res;
        law.template evaluate<UpdateHistory>(k, shear, dt, res);
        store(c, i, j, shear, res);
      }
    }
    if (slab) {
      slab->touched_begin = touched_begin;
      slab->touched_end = std::max(touched_begin, touched_end);
    }
#pragma omp barrier
    // Reduce and hand over in blocks of slots, so that the integration sweep finds the block's
    // forces still in L1 instead of streaming the force columns from memory a second time.
    constexpr std::size_t k_reduce_block = 512;
    for (std::size_t block = own.begin; block < own.end; block += k_reduce_block) {
      const IndexRange part{block, std::min(block + k_reduce_block, own.end)};
      if constexpr (Mode == ForceAccumulation::gather) {
        gather_pair_results(p, table, part);
      } else {
        for (ForceSlab& s : slabs.slabs) {
          const std::size_t begin = std::max(part.begin, s.touched_begin);
          const std::size_t end = std::min(part.end, s.touched_end);
          for (std::size_t i = begin; i < end; ++i) {
            const std::size_t k = i - s.base;
            p.force_x[i] += s.force_x[k];
            p.force_z[i] += s.force_z[k];
            p.torque_y[i] += s.torque_y[k];
            s.force_x[k] = s.force_z[k] = s.torque_y[k] = 0.0;
            if constexpr (Dim == 3) {
              p.force_y[i] += s.force_y[k];
              p.torque_x[i] += s.torque_x[k];
              p.torque_z[i] += s.torque_z[k];
              s.force_y[k] = s.torque_x[k] = s.torque_z[k] = 0.0;
            }
          }
        }
      }
      after_reduce(t, part);
    }
  }
}

}  // namespace dem
