// The chunk plan: who does which pairs and integrates which particles in the force stage
// (force_stage.hpp), cut so that the threads' chunks take equal times.
//
// Thread t takes chunk t: pairs [chunk_start[t], chunk_start[t+1]), and owns the particles
// [own_start[t], own_start[t+1]): the rows of its chunk. A particle's pairs all lie in rows at or
// below it (pair_i < pair_j), so once thread t's pair loop has passed row p, every particle below
// p that no other chunk's pair names is final: `streamed[t]` lists those runs, which thread t
// integrates during its pair loop, while they are still in cache. shared[p] = 1: pairs of more
// than one chunk name particle p. first_chunk[p], the lowest chunk naming p, adds its shares
// straight into the columns; the later chunks defer theirs (deferred_shares.hpp), which are added
// in pair order after the barrier, when p is integrated with the runs too short to stream:
// `deferred[t]` is thread t's share of those (in proportion to chunk_share), in slot order.
// Set by plan_ownership() at every partition.
//
// Balance by measured speed: chunk_share[t] is chunk t's fraction of the estimated cost at the
// next partition (equal at the start); with balance_by_time each partition moves it towards equal
// times per chunk, from the seconds each chunk's pair loop took since the last one; without, it
// stays as set. Where the chunks are cut never changes a result (every particle sums its shares in
// pair order), so balancing by the clock keeps runs bitwise repeatable.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "kernel/primitives/thread_range.hpp"

namespace dem {

struct ContactTable;

struct ChunkPlan {
  std::vector<std::size_t> chunk_start;
  std::vector<std::size_t> own_start;
  std::vector<std::vector<IndexRange>> streamed, deferred;
  std::vector<std::uint8_t> shared;
  std::vector<std::uint16_t> first_chunk;
  std::vector<std::size_t> deferred_sides;  // per chunk: room for its deferred shares

  bool balance_by_time = true;
  std::vector<double> chunk_share;
  bool chunk_share_timed = false;     // chunk_share comes from timings, not the equal start
  std::vector<double> chunk_seconds;  // per chunk, since the last partition

  std::size_t chunks() const { return chunk_start.empty() ? 0 : chunk_start.size() - 1; }
  IndexRange chunk(std::size_t t) const { return {chunk_start[t], chunk_start[t + 1]}; }
  IndexRange owned(std::size_t t) const { return {own_start[t], own_start[t + 1]}; }
  std::size_t bytes() const {
    return (chunk_start.capacity() + own_start.capacity()) * sizeof(std::size_t) +
           first_chunk.capacity() * sizeof(std::uint16_t) + shared.capacity();
  }
};

// The cost of a pair that touched at the last evaluation (the contact law on top of the touch
// test), in units of a listed pair's (the touch test alone).
constexpr double k_contact_cost = 7.0;

// Cuts the pairs into `threads` contiguous chunks of estimated cost in proportion to chunk_share
// (equal if unset): 1 per listed pair (the touch test) plus `contact_weight` per pair that touched
// at the last evaluation (the contact law), and moves every touching pair's history into the pool
// of its new chunk. Contacts crowd the dense bottom of a chute, so equal pair counts would leave
// the thread with the bottom slower.
void partition_chunks(ContactTable& table, int threads, double contact_weight = k_contact_cost);

// The chunk boundaries (chunk_start) for the next partition into `threads` chunks, with chunk_share
// first moved towards equal times from the timings since the last one (see ChunkPlan).
std::vector<std::size_t> next_chunk_boundaries(ContactTable& table, int threads, double contact_weight);

// Fills own_start, shared, first_chunk, deferred_sides, streamed and deferred for the current
// chunks (see ChunkPlan).
void plan_ownership(ContactTable& table);

}  // namespace dem
