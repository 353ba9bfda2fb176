// The force slabs' cover: a thread's slab holds only the shared slots at or above its chunk's
// first row, in two bands around the longest unshared run. Checked as a layout; the forces it
// carries are checked against the brute-force reference in test_kernel_vs_brute_force.cpp.
#include <doctest/doctest.h>

#include <array>
#include <cstddef>
#include <set>
#include <vector>

#include "kernel/simulation.hpp"
#include "tests/support/packings.hpp"

using namespace dem;
using namespace dem::test;

TEST_CASE("a slab cover maps its two bands back to back and splits a range at the gap") {
  const SlabCover c{10, 14, 90, 100};
  CHECK(c.entries() == 14);
  CHECK(c.entry(10) == 0);
  CHECK(c.entry(13) == 3);
  CHECK(c.entry(90) == 4);
  CHECK(c.entry(99) == 13);
  std::vector<std::array<std::size_t, 3>> parts;
  c.for_covered(12, 95, [&](std::size_t a, std::size_t b, std::size_t e) { parts.push_back({a, b, e}); });
  REQUIRE(parts.size() == 2);
  CHECK(parts[0] == std::array<std::size_t, 3>{12, 14, 2});
  CHECK(parts[1] == std::array<std::size_t, 3>{90, 95, 4});
  parts.clear();
  c.for_covered(20, 80, [&](std::size_t a, std::size_t b, std::size_t e) { parts.push_back({a, b, e}); });
  CHECK(parts.empty());  // all in the gap
}

TEST_CASE("each slab covers every shared slot its chunk names, and a fraction of its range") {
  SimulationSettings s;
  s.contact = contact_preset("3d-linear");
  s.body_force = BodyForce::chute(24.0);
  s.dt = 1e-4;
  s.neighbors.skin = 0.1;
  Simulation<3> sim(jittered_lattice<3>(16, 12, 16, 0.97, 0.05, true, 5), PeriodicBox(16 * 0.97, 12 * 0.97), s);
  ContactTable& table = sim.contacts();
  const std::size_t n = sim.particles().size();
  for (int chunks : {2, 3}) {
    CAPTURE(chunks);
    partition_chunks(table, chunks);
    for (std::size_t t = 1; t < table.chunks(); ++t) {
      CAPTURE(t);
      const SlabCover& c = table.slab_cover[t];
      CHECK(c.begin == table.own_start[t]);
      CHECK(c.end == n);
      REQUIRE(c.begin <= c.gap_begin);
      REQUIRE(c.gap_begin <= c.gap_end);
      REQUIRE(c.gap_end <= c.end);
      for (std::size_t q = c.gap_begin; q < c.gap_end; ++q) REQUIRE(!table.shared[q]);
      // Every slot the chunk's pairs send to the slab (the shared ones) is covered.
      std::size_t sent = 0;
      for (std::size_t pair = table.chunk_start[t]; pair < table.chunk_start[t + 1]; ++pair)
        for (std::size_t q : {std::size_t{table.pair_i[pair]}, std::size_t{table.pair_j[pair]}}) {
          if (!table.shared[q]) continue;
          ++sent;
          REQUIRE(q >= c.begin);
          REQUIRE(q < c.end);
          REQUIRE((q < c.gap_begin || q >= c.gap_end));
        }
      CHECK(sent > 0);
      // The covered slots map one to one onto the entries.
      std::set<std::size_t> entries;
      for (std::size_t q = c.begin; q < c.end; ++q)
        if (q < c.gap_begin || q >= c.gap_end) entries.insert(c.entry(q));
      CHECK(entries.size() == c.entries());
      if (!entries.empty()) CHECK(*entries.rbegin() == c.entries() - 1);
      // What the cover is for: the last chunk's slab holds a band at each end (its first rows, the
      // top slots across the wrap), not the whole range above its start. (A middle chunk's also
      // spans the next chunk's first rows: one gap is left out, not two.)
      if (t + 1 == table.chunks()) CHECK(c.entries() * 2 < c.end - c.begin);
    }
  }
}
