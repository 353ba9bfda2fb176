#include "contact_table.hpp"

#include <algorithm>

#include "kernel/thread_range.hpp"

namespace dem {
namespace {

// Chunk boundaries of equal cost, at multiples of 8 pairs: where one serial sweep accumulating
// the cost pair by pair first reaches t/T of the total. The block sums are taken in parallel;
// costs are small integers, exact in any order, so the boundaries are those of the serial sweep,
// which then only runs through the blocks that hold a boundary.
std::vector<std::size_t> balanced_boundaries(const ContactTable& table, int threads, double contact_weight) {
  const std::size_t pairs = table.size();
  std::vector<std::size_t> start(static_cast<std::size_t>(threads) + 1, pairs);
  start[0] = 0;
  if (threads == 1) return start;
  auto cost_of = [&](std::size_t c) { return 1.0 + (table.touching(c) ? contact_weight : 0.0); };
  constexpr std::size_t k_block = 4096;
  const std::size_t blocks = (pairs + k_block - 1) / k_block;
  std::vector<double> block_cost(blocks, 0.0);
#pragma omp parallel for schedule(static)
  for (std::size_t b = 0; b < blocks; ++b) {
    const std::size_t first = b * k_block, end = std::min(pairs, first + k_block);
    std::size_t touching = 0;  // an integer count vectorises; a chain of double adds does not
    for (std::size_t c = first; c < end; ++c) touching += table.touching(c);
    block_cost[b] = static_cast<double>(end - first) + contact_weight * static_cast<double>(touching);
  }
  double total = 0.0;
  for (double c : block_cost) total += c;
  double cost = 0.0;
  int next = 1;
  for (std::size_t b = 0; b < blocks && next < threads; ++b) {
    if (cost + block_cost[b] < total * next / threads) {  // no boundary in this block
      cost += block_cost[b];
      continue;
    }
    for (std::size_t c = b * k_block; c < std::min(pairs, (b + 1) * k_block) && next < threads; ++c) {
      cost += cost_of(c);
      if (cost >= total * next / threads && c % 8 == 7) start[next++] = c + 1;
    }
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
  // Each chunk lists the particles it names outside its own range (a band at its end and the
  // periodic wrap: a few per cent of the particles), in parallel; the marks are set after.
  std::vector<std::uint8_t>& shared = table.shared;
  shared.assign(n, 0);
  std::vector<std::vector<ParticleIndex>> outside(threads);
#pragma omp parallel for schedule(static, 1) num_threads(static_cast<int>(threads))
  for (std::size_t t = 0; t < threads; ++t) {
    const std::size_t lo = table.own_start[t], hi = table.own_start[t + 1];
    for (std::size_t c = table.chunk_start[t]; c < table.chunk_start[t + 1]; ++c) {
      const ParticleIndex i = table.pair_i[c], j = table.pair_j[c];
      if (i < lo || i >= hi) outside[t].push_back(i);
      if (j < lo || j >= hi) outside[t].push_back(j);
    }
  }
  for (const auto& list : outside)
    for (ParticleIndex q : list) shared[q] = 1;
  // Thread t >= 1 adds only shared particles at or above its first row into its slab, so the slab
  // leaves out the longest run of unshared slots there (most of the range).
  table.slab_cover.assign(threads, {});
  for (std::size_t t = 1; t < threads; ++t) {
    SlabCover& cover = table.slab_cover[t];
    cover.begin = table.own_start[t];
    cover.end = n;
    cover.gap_begin = cover.gap_end = cover.begin;
    for (std::size_t p = cover.begin; p < n;) {
      if (shared[p]) {
        ++p;
        continue;
      }
      std::size_t q = p;
      while (q < n && !shared[q]) ++q;
      if (q - p > cover.gap_end - cover.gap_begin) {
        cover.gap_begin = p;
        cover.gap_end = q;
      }
      p = q;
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
#pragma omp parallel for schedule(static)
  for (std::size_t k = 0; k < carried.size(); ++k)
    if (found[k] != none) table.history[found[k]] = 0;
  table.chunk_start = balanced_boundaries(table, threads, 7.0);
  table.pools.assign(threads, {});
  table.free_handles.assign(threads, {});
  // Thread t fills chunk t's pool, in carried order (the same pools as one serial pass).
#pragma omp parallel for schedule(static, 1) num_threads(threads)
  for (int t = 0; t < threads; ++t) {
    const std::size_t lo = table.chunk_start[t], hi = table.chunk_start[t + 1];
    auto mine = [&](std::size_t k) { return found[k] != none && found[k] >= lo && found[k] < hi; };
    std::size_t count = 0;
    for (std::size_t k = 0; k < carried.size(); ++k) count += mine(k);
    // Room for a fifth more, so the pool rarely grows before the next build (growth doubles a
    // vector's capacity, and memory).
    std::vector<Vec3>& pool = table.pools[t];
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
