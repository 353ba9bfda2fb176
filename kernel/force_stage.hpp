// The force stage: body force, every listed pair through the contact law, the shares reduced into
// the particles, and (through after_reduce) each block of particles integrated once its force is
// final. One OpenMP parallel region; on each thread t:
//   1. reset its particles to the body force (first evaluation of a run only; later the previous
//      step's integration sweep has done it), then a barrier;
//   2. the pair loop over its chunk, block by block: touch scan (touch_scan.hpp), the law on the
//      touching pairs (law_stage.hpp), each contact's history kept in the chunk's pool
//      (history_pool.hpp) and its result handed to the accumulation policy
//      (force_accumulation.hpp); particles whose force is final are integrated as the loop
//      passes them (streamed_runs.hpp);
//   3. a barrier, then the rest of its particles reduced and integrated.
//
// Template over the law (what physics is compiled in), UpdateHistory (false only for the first
// force evaluation of a run, which must see the stored history without advancing it) and the
// accumulation policy.
//
// No race: thread t writes only its own chunk's handles and pool, its own deferred shares, and the
// force columns of the particles whose lowest naming chunk is its own (deferred_shares.hpp). Every
// particle's force is then the sum of its shares in pair order, the bits of one thread, whatever
// the thread count or the cut between chunks.
#pragma once

#include <algorithm>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <utility>
#include <vector>

#include "kernel/cache_size.hpp"
#include "kernel/contact_table.hpp"
#include "kernel/deferred_shares.hpp"
#include "kernel/force_accumulation.hpp"
#include "kernel/history_pool.hpp"
#include "kernel/law_stage.hpp"
#include "kernel/pair_loop_columns.hpp"
#include "kernel/primitives/body_force.hpp"
#include "kernel/primitives/periodic_box.hpp"
#include "kernel/primitives/thread_range.hpp"
#include "kernel/streamed_runs.hpp"
#include "kernel/touch_scan.hpp"

namespace dem {

// No-op for callers that only want the forces.
struct NothingAfterReduce {
  void operator()(int, IndexRange) const {}
};

// Keeps one contact's new history in the chunk's pool and hands its result to the accumulation.
template <class Law, bool UpdateHistory, class Accumulation>
struct ContactStore {
  std::uint32_t* __restrict history;
  HistoryPool& pool;
  Accumulation& accumulation;

  [[gnu::always_inline]] void operator()(std::size_t c, ParticleIndex i, ParticleIndex j, const Vec3& shear,
                                         const ContactResult& res) {
    std::uint32_t& handle = history[c];
    if constexpr (UpdateHistory) {
      if constexpr (Law::k_has_history)
        pool.keep(handle, shear);
      else
        handle = k_touching_without_history;
    } else if constexpr (Accumulation::k_marks_new_contacts) {
      if (handle == k_not_touching) handle = k_touching_without_history;
    }
    accumulation.add(c, i, j, res);
  }
};

// One thread's pair loop over its chunk (step 2 above).
template <int Dim, class Law, bool UpdateHistory, class Accumulation, class AfterReduce>
void pair_loop(const PairLoopColumns& in, const PeriodicBox& box, ContactTable& table, HistoryPool& pool,
               Accumulation& accumulation, const Law& law, double dt, int t, bool prefetch,
               const double* const* prefetch_columns, std::size_t prefetch_column_count, AfterReduce& after_reduce) {
  const std::size_t n = table.row_start.size() - 1;
  const IndexRange chunk = table.plan.chunk(t);
  static const std::vector<IndexRange> k_none;
  StreamedRuns streamed(Accumulation::k_streams ? table.plan.streamed[t] : k_none, t);
  const std::unique_ptr<TouchingBlock> hits(new TouchingBlock);  // default-initialised: no zeroing
  // The partners' leading edge (touch_scan.hpp): prefetched only for systems whose step touches
  // more than the last-level cache holds; where the columns stay cached it costs a few per cent.
  constexpr std::size_t k_prefetch_ahead = 160;  // slots beyond the furthest j
  LeadingEdgePrefetch edge{prefetch_columns, prefetch_column_count,
                           chunk.begin < chunk.end ? std::size_t{in.pair_i[chunk.begin]} : n, n, k_prefetch_ahead,
                           n / 8, table.size()};
  ContactStore<Law, UpdateHistory, Accumulation> store{in.history, pool, accumulation};
  for (std::size_t block = chunk.begin; block < chunk.end; block += k_touch_block) {
    if constexpr (Accumulation::k_streams) streamed.below(in.pair_i[block], after_reduce);
    const std::size_t block_end = std::min(block + k_touch_block, chunk.end);
    if (prefetch)
      scan_touching<Dim, UpdateHistory, true>(in, box, pool.free_handles, block, block_end, *hits, &edge);
    else
      scan_touching<Dim, UpdateHistory>(in, box, pool.free_handles, block, block_end, *hits);
    law_on_hits<Dim, Law, UpdateHistory>(in, block, *hits, pool, law, dt, store);
  }
  if constexpr (Accumulation::k_streams) streamed.below(accumulation.owned().end, after_reduce);
}

// reset_forces: start from the body force (false when the previous step's integration sweep has
// already reset them). after_reduce(t, range) runs on each thread right after it has reduced the
// forces of a block of its own slots (blocks in slot order), still inside the parallel region: the
// step puts its integration there.
template <int Dim, class Law, bool UpdateHistory, ForceAccumulation Mode = ForceAccumulation::scatter,
          class AfterReduce = NothingAfterReduce>
void compute_contact_forces(ParticleColumns<Dim>& p, const PeriodicBox& box, ContactTable& table, const Law& law,
                            double dt, const BodyForce& body, DeferredShares& deferred_shares, bool reset_forces = true,
                            AfterReduce&& after_reduce = {}) {
  using Accumulation = AccumulationPolicy<Mode, Dim, Law::k_makes_torque>;
  const std::size_t n = p.size();
  const int threads = max_threads();
  if (table.chunks() != static_cast<std::size_t>(threads)) partition_chunks(table, threads);
  deferred_shares.resize(static_cast<std::size_t>(threads));
  if (table.plan.chunk_seconds.size() != static_cast<std::size_t>(threads)) table.plan.chunk_seconds.assign(threads, 0.0);
  const bool large = outgrows_cache(n);
  bool pack = false;
  if constexpr (UpdateHistory && Law::k_has_history) pack = table.pack.due(large);
  const PairLoopColumns in(p, table);
  // Every column a step first touches at the partners' leading edge, for the prefetch.
  const double* const prefetch_columns[] = {in.pos_x,        in.pos_y,        in.pos_z,         in.vel_x,
                                            in.vel_y,        in.vel_z,        in.omega_x,       in.omega_y,
                                            in.omega_z,      p.force_x.data(), p.force_y.data(), p.force_z.data(),
                                            p.torque_x.data(), p.torque_y.data(), p.torque_z.data(), in.inv_mass};
  const bool prefetch = Dim == 3 && large;
#pragma omp parallel num_threads(threads)
  {
    const int t = thread_id();
    Accumulation accumulation(p, table, deferred_shares, t, threads);
    if (reset_forces) {
      const IndexRange own = accumulation.owned();
      for (std::size_t i = own.begin; i < own.end; ++i)
        reset_to_body_force<Dim>(p.force_x.data(), p.force_y.data(), p.force_z.data(), p.torque_x.data(),
                            p.torque_y.data(), p.torque_z.data(), i, p.inv_mass[i], p.mass[i], body);
#pragma omp barrier
    }
    const auto loop_began = std::chrono::steady_clock::now();
    // The chunk's pool, moved onto the thread's stack for the loop: the pools sit side by side in
    // the table, so growing one in place would write a cache line the other thread is writing too.
    HistoryPool pool;
    std::swap(pool, table.pools[t]);
    if (pack) pool.pack(in.history, table.plan.chunk(t));
    pair_loop<Dim, Law, UpdateHistory>(in, box, table, pool, accumulation, law, dt, t, prefetch, prefetch_columns,
                                       std::size(prefetch_columns), after_reduce);
    std::swap(table.pools[t], pool);
    accumulation.end_loop();
    table.plan.chunk_seconds[t] +=
        std::chrono::duration<double>(std::chrono::steady_clock::now() - loop_began).count();
#pragma omp barrier
    accumulation.reduce_rest(after_reduce);
  }
}

}  // namespace dem
