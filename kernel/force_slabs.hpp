// Per-thread force and torque buffers for the scatter force loop.
//
// Thread 0 adds straight into the particle columns; thread t >= 1 adds into slab t-1 and records
// the slot range it touched. After one barrier, every thread sums the slabs, in slab order, into
// its own cache-line-aligned range of particles and zeroes what it read. No atomics; for a fixed
// thread count the sum order, and so the result, is fixed.
#pragma once

#include <cstddef>
#include <vector>

namespace dem {

struct ForceSlab {
  std::vector<double> force_x, force_y, force_z, torque_x, torque_y, torque_z;
  std::size_t touched_begin = 0, touched_end = 0;  // slots written since the last reduction
};

struct ForceSlabs {
  std::vector<ForceSlab> slabs;  // one per thread beyond the first

  void prepare(std::size_t particles, int threads) {
    slabs.resize(threads > 1 ? threads - 1 : 0);
    for (ForceSlab& s : slabs) {
      if (s.force_x.size() == particles) continue;
      for (auto* column : {&s.force_x, &s.force_y, &s.force_z, &s.torque_x, &s.torque_y, &s.torque_z})
        column->assign(particles, 0.0);
      s.touched_begin = s.touched_end = 0;
    }
  }

  std::size_t bytes() const {
    std::size_t total = 0;
    for (const ForceSlab& s : slabs) total += 6 * s.force_x.capacity() * sizeof(double);
    return total;
  }
};

}  // namespace dem
