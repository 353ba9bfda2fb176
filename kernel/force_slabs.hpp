// Per-thread force and torque buffers for the scatter force loop.
//
// Thread 0 adds straight into the particle columns, and so does every other thread for the
// particles only its own chunk of pairs names (ContactTable::shared). Thread t >= 1 adds its share
// of a shared particle into slab t-1 and records the slot range it touched. Pairs are sorted by
// pair_i and pair_j > pair_i, so thread t never touches a slot below the pair_i of its first pair:
// its slab covers only [base, N). After the barrier, the shared particles are cut into equal
// shares; each thread sums the slabs, in slab order, into its share and zeroes what it read. No
// atomics; for a fixed thread count the sum order, and so the result, is fixed.
#pragma once

#include <cstddef>
#include <vector>

#include "soa/column.hpp"

namespace dem {

struct ForceSlab {
  Column<double> force_x, force_y, force_z, torque_x, torque_y, torque_z;  // slot i at i - base
  std::size_t base = 0;
  std::size_t touched_begin = 0, touched_end = 0;  // slots written since the last reduction

  // Makes the slab cover slots [first, particles), all zero (the reduction leaves it zero).
  void cover(std::size_t first, std::size_t particles) {
    if (first == base && force_x.size() == particles - first) return;
    base = first;
    for (auto* column : {&force_x, &force_y, &force_z, &torque_x, &torque_y, &torque_z}) {
      column->assign(particles - first, 0.0);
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
