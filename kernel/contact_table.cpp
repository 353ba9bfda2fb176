#include "contact_table.hpp"

#include <algorithm>

#include "kernel/chunk_plan.hpp"

namespace dem {

void build_gather_index(ContactTable& table, std::size_t particles) {
  const std::size_t pairs = table.size();
  table.gather.col_start.assign(particles + 1, 0);
  for (std::size_t c = 0; c < pairs; ++c) ++table.gather.col_start[table.pair_j[c] + 1];
  for (std::size_t i = 0; i < particles; ++i) table.gather.col_start[i + 1] += table.gather.col_start[i];
  table.gather.col_pairs.resize(pairs);
  std::vector<std::uint32_t> fill(table.gather.col_start.begin(), table.gather.col_start.end() - 1);
  for (std::size_t c = 0; c < pairs; ++c) table.gather.col_pairs[fill[table.pair_j[c]]++] = static_cast<std::uint32_t>(c);
  table.gather.pair_result.resize(pairs);
}

std::size_t restore_history(ContactTable& table, const std::vector<ParticleIndex>& slot_of_id,
                            const std::vector<CarriedHistory>& carried, int threads) {
  // Find each carried contact's new pair (parallel; each writes its own entry).
  std::vector<std::size_t> found(carried.size());
  std::size_t lost = 0;
  const std::size_t none = table.size();
#pragma omp parallel for schedule(static) reduction(+ : lost)
  for (std::size_t k = 0; k < carried.size(); ++k) {
    const CarriedHistory& h = carried[k];
    const ParticleIndex a = slot_of_id[h.first.value];
    const ParticleIndex b = slot_of_id[h.second.value];
    const ParticleIndex lo = std::min(a, b), hi = std::max(a, b);
    found[k] = none;
    for (std::uint32_t c = table.row_start[lo]; c < table.row_start[lo + 1]; ++c)
      if (table.pair_j[c] == hi) found[k] = c;
    lost += found[k] == none;
  }
  // Mark the touching pairs first (they weigh in the cost balance), then fill the pools.
#pragma omp parallel for schedule(static)
  for (std::size_t k = 0; k < carried.size(); ++k)
    if (found[k] != none) table.history[found[k]] = 0;
  table.plan.chunk_start = next_chunk_boundaries(table, threads, k_contact_cost);
  table.pools.assign(threads, {});
  // Thread t fills chunk t's pool, in carried order (the same pools as one serial pass).
#pragma omp parallel for schedule(static, 1) num_threads(threads)
  for (int t = 0; t < threads; ++t) {
    const std::size_t lo = table.plan.chunk_start[t], hi = table.plan.chunk_start[t + 1];
    auto mine = [&](std::size_t k) { return found[k] != none && found[k] >= lo && found[k] < hi; };
    std::size_t count = 0;
    for (std::size_t k = 0; k < carried.size(); ++k) count += mine(k);
    // Room for a fifth more, so the pool rarely grows before the next build (growth doubles a
    // vector's capacity, and memory).
    std::vector<Vec3>& pool = table.pools[t].entries;
    pool.reserve(count + count / 5 + 64);
    for (std::size_t k = 0; k < carried.size(); ++k) {
      if (!mine(k)) continue;
      const CarriedHistory& h = carried[k];
      const double sign = slot_of_id[h.first.value] < slot_of_id[h.second.value] ? 1.0 : -1.0;  // u_t flips with order
      pool.push_back(sign * h.shear);
      table.history[found[k]] = static_cast<std::uint32_t>(pool.size() - 1);
    }
  }
  plan_ownership(table);
  return lost;
}

}  // namespace dem
