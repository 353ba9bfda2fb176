#include "contact_table.hpp"

#include <algorithm>

#include "kernel/thread_range.hpp"

namespace dem {
namespace {

// Chunk boundaries of equal cost, at multiples of 8 pairs.
std::vector<std::size_t> balanced_boundaries(const ContactTable& table, int threads, double contact_weight) {
  const std::size_t pairs = table.size();
  std::vector<std::size_t> start(static_cast<std::size_t>(threads) + 1, pairs);
  start[0] = 0;
  const double total = static_cast<double>(pairs) + contact_weight * static_cast<double>(table.touching_count());
  double cost = 0.0;
  int next = 1;
  for (std::size_t c = 0; c < pairs && next < threads; ++c) {
    cost += 1.0 + (table.touching(c) ? contact_weight : 0.0);
    if (cost >= total * next / threads && c % 8 == 7) start[next++] = c + 1;
  }
  return start;
}

}  // namespace

void plan_ownership(ContactTable& table) {
  const std::size_t n = table.row_start.size() - 1, pairs = table.size();
  const std::size_t threads = table.chunks();
  table.own_start.assign(threads + 1, n);
  table.own_start[0] = 0;
  for (std::size_t t = 1; t < threads; ++t)
    table.own_start[t] = table.chunk_start[t] < pairs ? table.pair_i[table.chunk_start[t]] : n;
  // shared[p]: p appears in a pair of a chunk other than its owner's. Only the first rows of a chunk
  // (a row split with the previous chunk) and the partners that reach past its own range (the
  // next particles, and across the periodic wrap the last ones) can be.
  std::vector<std::uint8_t>& shared = table.shared;
  shared.assign(n, 0);
  for (std::size_t t = 0; t < threads; ++t) {
    const std::size_t lo = table.own_start[t], hi = table.own_start[t + 1];
    for (std::size_t c = table.chunk_start[t]; c < table.chunk_start[t + 1]; ++c) {
      const std::size_t i = table.pair_i[c], j = table.pair_j[c];
      if (i < lo || i >= hi) shared[i] = 1;
      if (j < lo || j >= hi) shared[j] = 1;
    }
  }
  // Runs of streamed particles shorter than this are deferred instead: a sweep that short costs more
  // in setup than it saves in cache misses.
  constexpr std::size_t k_shortest_run = 64;
  table.streamed.assign(threads, {});
  std::vector<IndexRange> rest;  // every particle not streamed, in slot order
  for (std::size_t t = 0; t < threads; ++t) {
    const std::size_t lo = table.own_start[t], hi = table.own_start[t + 1];
    for (std::size_t p = lo; p < hi;) {
      std::size_t q = p;
      while (q < hi && shared[q] == shared[p]) ++q;
      if (!shared[p] && q - p >= k_shortest_run)
        table.streamed[t].push_back({p, q});
      else if (!rest.empty() && rest.back().end == p)
        rest.back().end = q;
      else
        rest.push_back({p, q});
      p = q;
    }
  }
  // After the barrier every pair is done, so the rest is cut into equal shares whoever owns it.
  std::size_t total = 0;
  for (const IndexRange& r : rest) total += r.end - r.begin;
  table.deferred.assign(threads, {});
  std::size_t counted = 0;  // particles of `rest` before run r
  for (const IndexRange& r : rest) {
    const std::size_t length = r.end - r.begin;
    for (std::size_t t = 0; t < threads; ++t) {  // thread t takes the rest's [total t/T, total (t+1)/T)
      const std::size_t lo = std::max(counted, total * t / threads);
      const std::size_t hi = std::min(counted + length, total * (t + 1) / threads);
      if (lo < hi) table.deferred[t].push_back({r.begin + (lo - counted), r.begin + (hi - counted)});
    }
    counted += length;
  }
}

void partition_chunks(ContactTable& table, int threads, double contact_weight) {
  std::vector<std::size_t> start = balanced_boundaries(table, threads, contact_weight);
  std::vector<std::vector<Vec3>> pools(threads);
  std::size_t old_chunk = 0;
  for (int t = 0; t < threads; ++t) {
    for (std::size_t c = start[t]; c < start[t + 1]; ++c) {
      std::uint32_t& h = table.history[c];
      if (h >= ContactTable::k_touching_without_history) continue;
      while (c >= table.chunk_start[old_chunk + 1]) ++old_chunk;
      pools[t].push_back(table.pools[old_chunk][h]);
      h = static_cast<std::uint32_t>(pools[t].size() - 1);
    }
  }
  table.chunk_start = std::move(start);
  table.pools = std::move(pools);
  table.free_handles.assign(threads, {});
  plan_ownership(table);
}

void build_gather_index(ContactTable& table, std::size_t particles) {
  const std::size_t pairs = table.size();
  table.col_start.assign(particles + 1, 0);
  for (std::size_t c = 0; c < pairs; ++c) ++table.col_start[table.pair_j[c] + 1];
  for (std::size_t i = 0; i < particles; ++i) table.col_start[i + 1] += table.col_start[i];
  table.col_pairs.resize(pairs);
  std::vector<std::uint32_t> fill(table.col_start.begin(), table.col_start.end() - 1);
  for (std::size_t c = 0; c < pairs; ++c) table.col_pairs[fill[table.pair_j[c]]++] = static_cast<std::uint32_t>(c);
  table.pair_result.resize(pairs);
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
  for (std::size_t k = 0; k < carried.size(); ++k)
    if (found[k] != none) table.history[found[k]] = 0;
  table.chunk_start = balanced_boundaries(table, threads, 7.0);
  table.pools.assign(threads, {});
  table.free_handles.assign(threads, {});
  // Room for the carried contacts plus a fifth more, so the pools rarely grow before the next
  // build (growth doubles a vector's capacity, and memory).
  std::vector<std::size_t> per_chunk(threads, 0);
  for (std::size_t k = 0; k < carried.size(); ++k)
    if (found[k] != none) ++per_chunk[table.chunk_of(found[k])];
  for (int t = 0; t < threads; ++t) table.pools[t].reserve(per_chunk[t] + per_chunk[t] / 5 + 64);
  for (std::size_t k = 0; k < carried.size(); ++k) {
    if (found[k] == none) continue;
    const CarriedHistory& h = carried[k];
    const double sign = slot_of_id[h.first.value] < slot_of_id[h.second.value] ? 1.0 : -1.0;  // u_t flips with order
    std::vector<Vec3>& pool = table.pools[table.chunk_of(found[k])];
    pool.push_back(sign * h.shear);
    table.history[found[k]] = static_cast<std::uint32_t>(pool.size() - 1);
  }
  plan_ownership(table);
  return lost;
}

}  // namespace dem
