// The contact-pair table: every candidate pair (closer than R_i + R_j + skin at the last build)
// once, grouped by pair_i in slot order (CSR rows); the tangential history of the pairs that
// touch (history_pool.hpp: a handle per pair into its chunk's pool, the pools compacted at every
// build); the chunks the force stage cuts it into (chunk_plan.hpp); gather mode's index.
//
// Across a rebuild or reorder, history moves by stable particle ids: carry_history() records the
// touching pairs as (id, id, u_t) before, restore_history() finds each in the new table after.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "kernel/chunk_plan.hpp"
#include "kernel/history_pool.hpp"
#include "kernel/models/contact_kinematics.hpp"
#include "soa/particle_columns.hpp"
#include "soa/vec3.hpp"

namespace dem {

// Gather mode only (force_accumulation.hpp): the pairs in which each particle is pair_j, in
// ascending pair order (the transpose of the rows), and every pair's last contact result.
struct GatherIndex {
  std::vector<std::uint32_t> col_start, col_pairs;
  std::vector<ContactResult> pair_result;
  std::size_t bytes() const {
    return (col_start.capacity() + col_pairs.capacity()) * sizeof(std::uint32_t) +
           pair_result.capacity() * sizeof(ContactResult);
  }
};

struct ContactTable {
  static constexpr std::uint32_t k_not_touching = dem::k_not_touching;
  static constexpr std::uint32_t k_touching_without_history = dem::k_touching_without_history;

  // The pair list, CSR rows in slot order.
  std::vector<ParticleIndex> pair_i, pair_j;  // pair_i < pair_j
  std::vector<std::uint32_t> history;         // per pair: handle into its chunk's pool
  std::vector<std::uint32_t> row_start;       // pairs of i: [row_start[i], row_start[i + 1])
  double uniform_diameter = 0.0;              // > 0: every particle has this diameter (set at build)

  std::vector<HistoryPool> pools;  // one per chunk
  ChunkPlan plan;
  PackSchedule pack;
  GatherIndex gather;

  std::size_t size() const { return pair_i.size(); }
  std::size_t chunks() const { return plan.chunks(); }

  bool touching(std::size_t c) const { return history[c] != k_not_touching; }
  std::size_t touching_count() const {
    return static_cast<std::size_t>(std::count_if(history.begin(), history.end(), [](std::uint32_t h) {
      return h != k_not_touching;
    }));
  }
  std::size_t chunk_of(std::size_t c) const {
    const auto& start = plan.chunk_start;
    return static_cast<std::size_t>(std::upper_bound(start.begin(), start.end(), c) - start.begin()) - 1;
  }
  // u_t of pair c (zero if it does not touch or its law keeps no history). Not for hot loops.
  Vec3 shear(std::size_t c) const {
    const std::uint32_t h = history[c];
    if (h >= k_touching_without_history) return {};
    return pools[chunk_of(c)].entries[h];
  }

  std::size_t bytes() const {
    std::size_t pool_bytes = 0;
    for (const HistoryPool& p : pools) pool_bytes += p.bytes();
    return (pair_i.capacity() + pair_j.capacity()) * sizeof(ParticleIndex) +
           (history.capacity() + row_start.capacity()) * sizeof(std::uint32_t) + pool_bytes + plan.bytes() +
           gather.bytes();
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
    const std::vector<Vec3>& pool = table.pools[t].entries;
    pieces[t].reserve(pool.size());  // live entries and free ones: room for every contact
    for (std::size_t c = table.plan.chunk_start[t]; c < table.plan.chunk_start[t + 1]; ++c)
      if (table.history[c] < k_touching_without_history)
        pieces[t].push_back({p.id[table.pair_i[c]], p.id[table.pair_j[c]], pool[table.history[c]]});
  }
  if (chunks == 1) return std::move(pieces[0]);
  std::size_t total = 0;
  for (const auto& piece : pieces) total += piece.size();
  std::vector<CarriedHistory> carried;
  carried.reserve(total);
  for (auto& piece : pieces) carried.insert(carried.end(), piece.begin(), piece.end());
  return carried;
}

// Builds col_start / col_pairs and sizes pair_result, for gather-mode accumulation.
void build_gather_index(ContactTable& table, std::size_t particles);

// After a build: slot_of_id[id] is the current slot of each id; every carried contact is found in
// the new table (a touching pair is always listed; the skin guarantees it) and given its history
// back, and the pairs are cut into `threads` chunks. Returns the number of carried contacts not
// found, which tests assert to be zero.
std::size_t restore_history(ContactTable& table, const std::vector<ParticleIndex>& slot_of_id,
                            const std::vector<CarriedHistory>& carried, int threads);

}  // namespace dem
