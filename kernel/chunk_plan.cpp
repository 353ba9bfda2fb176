#include "chunk_plan.hpp"

#include <algorithm>

#include "kernel/contact_table.hpp"
#include "kernel/primitives/thread_range.hpp"

namespace dem {
namespace {

// Where each of `chunks` chunks begins as a fraction of the total estimated cost: the sum of the
// shares before it (t / chunks while chunk_share is unset); one entry more for the end.
std::vector<double> share_starts(const ContactTable& table, std::size_t chunks) {
  const bool set = table.plan.chunk_share.size() == chunks;
  std::vector<double> start(chunks + 1, 0.0);
  for (std::size_t t = 0; t < chunks; ++t)
    start[t + 1] = start[t] + (set ? table.plan.chunk_share[t] : 1.0 / static_cast<double>(chunks));
  return start;
}

// Chunk boundaries at multiples of 8 pairs: where one serial sweep accumulating the cost pair by
// pair first reaches the chunks' cumulative share of the total (t/T with equal shares). The block
// sums are taken in parallel; costs are small integers, exact in any order, so the boundaries are
// those of the serial sweep, which then only runs through the blocks that hold a boundary.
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
  const std::vector<double> start_share = share_starts(table, static_cast<std::size_t>(threads));
  auto until = [&](int t) { return total * start_share[t]; };  // the cost before boundary t
  double cost = 0.0;
  int next = 1;
  for (std::size_t b = 0; b < blocks && next < threads; ++b) {
    if (cost + block_cost[b] < until(next)) {  // no boundary in this block
      cost += block_cost[b];
      continue;
    }
    for (std::size_t c = b * k_block; c < std::min(pairs, (b + 1) * k_block) && next < threads; ++c) {
      cost += cost_of(c);
      if (cost >= until(next) && c % 8 == 7) start[next++] = c + 1;
    }
  }
  return start;
}

// Before a partition into `chunks` chunks: the shares the timings since the last one imply; equal
// shares when the chunk count changes; with balancing off, the shares as they are.
void update_chunk_shares(ContactTable& table, std::size_t chunks) {
  std::vector<double>& share = table.plan.chunk_share;
  const std::vector<double>& seconds = table.plan.chunk_seconds;
  const bool timed = table.plan.balance_by_time && share.size() == chunks && seconds.size() == chunks &&
                     std::all_of(seconds.begin(), seconds.end(), [](double s) { return s > 0.0; });
  if (!timed) {
    if (share.size() != chunks) {
      share.assign(chunks, 1.0 / static_cast<double>(chunks));
      table.plan.chunk_share_timed = false;
    }
  } else {
    // Chunk t did share[t] of the work in seconds[t]: its thread's speed is share[t] / seconds[t],
    // and equal times need shares in proportion to the speeds.
    std::vector<double> speed(chunks);
    double speed_sum = 0.0;
    for (std::size_t t = 0; t < chunks; ++t) speed_sum += speed[t] = share[t] / seconds[t];
    // No chunk below a quarter of an equal share: a thread stalled once (a page fault, a
    // preemption) must not be starved for the intervals it takes to recover.
    const double floor = 0.25 / static_cast<double>(chunks);
    // The first timing replaces the equal start; later ones go half way, so that one noisy
    // interval cannot swing the cut.
    const double keep = table.plan.chunk_share_timed ? 0.5 : 0.0;
    double sum = 0.0;
    for (std::size_t t = 0; t < chunks; ++t)
      sum += share[t] = std::max(floor, keep * share[t] + (1.0 - keep) * speed[t] / speed_sum);
    table.plan.chunk_share_timed = true;
    for (double& s : share) s /= sum;
  }
  table.plan.chunk_seconds.assign(chunks, 0.0);
}

// own_start: chunk t owns the particles from the row its first pair is in.
void set_owned_ranges(ContactTable& table) {
  const std::size_t n = table.row_start.size() - 1, pairs = table.size();
  const std::size_t threads = table.chunks();
  table.plan.own_start.assign(threads + 1, n);
  table.plan.own_start[0] = 0;
  for (std::size_t t = 1; t < threads; ++t)
    table.plan.own_start[t] = table.plan.chunk_start[t] < pairs ? table.pair_i[table.plan.chunk_start[t]] : n;
}

// shared[p]: p appears in a pair of a chunk other than its owner's. Only the first rows of a chunk
// (a row split with the previous chunk) and the partners that reach past its own range (the next
// particles, and across the periodic wrap the last ones) can be. Each chunk lists the particles it
// names outside its own range (a band at its end and the periodic wrap: a few per cent of the
// particles), in parallel; the marks are set after.
void mark_shared(ContactTable& table) {
  const std::size_t n = table.row_start.size() - 1;
  const std::size_t threads = table.chunks();
  std::vector<std::uint8_t>& shared = table.plan.shared;
  shared.assign(n, 0);
  std::vector<std::vector<ParticleIndex>> outside(threads);
#pragma omp parallel for schedule(static, 1) num_threads(static_cast<int>(threads))
  for (std::size_t t = 0; t < threads; ++t) {
    const std::size_t lo = table.plan.own_start[t], hi = table.plan.own_start[t + 1];
    for (std::size_t c = table.plan.chunk_start[t]; c < table.plan.chunk_start[t + 1]; ++c) {
      const ParticleIndex i = table.pair_i[c], j = table.pair_j[c];
      if (i < lo || i >= hi) outside[t].push_back(i);
      if (j < lo || j >= hi) outside[t].push_back(j);
    }
  }
  for (const auto& list : outside)
    for (ParticleIndex q : list) shared[q] = 1;
}

// The lowest chunk that names each particle adds its shares into the columns; chunk t counts the
// sides of its touching pairs that it will defer, to size its DeferredShares.
void choose_first_chunks(ContactTable& table) {
  const std::size_t n = table.row_start.size() - 1;
  const std::size_t threads = table.chunks();
  table.plan.first_chunk.assign(n, 0);
  table.plan.deferred_sides.assign(threads, 0);
  for (std::size_t t = threads; t-- > 1;)
    for (std::size_t c = table.plan.chunk_start[t]; c < table.plan.chunk_start[t + 1]; ++c) {
      table.plan.first_chunk[table.pair_i[c]] = static_cast<std::uint16_t>(t);
      table.plan.first_chunk[table.pair_j[c]] = static_cast<std::uint16_t>(t);
    }
  for (std::size_t c = table.plan.chunk_start[0]; c < table.plan.chunk_start[1]; ++c)
    table.plan.first_chunk[table.pair_i[c]] = table.plan.first_chunk[table.pair_j[c]] = 0;
#pragma omp parallel for schedule(static, 1) num_threads(static_cast<int>(threads))
  for (std::size_t t = 1; t < threads; ++t) {
    std::size_t sides = 0;
    for (std::size_t c = table.plan.chunk_start[t]; c < table.plan.chunk_start[t + 1]; ++c)
      if (table.touching(c)) sides += (table.plan.first_chunk[table.pair_i[c]] != t) + (table.plan.first_chunk[table.pair_j[c]] != t);
    table.plan.deferred_sides[t] = sides + sides / 4 + 64;  // room for contacts that begin before the next build
  }
}

// streamed: each chunk's runs of particles no other chunk names; returns every particle not
// streamed, as runs in slot order.
std::vector<IndexRange> plan_streamed_runs(ContactTable& table) {
  // Runs of streamed particles shorter than this are deferred instead: a sweep that short costs more
  // in setup than it saves in cache misses.
  constexpr std::size_t k_shortest_run = 64;
  const std::size_t threads = table.chunks();
  const std::vector<std::uint8_t>& shared = table.plan.shared;
  table.plan.streamed.assign(threads, {});
  std::vector<IndexRange> rest;
  for (std::size_t t = 0; t < threads; ++t) {
    const std::size_t lo = table.plan.own_start[t], hi = table.plan.own_start[t + 1];
    for (std::size_t p = lo; p < hi;) {
      std::size_t q = p;
      while (q < hi && shared[q] == shared[p]) ++q;
      if (!shared[p] && q - p >= k_shortest_run)
        table.plan.streamed[t].push_back({p, q});
      else if (!rest.empty() && rest.back().end == p)
        rest.back().end = q;
      else
        rest.push_back({p, q});
      p = q;
    }
  }
  return rest;
}

// deferred: after the barrier every pair is done, so the rest is cut in the chunks' shares (by
// speed, see chunk_share) whoever owns it.
void plan_deferred_runs(ContactTable& table, const std::vector<IndexRange>& rest) {
  const std::size_t threads = table.chunks();
  std::size_t total = 0;
  for (const IndexRange& r : rest) total += r.end - r.begin;
  const std::vector<double> start_share = share_starts(table, threads);
  std::vector<std::size_t> cut(threads + 1, total);  // thread t takes the rest's [cut[t], cut[t + 1])
  cut[0] = 0;
  for (std::size_t t = 1; t < threads; ++t)
    cut[t] = std::min(total, static_cast<std::size_t>(start_share[t] * static_cast<double>(total)));
  table.plan.deferred.assign(threads, {});
  std::size_t counted = 0;  // particles of `rest` before run r
  for (const IndexRange& r : rest) {
    const std::size_t length = r.end - r.begin;
    for (std::size_t t = 0; t < threads; ++t) {
      const std::size_t lo = std::max(counted, cut[t]);
      const std::size_t hi = std::min(counted + length, cut[t + 1]);
      if (lo < hi) table.plan.deferred[t].push_back({r.begin + (lo - counted), r.begin + (hi - counted)});
    }
    counted += length;
  }
}

}  // namespace

void plan_ownership(ContactTable& table) {
  set_owned_ranges(table);
  mark_shared(table);
  choose_first_chunks(table);
  plan_deferred_runs(table, plan_streamed_runs(table));
}

std::vector<std::size_t> next_chunk_boundaries(ContactTable& table, int threads, double contact_weight) {
  update_chunk_shares(table, static_cast<std::size_t>(threads));
  return balanced_boundaries(table, threads, contact_weight);
}

void partition_chunks(ContactTable& table, int threads, double contact_weight) {
  std::vector<std::size_t> start = next_chunk_boundaries(table, threads, contact_weight);
  std::vector<HistoryPool> pools(threads);
  std::size_t old_chunk = 0;
  for (int t = 0; t < threads; ++t) {
    for (std::size_t c = start[t]; c < start[t + 1]; ++c) {
      std::uint32_t& h = table.history[c];
      if (h >= ContactTable::k_touching_without_history) continue;
      while (c >= table.plan.chunk_start[old_chunk + 1]) ++old_chunk;
      pools[t].entries.push_back(table.pools[old_chunk].entries[h]);
      h = static_cast<std::uint32_t>(pools[t].entries.size() - 1);
    }
  }
  table.plan.chunk_start = std::move(start);
  table.pools = std::move(pools);
  plan_ownership(table);
}

}  // namespace dem
