// Per-thread buffers of the contact shares a chunk of pairs cannot add into the columns itself.
//
// Every particle's force is its body force plus its contacts' shares added one by one in pair
// order, whatever the thread count and wherever the chunks are cut. Pairs are sorted by pair_i
// and pair_j > pair_i, so a particle's shares come in pair order through the chunks in chunk
// order: the lowest chunk naming it (ContactTable::first_chunk) adds its shares straight into the
// columns, and every later chunk appends its shares here, in its pair order, to be added after
// the barrier in chunk order. Only the particles that two chunks name (a band at each chunk
// boundary and across the periodic wrap) have deferred shares: a few per cent of the contacts.
// No atomics, and the result is the bits of one thread: that is what lets the chunks be cut by
// measured speed (ContactTable::chunk_share).
#pragma once

#include <cstddef>
#include <vector>

#include "soa/particle_id.hpp"

namespace dem {

struct DeferredShare {
  ParticleIndex slot;
  double force[3], torque[3];
};

struct DeferredShares {
  std::vector<std::vector<DeferredShare>> chunks;  // one per chunk; chunk 0 never defers

  void resize(std::size_t count) { chunks.resize(count); }

  std::size_t bytes() const {
    std::size_t total = 0;
    for (const auto& c : chunks) total += c.capacity() * sizeof(DeferredShare);
    return total;
  }
};

}  // namespace dem
