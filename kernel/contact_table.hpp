// The contact-pair table: every candidate pair (closer than R_i + R_j + skin at the last build)
// once, grouped by pair_i in slot order (CSR rows), and the tangential history of the pairs that
// touch.
//
// History is compact: only about 1 listed pair in 7 touches on a dense chute, so u_t lives in
// per-chunk pools and each pair holds a 4-byte handle (an index into its chunk's pool, or
// k_not_touching). The force loop gives a pair that starts touching a new pool entry (u_t = 0,
// the paper's rule) and drops the handle of one that stops; the pools are compacted at every
// build. Thread t owns chunk t (pairs [chunk_start[t], chunk_start[t+1])) and its pool: no race.
// Per pair 12 B instead of 33 B with u_t stored for every pair.
//
// Across a rebuild or reorder, history moves by stable particle ids: carry_history() records the
// touching pairs as (id, id, u_t) before, restore_history() finds each in the new table after.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "soa/particle_columns.hpp"
#include "kernel/models/contact_kinematics.hpp"
#include "soa/vec3.hpp"
#include "kernel/thread_range.hpp"

namespace dem {

struct ContactTable {
  static constexpr std::uint32_t k_not_touching = 0xffffffffu;
  static constexpr std::uint32_t k_touching_without_history = 0xfffffffeu;  // laws with mu = 0

  std::vector<ParticleIndex> pair_i, pair_j;  // pair_i < pair_j
  std::vector<std::uint32_t> history;         // per pair: handle into its chunk's pool
  std::vector<std::uint32_t> row_start;       // pairs of i: [row_start[i], row_start[i + 1])
  std::vector<std::size_t> chunk_start;       // chunk t: pairs [chunk_start[t], chunk_start[t + 1])
  std::vector<std::vector<Vec3>> pools;       // u_t of touching pairs, one pool per chunk
  double uniform_diameter = 0.0;              // > 0: every particle has this diameter (set at build)
  std::vector<std::vector<std::uint32_t>> free_handles;  // per chunk: pool entries free for reuse

  // Who integrates which particle (scatter accumulation, contact_forces.hpp). Thread t owns the
  // particles [own_start[t], own_start[t+1]): the rows of its chunk. A particle's pairs all lie in
  // rows at or below it (pair_i < pair_j), so once thread t's pair loop has passed row p, every
  // particle below p that no other chunk's pair names is final: `streamed[t]` lists those runs,
  // which thread t integrates during its pair loop, while they are still in cache.
  // shared[p] = 1: pairs of more than one chunk name particle p. first_chunk[p], the lowest chunk
  // naming p, adds its shares straight into the columns; the later chunks defer theirs
  // (DeferredShares), which are added in pair order after the barrier, when p is integrated with
  // the runs too short to stream: `deferred[t]` is thread t's share of those (in proportion to
  // chunk_share), in slot order.
  // Set by plan_ownership() at every partition.
  std::vector<std::size_t> own_start;
  std::vector<std::vector<IndexRange>> streamed, deferred;
  std::vector<std::uint8_t> shared;
  std::vector<std::uint16_t> first_chunk;
  std::vector<std::size_t> deferred_sides;  // per chunk: room for its deferred shares

  // Balance by measured speed. chunk_share[t] is chunk t's fraction of the estimated cost at the
  // next partition (equal at the start); with balance_by_time each partition moves it towards
  // equal times per chunk, from the seconds each chunk's pair loop took since the last one (added
  // by compute_contact_forces); without, it stays as set.
  // Where the chunks are cut never changes a result (every particle sums its shares in pair
  // order), so balancing by the clock keeps runs bitwise repeatable.
  bool balance_by_time = true;
  std::vector<double> chunk_share;
  bool chunk_share_timed = false;     // chunk_share comes from timings, not the equal start
  std::vector<double> chunk_seconds;  // per chunk, since the last partition
  // Pool packing (pack_pool, contact_forces.hpp): every pack_every force evaluations, or with 0
  // every 10 for systems that outgrow the caches and never for the others.
  std::uint32_t pack_every = 0;
  std::uint32_t evaluations_since_pack = 0;

  // Gather mode only (see contact_forces.hpp): the pairs in which each particle is pair_j, in
  // ascending pair order (the transpose of the rows), and every pair's last contact result.
  std::vector<std::uint32_t> col_start, col_pairs;
  std::vector<ContactResult> pair_result;

  std::size_t size() const { return pair_i.size(); }
  std::size_t chunks() const { return chunk_start.empty() ? 0 : chunk_start.size() - 1; }

  bool touching(std::size_t c) const { return history[c] != k_not_touching; }
  std::size_t touching_count() const {
    return static_cast<std::size_t>(std::count_if(history.begin(), history.end(), [](std::uint32_t h) {
      return h != k_not_touching;
    }));
  }
  std::size_t chunk_of(std::size_t c) const {
    return static_cast<std::size_t>(std::upper_bound(chunk_start.begin(), chunk_start.end(), c) - chunk_start.begin()) - 1;
  }
  // u_t of pair c (zero if it does not touch or its law keeps no history). Not for hot loops.
  Vec3 shear(std::size_t c) const {
    const std::uint32_t h = history[c];
    if (h >= k_touching_without_history) return {};
    return pools[chunk_of(c)][h];
  }

  std::size_t bytes() const {
    std::size_t pool_bytes = 0;
    for (const auto& p : pools) pool_bytes += p.capacity() * sizeof(Vec3);
    for (const auto& f : free_handles) pool_bytes += f.capacity() * sizeof(std::uint32_t);
    return (pair_i.capacity() + pair_j.capacity()) * sizeof(ParticleIndex) +
           (history.capacity() + row_start.capacity()) * sizeof(std::uint32_t) +
           (chunk_start.capacity() + own_start.capacity()) * sizeof(std::size_t) + pool_bytes +
           first_chunk.capacity() * sizeof(std::uint16_t) +
           (col_start.capacity() + col_pairs.capacity()) * sizeof(std::uint32_t) + shared.capacity() +
           pair_result.capacity() * sizeof(ContactResult);
  }
};

// One touching contact named by ids, oriented as stored (u_t belongs to particle `first`).
struct CarriedHistory {
  ParticleId first, second;
  Vec3 shear;
};

// In pair order; each chunk is collected by its own thread, then the pieces are joined in order.
template <int Dim>
std::vector<CarriedHistory> carry_history(const ContactTable& table, const ParticleColumns<Dim>& p) {
  const std::size_t chunks = table.chunks();
  std::vector<std::vector<CarriedHistory>> pieces(chunks);
#pragma omp parallel for schedule(dynamic, 1)
  for (std::size_t t = 0; t < chunks; ++t) {
    pieces[t].reserve(table.pools[t].size());  // live entries and free ones: room for every contact
    for (std::size_t c = table.chunk_start[t]; c < table.chunk_start[t + 1]; ++c)
      if (table.history[c] < ContactTable::k_touching_without_history)
        pieces[t].push_back({p.id[table.pair_i[c]], p.id[table.pair_j[c]], table.pools[t][table.history[c]]});
  }
  if (chunks == 1) return std::move(pieces[0]);
  std::size_t total = 0;
  for (const auto& piece : pieces) total += piece.size();
  std::vector<CarriedHistory> carried;
  carried.reserve(total);
  for (auto& piece : pieces) carried.insert(carried.end(), piece.begin(), piece.end());
  return carried;
}

// Cuts the pairs into `threads` contiguous chunks of estimated cost in proportion to chunk_share
// (equal if unset): 1 per listed pair (the touch test) plus `contact_weight` per pair that touched
// at the last evaluation (the contact law), and moves every touching pair's history into the pool
// of its new chunk. Contacts crowd the dense bottom of a chute, so equal pair counts would leave
// the thread with the bottom slower.
void partition_chunks(ContactTable& table, int threads, double contact_weight = 7.0);

// Moves the pool entries of pairs [chunk.begin, chunk.end) into pair order (their handles follow)
// and empties the free list: the law stage then reads the pool as one stream again, where the
// contacts that began and ended since the last build had scattered it.
void pack_pool(std::vector<Vec3>& pool, std::vector<std::uint32_t>& free_handles, std::uint32_t* history,
               IndexRange chunk);

// Fills own_start, shared, first_chunk, deferred_sides, streamed and deferred for the current
// chunks (see ContactTable).
void plan_ownership(ContactTable& table);

// Builds col_start / col_pairs and sizes pair_result, for gather-mode accumulation.
void build_gather_index(ContactTable& table, std::size_t particles);

// After a build: slot_of_id[id] is the current slot of each id; every carried contact is found in
// the new table (a touching pair is always listed; the skin guarantees it) and given its history
// back, and the pairs are cut into `threads` chunks. Returns the number of carried contacts not
// found, which tests assert to be zero.
std::size_t restore_history(ContactTable& table, const std::vector<ParticleIndex>& slot_of_id,
                            const std::vector<CarriedHistory>& carried, int threads);

}  // namespace dem
