// The force stage: body force, every listed pair through the contact law, per-thread reduction.
//
// Template over the law (what physics is compiled in) and UpdateHistory (false only for the
// first force evaluation of a run, which must see the stored history without advancing it).
//
// Pair loop, per pair c: reads pair_i, pair_j (8 B), positions and radii of i and j (64 B, mostly
// cache hits after the reorder along the cell order) and its history handle (4 B); a touching pair (about 1 in 7
// on data.chute) also reads velocities, spins and inverse masses (112 B) and reads and writes u_t
// in its chunk's pool (48 B). No race: thread t writes only its own chunk's handles and pool, its
// own deferred shares, and the force columns of the particles whose lowest naming chunk is its
// own (deferred_shares.hpp). Every particle's force is then the sum of its shares in pair order,
// the bits of one thread, whatever the thread count or the cut between chunks.
//
// Streaming: a particle's pairs all lie in rows at or below it, so once a thread's pair loop has
// passed a particle that only its chunk names, that particle's force is final; the thread
// integrates it right then (after_reduce), while its columns are still in cache, instead of in a
// second pass over all columns after the barrier. No later pair of any thread reads it: pairs of
// later rows name only later particles. The rest, the shared particles, follow the barrier.
#pragma once

#include <algorithm>
#include <chrono>
#include <memory>
#include <vector>
#include <cstddef>
#include <cstdint>

#include "integrators/body_force.hpp"
#include "integrators/velocity_verlet.hpp"
#include "kernel/cache_size.hpp"
#include "kernel/contact_table.hpp"
#include "kernel/deferred_shares.hpp"
#include "kernel/models/contact_kinematics.hpp"
#include "kernel/periodic_box.hpp"
#include "kernel/thread_range.hpp"
#include "kernel/simd_double8.hpp"
#include "kernel/touch_scan.hpp"

namespace dem {

template <int Dim>
inline Vec3 load_vec(const Column<double>& x, const Column<double>& y, const Column<double>& z,
                     std::size_t i) {
  if constexpr (Dim == 3) return {x[i], y[i], z[i]};
  return {x[i], 0.0, z[i]};
}

// Spin vector: 3D all axes, 2D only about y.
template <int Dim>
inline Vec3 load_spin(const Column<double>& x, const Column<double>& y, const Column<double>& z,
                      std::size_t i) {
  if constexpr (Dim == 3) return {x[i], y[i], z[i]};
  return {0.0, y[i], 0.0};
}

// Gather mode's reduction: particle i adds its column's results (as pair_j, in rows below i), then
// its row's (as pair_i): all its pairs in ascending pair order, whatever the thread count. That is
// the order scatter mode adds them in, so the two modes give the same bits.
template <int Dim>
void gather_pair_results(ParticleColumns<Dim>& p, const ContactTable& table, IndexRange own) {
  for (std::size_t i = own.begin; i < own.end; ++i) {
    Vec3 f{p.force_x[i], p.force_y[i], p.force_z[i]}, tq{p.torque_x[i], p.torque_y[i], p.torque_z[i]};
    for (std::uint32_t k = table.col_start[i]; k < table.col_start[i + 1]; ++k) {
      const std::uint32_t c = table.col_pairs[k];
      if (!table.touching(c)) continue;
      f += -table.pair_result[c].force_i;  // as scatter mode adds it: the same bits as f - force_i
      tq += table.pair_result[c].torque_j;
    }
    for (std::uint32_t c = table.row_start[i]; c < table.row_start[i + 1]; ++c) {
      if (!table.touching(c)) continue;
      f += table.pair_result[c].force_i;
      tq += table.pair_result[c].torque_i;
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

// No-op for callers that only want the forces.
struct NothingAfterReduce {
  void operator()(int, IndexRange) const {}
};

// How pair forces reach the particles.
//   scatter: each chunk adds both particles' shares into the columns, or defers them when a lower
//            chunk names the particle too (deferred_shares.hpp); fastest, and the same bits for
//            any thread count and any cut between chunks.
//   gather:  each pair's result is stored; each particle then sums its pairs in pair order. The
//            same bits as scatter mode, for 72 B more per pair and a second pass; kept as the
//            plain reference the streamed, deferred scatter path is checked against.
enum class ForceAccumulation { scatter, gather };

// reset_forces: start from the body force (false when the previous step's integration sweep has
// already reset them). after_reduce(t, range) runs on each thread right after it has reduced the
// forces of a block of its own slots (blocks in slot order), still inside the parallel region: the
// step puts its integration there.
template <int Dim, class Law, bool UpdateHistory, ForceAccumulation Mode = ForceAccumulation::scatter,
          class AfterReduce = NothingAfterReduce>
void compute_contact_forces(ParticleColumns<Dim>& p, const PeriodicBox& box, ContactTable& table, const Law& law,
                            double dt, const BodyForce& body, DeferredShares& deferred_shares, bool reset_forces = true,
                            AfterReduce&& after_reduce = {}) {
  const std::size_t n = p.size();
  const int threads = max_threads();
  if (table.chunks() != static_cast<std::size_t>(threads)) partition_chunks(table, threads);
  auto chunk_of = [&](int t) { return IndexRange{table.chunk_start[t], table.chunk_start[t + 1]}; };
  deferred_shares.resize(static_cast<std::size_t>(threads));
  if (table.chunk_seconds.size() != static_cast<std::size_t>(threads)) table.chunk_seconds.assign(threads, 0.0);
  const bool large = outgrows_cache(n);
  // Contacts that begin take the handles of ones that ended, wherever those were, so between
  // builds a chunk's pool scatters (after ~100 steps, 84 % of consecutive contacts' handles lie
  // more than 8 apart, 20 % more than 4096). Systems that outgrow the caches then read their u_t
  // from memory at random; every k_pack_every steps each chunk's pool is put back in pair order.
  // Measured on data.chute replicas, 2 threads, flow frame: 960k +5 % (Hooke), +16-25 % (Hertz);
  // at 32k, whose pool stays cached, it cost 17 %, so it is off there.
  constexpr std::uint32_t k_pack_every = 10;
  const std::uint32_t pack_every = table.pack_every > 0 ? table.pack_every : large ? k_pack_every : 0;
  bool pack = false;
  if constexpr (UpdateHistory && Law::k_has_history)
    if (pack_every > 0 && ++table.evaluations_since_pack >= pack_every) pack = true, table.evaluations_since_pack = 0;
#pragma omp parallel num_threads(threads)
  {
    const int t = thread_id();
    constexpr bool streaming = Mode == ForceAccumulation::scatter;
    const IndexRange own = streaming ? IndexRange{table.own_start[t], table.own_start[t + 1]}
                                     : split_range(n, threads, t);
    if (reset_forces) {
      for (std::size_t i = own.begin; i < own.end; ++i) reset_to_body_force(p, i, body);
#pragma omp barrier
    }
    const auto loop_began = std::chrono::steady_clock::now();
    double* __restrict column_fx = p.force_x.data();
    double* __restrict column_fy = p.force_y.data();
    double* __restrict column_fz = p.force_z.data();
    double* __restrict column_tx = p.torque_x.data();
    double* __restrict column_ty = p.torque_y.data();
    double* __restrict column_tz = p.torque_z.data();
    const std::uint16_t* __restrict first_chunk = table.first_chunk.data();
    // Column pointers in locals: the compiler then keeps them in registers instead of reloading
    // them from the columns after every store through column_fx..column_tz.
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
    // This chunk's pool and free list, moved onto the thread's stack for the loop: the vectors'
    // headers sit side by side in the table, so growing one in place would write a cache line
    // the other thread is writing too.
    std::vector<Vec3> pool;
    std::vector<std::uint32_t> free_handles;
    pool.swap(table.pools[t]);
    free_handles.swap(table.free_handles[t]);
    const IndexRange chunk = chunk_of(t);
    if (pack) pack_pool(pool, free_handles, history, chunk);
    ShareBuffer deferred;
    const bool may_defer = streaming && t > 0;
    if (may_defer) {
      std::swap(deferred, deferred_shares.chunks[t]);
      deferred.clear();
      deferred.reserve(table.deferred_sides[t]);  // rarely grows in the loop (sized at the partition)
    }
    const TouchScanInput scan{px, py, pz, radius, pair_i, pair_j, history, &free_handles, box.length_x, box.length_y};
    // Integrate (and, after the barrier, reduce) in blocks of slots, so that the integration
    // sweep finds the block's forces still in L1.
    constexpr std::size_t k_reduce_block = 512;
    // Streaming (scatter mode): this thread's particles that no other chunk names have their whole
    // force in the columns once the pair loop has passed their rows; they are integrated then, in
    // pieces of at least this many slots (or the rest of a run), while still in cache.
    constexpr std::size_t k_stream_piece = 128;
    constexpr std::size_t k_prefetch_ahead = 160;  // slots beyond the furthest j
    static const std::vector<IndexRange> k_none;
    const std::vector<IndexRange>& runs = streaming ? table.streamed[t] : k_none;
    std::size_t run = 0, next = 0;
    auto stream_below = [&](std::size_t done) {  // every particle below `done` has all its pairs done
      if constexpr (streaming) {
        while (run < runs.size()) {
          const IndexRange r = runs[run];
          const std::size_t b = std::max(next, r.begin), e = std::min(r.end, done);
          if (e < r.end && (e <= b || e - b < k_stream_piece)) return;
          for (std::size_t from = b; from < e; from += k_reduce_block) {
            const IndexRange part{from, std::min(from + k_reduce_block, e)};
            after_reduce(t, part);
          }
          next = e;
          if (e < r.end) return;
          ++run;
        }
      }
    };
    // Two passes per block of pairs. Pass 1 (touch_scan.hpp) finds the touching pairs (about 1 in
    // 7 on a dense chute) without a branch; pass 2 runs the law on those only. A branch on
    // "touching" would mispredict often and flush the pipeline, serialising the long sqrt and
    // divide chains of consecutive contacts; without it the out-of-order core overlaps them.
    [[maybe_unused]] const double uniform_radius = 0.5 * table.uniform_diameter;  // exact: the diameter is 2 R (SIMD path)
    const std::unique_ptr<TouchingBlock> hits(new TouchingBlock);  // default-initialised: no zeroing
    TouchingBlock& block_hits = *hits;
    // The partners j of a row reach up to a few strips' columns ahead of it, and that leading
    // edge is where each particle's columns are first touched in a step (later touches find them
    // cached). It advances steadily, one stream per column, more streams than the hardware
    // prefetcher follows: so the scan prefetches every column's lines up to the furthest j seen
    // and a little beyond, each line once, a few per group of eight pairs (touch_scan.hpp). Only
    // for systems whose step touches more than the last-level cache holds: on the AMD host (32 MiB
    // L3), 2 threads, data.chute replicas, +28 % at 256k and +18 % at 960k spheres against one
    // burst per block of pairs; at 32k, whose columns stay cached, it costs 2-5 %.
    const bool prefetch = Dim == 3 && large;
    const double* const prefetch_columns[] = {px, py, pz, vx, vy, vz, wx, wy, wz, column_fx, column_fy,
                                              column_fz, column_tx, column_ty, column_tz, inv_mass};
    LeadingEdgePrefetch edge{prefetch_columns, std::size(prefetch_columns),
                             chunk.begin < chunk.end ? std::size_t{pair_i[chunk.begin]} : n, n, k_prefetch_ahead, n / 8,
                             table.size()};
    for (std::size_t block = chunk.begin; block < chunk.end; block += k_touch_block) {
      stream_below(pair_i[block]);
      const std::size_t block_end = std::min(block + k_touch_block, chunk.end);
      if (prefetch)
        scan_touching<Dim, UpdateHistory, true>(scan, block, block_end, block_hits, table.uniform_diameter, &edge);
      else
        scan_touching<Dim, UpdateHistory>(scan, block, block_end, block_hits, table.uniform_diameter);
      // Adds one particle's share of a contact: into the columns if this is the lowest chunk naming
      // the particle (no other thread writes that particle's force in the loop), else deferred.
      auto add_share = [&](std::size_t q, const Vec3& f, const Vec3& tq) {
        if (may_defer && first_chunk[q] != t) {
          deferred.push_back({static_cast<ParticleIndex>(q), {f.x, f.y, f.z}, {tq.x, tq.y, tq.z}});
          return;
        }
        column_fx[q] += f.x;
        column_fz[q] += f.z;
        if constexpr (Dim == 3) column_fy[q] += f.y;
        if constexpr (Law::k_makes_torque) {
          column_ty[q] += tq.y;
          if constexpr (Dim == 3) {
            column_tx[q] += tq.x;
            column_tz[q] += tq.z;
          }
        }
      };
      // Keeps one contact's new history and adds its forces (into columns no other thread writes
      // in the loop, or this chunk's deferred shares).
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
        } else if constexpr (Mode == ForceAccumulation::gather) {
          // The gather step sums the pairs marked touching, so a contact new in this (first)
          // evaluation is marked too; with u_t = 0 either way, the next step treats it the same.
          if (handle == ContactTable::k_not_touching) handle = ContactTable::k_touching_without_history;
        }
        if constexpr (Mode == ForceAccumulation::gather) {
          table.pair_result[c] = res;
          return;
        }
        add_share(i, res.force_i, res.torque_i);
        add_share(j, -res.force_i, res.torque_j);
      };
#ifdef DEM_SIMD_DOUBLE8
      if constexpr (Dim == 3) {
        // Eight contacts at a time through the same law code on Double8 lanes; every 3D contact
        // takes this path (a short last group runs with idle lanes), so a contact's result never
        // depends on where a thread's chunk begins: gather mode stays thread-count independent.
        for (std::size_t m = 0; m < block_hits.count; m += 8) {
          const std::size_t lanes = std::min<std::size_t>(8, block_hits.count - m);
          const __mmask8 live = static_cast<__mmask8>((1u << lanes) - 1u);
          // The group's rows, partners and handles, lane by lane (idle lanes repeat lane 0), and
          // each column's eight values by eight loads (load8): faster than the gather instruction.
          alignas(32) std::uint32_t rows[8], partners[8];
          const double* shear_at[8];
          static constexpr double k_no_shear[3] = {0.0, 0.0, 0.0};
          const double* const base_u = reinterpret_cast<const double*>(pool.data());
          for (std::size_t l = 0; l < 8; ++l) {
            const std::size_t c = block + block_hits.slot[m + (l < lanes ? l : 0)];
            rows[l] = pair_i[c];
            partners[l] = pair_j[c];
            // Handles below k_touching_without_history point into the pool (3 doubles each).
            const std::uint32_t h = history[c];
            shear_at[l] = h < ContactTable::k_touching_without_history ? base_u + 3 * std::size_t{h} : k_no_shear;
          }
          // The rows lie in slot order: one or two loads and a permute per column where they span
          // fewer than 16 slots (SlotWindow). On data.chute (a counter over 1000 steps) a full
          // group spans at most 7 slots in half the groups and fewer than 16 in 96 % with Hertz;
          // with Hooke, which has fewer contacts, 13 and 62 %. Skylake-SP, 2 threads: force
          // stage 5 % faster with Hertz, 2 % with Hooke.
          const SlotWindow row_window(rows, lanes);
          // Inlined by force: GCC otherwise calls these out of line (13 % of the samples).
          auto gather_i = [&](const double* column) __attribute__((always_inline)) {
            return Double8(row_window.load(column));
          };
          auto gather_j = [&](const double* column) __attribute__((always_inline)) {
            return Double8(load8(partners, column));
          };
          ContactKinematicsT<Double8> k;
          k.r12 = {_mm512_maskz_loadu_pd(live, block_hits.r_x + m), _mm512_maskz_loadu_pd(live, block_hits.r_y + m),
                   _mm512_maskz_loadu_pd(live, block_hits.r_z + m)};
          // Idle lanes repeat lane 0's distance, so they compute finite numbers that are dropped.
          k.dist_sq = _mm512_mask_loadu_pd(_mm512_set1_pd(block_hits.dist_sq[m]), live, block_hits.dist_sq + m);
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
            store(block + block_hits.slot[m + l], rows[l], partners[l], Vec3{out[9][l], out[10][l], out[11][l]}, r);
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
    stream_below(own.end);
    table.pools[t].swap(pool);
    table.free_handles[t].swap(free_handles);
    if (may_defer) std::swap(deferred_shares.chunks[t], deferred);
    table.chunk_seconds[t] += std::chrono::duration<double>(std::chrono::steady_clock::now() - loop_began).count();
#pragma omp barrier
    // The rest: in scatter mode the particles other chunks name too, in gather mode all of them.
    const IndexRange* rests = streaming ? table.deferred[t].data() : &own;
    const std::size_t rest_count = streaming ? table.deferred[t].size() : 1;
    if constexpr (streaming) {
      // The deferred shares of this thread's rest (which lies in [lo, hi), in slot order), in
      // chunk order and each chunk's pair order: the pair order of all shares.
      if (rest_count > 0) {
        const std::size_t lo = rests[0].begin, hi = rests[rest_count - 1].end;
        for (std::size_t k = 1; k < static_cast<std::size_t>(threads); ++k)
          for (const DeferredShare& d : deferred_shares.chunks[k]) {
            if (d.slot < lo || d.slot >= hi) continue;
            column_fx[d.slot] += d.force[0];
            column_fz[d.slot] += d.force[2];
            if constexpr (Dim == 3) column_fy[d.slot] += d.force[1];
            if constexpr (Law::k_makes_torque) {
              column_ty[d.slot] += d.torque[1];
              if constexpr (Dim == 3) {
                column_tx[d.slot] += d.torque[0];
                column_tz[d.slot] += d.torque[2];
              }
            }
          }
      }
    }
    for (const IndexRange* rest = rests; rest != rests + rest_count; ++rest) {
      for (std::size_t block = rest->begin; block < rest->end; block += k_reduce_block) {
        const IndexRange part{block, std::min(block + k_reduce_block, rest->end)};
        if constexpr (Mode == ForceAccumulation::gather) gather_pair_results(p, table, part);
        after_reduce(t, part);
      }
    }
  }
}

}  // namespace dem
