// The tangential history of touching contacts (u_t, the paper's Eq. 4), kept for the whole
// contact: one pool per chunk of pairs, each listed pair holding a 4-byte handle into its chunk's
// pool. Only about 1 listed pair in 3 to 7 touches on a dense chute, so this costs 12 B per pair
// where u_t stored for every pair would cost 33 B.
//
// A contact that begins takes a free handle (u_t starts at zero: the paper's rule) or a new entry;
// one that ends gives its handle back (the touch scan does that). Thread t alone touches chunk t's
// pool during the force stage: no race.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "kernel/primitives/thread_range.hpp"
#include "soa/vec3.hpp"

namespace dem {

// What a pair's handle holds besides an index into its chunk's pool.
inline constexpr std::uint32_t k_not_touching = 0xffffffffu;
inline constexpr std::uint32_t k_touching_without_history = 0xfffffffeu;  // laws with mu = 0

struct HistoryPool {
  std::vector<Vec3> entries;
  std::vector<std::uint32_t> free_handles;  // entries of contacts that ended, for reuse

  // Stores a touching contact's new u_t under its handle, giving a contact new in this step a
  // handle first.
  [[gnu::always_inline]] void keep(std::uint32_t& handle, const Vec3& shear) {
    if (handle < k_touching_without_history) {
      entries[handle] = shear;
    } else if (!free_handles.empty()) {
      handle = free_handles.back();
      free_handles.pop_back();
      entries[handle] = shear;
    } else {
      entries.push_back(shear);
      handle = static_cast<std::uint32_t>(entries.size() - 1);
    }
  }

  // Puts the entries of pairs [chunk.begin, chunk.end) back in pair order (their handles follow)
  // and empties the free list. Contacts that begin take the handles of ones that ended, wherever
  // those were, so between builds a pool scatters; packed, the law stage reads it as one stream.
  void pack(std::uint32_t* history, IndexRange chunk) {
    std::vector<Vec3> packed;
    packed.reserve(entries.capacity());  // the same room: packing must not shrink what growth reserved
    for (std::size_t c = chunk.begin; c < chunk.end; ++c) {
      std::uint32_t& h = history[c];
      if (h >= k_touching_without_history) continue;
      packed.push_back(entries[h]);
      h = static_cast<std::uint32_t>(packed.size() - 1);
    }
    entries.swap(packed);
    free_handles.clear();
  }

  std::size_t bytes() const { return entries.capacity() * sizeof(Vec3) + free_handles.capacity() * sizeof(std::uint32_t); }
};

// When the force stage packs the pools: every `every` force evaluations that update history (0:
// every k_default_every for systems that outgrow the last-level cache, whose scattered pools are
// read from memory at random, and never for the others, whose pools stay cached and for which
// the pack is pure cost).
struct PackSchedule {
  static constexpr std::uint32_t k_default_every = 10;
  std::uint32_t every = 0;
  std::uint32_t since_pack = 0;

  // Counts one evaluation; true when this one packs.
  bool due(bool outgrows_cache) {
    const std::uint32_t period = every > 0 ? every : outgrows_cache ? k_default_every : 0;
    if (period == 0 || ++since_pack < period) return false;
    since_pack = 0;
    return true;
  }
};

}  // namespace dem
