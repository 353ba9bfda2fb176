// The column cell order with strips, the layer order and its automatic choice, and the staggered
// column storage: the layouts the fast
// kernel's speed rests on, checked as layouts (the forces they give are checked against the
// brute-force reference in test_kernel_vs_brute_force.cpp).
#include <doctest/doctest.h>

#include <cstdint>
#include <set>
#include <vector>

#include "kernel/cell_grid.hpp"
#include "scenes/packings.hpp"
#include "soa/column.hpp"

using namespace dem;
using namespace dem::scenes;

TEST_CASE("strip ranks number every cell once, columns contiguous, x slowest within a strip") {
  // 6 x 34 x 34 lattice: 29 cell rows in y and about 30 layers, more than one strip's worth.
  const ParticleColumns<3> p = jittered_lattice<3>(6, 34, 34, 0.97, 0.05, true, 11);
  CellGrid<3> grid(CellOrder::columns);
  REQUIRE(grid.build(p, PeriodicBox(6 * 0.97, 34 * 0.97), 1.1));
  REQUIRE(grid.strip_width() < grid.ny());  // several strips, the last one narrower
  REQUIRE(grid.ny() % grid.strip_width() != 0);
  std::set<std::uint32_t> seen;
  for (int x = 0; x < grid.nx(); ++x)
    for (int y = 0; y < grid.ny(); ++y)
      for (int z = 0; z < grid.nz(); ++z) {
        const std::uint32_t r = grid.rank_of({x, y, z});
        REQUIRE(r < grid.cell_count());
        seen.insert(r);
        const CellCoord back = grid.coord_of_rank(r);
        REQUIRE(back.x == x);
        REQUIRE(back.y == y);
        REQUIRE(back.z == z);
        if (z > 0) REQUIRE(grid.rank_of({x, y, z - 1}) + 1 == r);  // a column is consecutive
      }
  CHECK(seen.size() == grid.cell_count());
  // Within a strip, the column at x + 1 is one strip width of columns further on.
  const int w = grid.strip_width();
  CHECK(grid.column_rank(1, 0) == grid.column_rank(0, 0) + static_cast<std::uint32_t>(w));
  CHECK(grid.column_rank(0, w) == static_cast<std::uint32_t>(grid.nx() * w));  // the second strip starts after the first
}

TEST_CASE("layer ranks number every cell once, each layer consecutive; automatic takes layers for small layers only") {
  // 8 x 6 x 12 lattice, cells of 1.1: 7 x 5 cells per layer.
  const ParticleColumns<3> p = jittered_lattice<3>(8, 6, 12, 0.97, 0.05, true, 3);
  const PeriodicBox box(8 * 0.97, 6 * 0.97);
  CellGrid<3> grid(CellOrder::layers);
  REQUIRE(grid.build(p, box, 1.1));
  const std::uint32_t layer = static_cast<std::uint32_t>(grid.nx() * grid.ny());
  std::set<std::uint32_t> seen;
  for (int z = 0; z < grid.nz(); ++z)
    for (int y = 0; y < grid.ny(); ++y)
      for (int x = 0; x < grid.nx(); ++x) {
        const std::uint32_t r = grid.rank_of({x, y, z});
        seen.insert(r);
        REQUIRE(r / layer == static_cast<std::uint32_t>(z));  // layer z holds ranks [z * layer, (z + 1) * layer)
        const CellCoord back = grid.coord_of_rank(r);
        REQUIRE((back.x == x && back.y == y && back.z == z));
      }
  CHECK(seen.size() == grid.cell_count());
  CellGrid<3> narrow(CellOrder::automatic);
  REQUIRE(narrow.build(p, box, 1.1));
  CHECK(narrow.order() == CellOrder::layers);
  // 29 x 29 cells per layer (841 > k_layer_cells): column order.
  const ParticleColumns<3> wide_p = jittered_lattice<3>(34, 34, 4, 0.97, 0.05, true, 5);
  CellGrid<3> wide(CellOrder::automatic);
  REQUIRE(wide.build(wide_p, PeriodicBox(34 * 0.97, 34 * 0.97), 1.1));
  REQUIRE(wide.nx() * wide.ny() > k_layer_cells);
  CHECK(wide.order() == CellOrder::columns);
}

TEST_CASE("column buffers start on distinct cache lines of their pages") {
  // Equal page offsets would put a particle's entries of every column in one L1 set.
  std::vector<Column<double>> columns(40);
  std::set<std::uintptr_t> offsets;
  for (Column<double>& c : columns) {
    c.assign(100000, 1.5);
    const auto address = reinterpret_cast<std::uintptr_t>(c.data());
    CHECK(address % 64 == 0);
    offsets.insert(address % 4096);
  }
  CHECK(offsets.size() == columns.size());
  for (const Column<double>& c : columns) CHECK(c.back() == 1.5);  // storage intact
  Column<double> a(10, 2.0), b(20, 3.0);
  a.swap(b);  // buffers trade places between columns (what a reorder does)
  CHECK(a.size() == 20);
  CHECK(b[9] == 2.0);
}
