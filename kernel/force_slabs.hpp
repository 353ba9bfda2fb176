// Per-thread force and torque buffers for the scatter force loop.
//
// Thread 0 adds straight into the particle columns, and so does every other thread for the
// particles only its own chunk of pairs names (ContactTable::shared). Thread t >= 1 adds its share
// of a shared particle into slab t-1 and records the slot range it touched. Pairs are sorted by
// pair_i and pair_j > pair_i, so thread t never touches a slot below the pair_i of its first pair,
// and the shared slots above it lie in two bands: the chunk's first rows, which earlier chunks
// reach, and the top slots, which the first chunk reaches across the periodic wrap. The slab holds
// only those bands (SlabCover: 3 B per particle on data.chute at 2 threads, against 24 B for the
// whole range above the chunk's start; more in wide boxes, whose wrap band spans the last strip). After the barrier, the shared particles are cut into equal shares; each thread sums the
// slabs, in slab order, into its share and zeroes what it read. No atomics; for a fixed thread
// count the sum order, and so the result, is fixed.
#pragma once

#include <algorithm>
#include <cstddef>
#include <vector>

#include "soa/column.hpp"

namespace dem {

// The slots a slab covers: [begin, gap_begin) and [gap_end, end), back to back in its columns.
// The gap is the longest run of unshared slots in [begin, end), which no thread adds to a slab.
struct SlabCover {
  std::size_t begin = 0, gap_begin = 0, gap_end = 0, end = 0;
  std::size_t entries() const { return (gap_begin - begin) + (end - gap_end); }
  // Entry of a covered slot q (not in the gap).
  std::size_t entry(std::size_t q) const { return q - begin - (q >= gap_end ? gap_end - gap_begin : 0); }
  bool operator==(const SlabCover& o) const {
    return begin == o.begin && gap_begin == o.gap_begin && gap_end == o.gap_end && end == o.end;
  }
  // Calls visit(first slot, end slot, entry of the first slot) for the covered parts of [from, to).
  template <class Visit>
  void for_covered(std::size_t from, std::size_t to, Visit&& visit) const {
    if (const std::size_t a = std::max(from, begin), b = std::min(to, gap_begin); a < b) visit(a, b, a - begin);
    if (const std::size_t a = std::max(from, gap_end), b = std::min(to, end); a < b)
      visit(a, b, (gap_begin - begin) + (a - gap_end));
  }
};

struct ForceSlab {
  Column<double> force_x, force_y, force_z, torque_x, torque_y, torque_z;  // entry cover.entry(q) of slot q
  SlabCover cover;
  std::size_t touched_begin = 0, touched_end = 0;  // slots written since the last reduction

  // Makes the slab cover `c`, all zero (the reduction leaves it zero).
  void cover_slots(const SlabCover& c) {
    if (c == cover && force_x.size() == c.entries()) return;
    cover = c;
    for (auto* column : {&force_x, &force_y, &force_z, &torque_x, &torque_y, &torque_z}) {
      column->assign(c.entries(), 0.0);
      column->shrink_to_fit();
    }
    touched_begin = touched_end = 0;
  }
};

struct ForceSlabs {
  std::vector<ForceSlab> slabs;  // one per thread beyond the first

  void resize(int threads) { slabs.resize(threads > 1 ? threads - 1 : 0); }

  std::size_t bytes() const {
    std::size_t total = 0;
    for (const ForceSlab& s : slabs) total += 6 * s.force_x.capacity() * sizeof(double);
    return total;
  }
};

}  // namespace dem
