// The fast kernel (cell grid, pair table, per-thread deferred shares) against the O(N^2) reference, on
// random dense periodic packings with frozen particles, before and after rebuilds and reorders.
#include <doctest/doctest.h>

#include <cmath>
#include <utility>

#include "kernel/simulation.hpp"
#include "kernel/state_hash.hpp"
#include "scenes/packings.hpp"
#include "tests/support/brute_force.hpp"
#include "tests/support/table_checks.hpp"
#include "tests/support/thread_count.hpp"

using namespace dem;
using namespace dem::test;
using namespace dem::scenes;

namespace {

ContactModel lammps_damped_hertz() {
  ContactModel m;
  m.parametrization = Parametrization::lammps;
  m.shape = ForceShape::hertz;
  m.k_n = 2e5;
  m.k_t = 2.0 / 7.0 * m.k_n;
  m.damping_n = 50.0;
  m.damping_t = 25.0;
  m.mu = 0.5;
  return m;
}

template <int Dim>
Simulation<Dim> dense_packing(const ContactModel& model, int reorder_every, bool polydisperse = false,
                              ForceAccumulation accumulation = ForceAccumulation::scatter,
                              CellOrder order = CellOrder::columns) {
  SimulationSettings s;
  s.accumulation = accumulation;
  s.neighbors.cell_order = order;
  s.contact = model;
  s.body_force = BodyForce::chute(24.0);
  s.dt = 1e-4;
  s.neighbors.skin = 0.1;
  s.neighbors.reorder_every = reorder_every;
  const int ny = Dim == 3 ? 6 : 1;
  return Simulation<Dim>(jittered_lattice<Dim>(8, ny, 8, 0.97, 0.05, true, 7, polydisperse),
                         PeriodicBox(8 * 0.97, 6 * 0.97), s);
}

}  // namespace

TEST_CASE_TEMPLATE("kernel forces equal the brute-force reference before and after rebuilds and reorders", T,
                   std::integral_constant<int, 2>, std::integral_constant<int, 3>) {
  constexpr int dim = T::value;
  for (const ContactModel& model : {contact_preset("3d-hertz"), contact_preset("2d-linear"), lammps_damped_hertz()}) {
    for (const auto& [poly, order] : {std::pair{false, CellOrder::columns}, std::pair{false, CellOrder::layers},
                                      std::pair{true, CellOrder::morton}}) {
      Simulation<dim> sim = dense_packing<dim>(model, 1, poly, ForceAccumulation::scatter, order);
      CHECK(sim.neighbors().uses_grid());
      CHECK(kernel_vs_reference_difference(sim) < 1e-12);
      sim.run(300);
      CHECK(sim.neighbors().builds() > 2);
      CHECK(sim.neighbors().reorders() >= 1);  // permutations actually applied (none when already in order)
      CHECK(sim.neighbors().lost_history() == 0);
      const double diff = kernel_vs_reference_difference(sim);
      MESSAGE(model.describe() << " poly " << poly << " order " << static_cast<int>(order) << ": builds " << sim.neighbors().builds() << ", diff " << diff);
      CHECK(diff < 1e-12);
    }
  }
}

TEST_CASE("kernel forces equal the brute-force reference on a box wide enough for several strips") {
  // 6 x 34 x 34 lattice: about 30 cell layers and 29 rows in y, so the column order cuts y into
  // strips (tests/unit/test_cell_order.cpp), and pairs cross strip boundaries and the y wrap.
  SimulationSettings s;
  s.contact = contact_preset("3d-hertz");
  s.body_force = BodyForce::chute(24.0);
  s.neighbors.skin = 0.1;
  s.neighbors.cell_order = CellOrder::columns;  // automatic would take layers: 5 x 29 cells per layer
  Simulation<3> sim(jittered_lattice<3>(6, 34, 34, 0.97, 0.05, true, 11), PeriodicBox(6 * 0.97, 34 * 0.97), s);
  CHECK(kernel_vs_reference_difference(sim) < 1e-12);
  sim.run(200);
  CHECK(sim.neighbors().builds() > 1);
  CHECK(sim.neighbors().lost_history() == 0);
  CHECK(kernel_vs_reference_difference(sim) < 1e-12);
}

TEST_CASE("no touching pair is ever missing from the pair table") {
  for (CellOrder order : {CellOrder::columns, CellOrder::layers, CellOrder::morton}) {
    Simulation<3> sim = dense_packing<3>(contact_preset("3d-hertz"), 3, false, ForceAccumulation::scatter, order);
    for (int step = 0; step < 400; ++step) {
      sim.run(1);
      REQUIRE(missing_contacts(sim) == 0);
    }
    CHECK(sim.neighbors().builds() > 3);
  }
}

TEST_CASE("contact history survives a rebuild that reorders the slots exactly") {
  for (CellOrder order : {CellOrder::columns, CellOrder::layers, CellOrder::morton}) {
    Simulation<3> sim = dense_packing<3>(contact_preset("3d-hertz"), 1, true, ForceAccumulation::scatter, order);
    // Force rebuilds until one really permutes the slots (some particle changed cell since the
    // last build), then compare every touching contact's history before and after it.
    bool permuted = false;
    for (int attempt = 0; attempt < 80 && !permuted; ++attempt) {
      sim.run(25);
      const HistoryById before = history_by_id(sim.particles(), sim.contacts());
      const std::uint64_t hash_before = state_hash(sim.particles(), sim.contacts());
      const auto reorders = sim.neighbors().reorders();
      sim.rebuild_neighbors();
      permuted = sim.neighbors().reorders() == reorders + 1;
      CHECK(state_hash(sim.particles(), sim.contacts()) == hash_before);
      if (!permuted) continue;
      const HistoryById after = history_by_id(sim.particles(), sim.contacts());
      std::size_t touching = 0;
      for (const auto& [ids, shear] : before) {
        ++touching;
        auto it = after.find(ids);
        const Vec3 now = it != after.end() ? it->second : -after.at({ids.second, ids.first});
        CHECK((now.x == shear.x && now.y == shear.y && now.z == shear.z));
      }
      CHECK(touching > 50);
    }
    CHECK(permuted);
  }
}

TEST_CASE("packing the history pools keeps every contact's history and puts the pools in pair order") {
  auto run = [](std::uint32_t pack_every, int steps) {
    Simulation<3> sim = dense_packing<3>(contact_preset("3d-hertz"), 2);
    sim.contacts().pack.every = pack_every;
    sim.run(steps);
    return sim;
  };
  // Packing changes where u_t is kept, never its value: the same hash as without, on a run long
  // enough for contacts to begin and end between builds.
  const Simulation<3> plain = run(0, 400), packed = run(3, 400);
  CHECK(state_hash(packed.particles(), packed.contacts()) == state_hash(plain.particles(), plain.contacts()));
  // Unpacked (this system is small enough for the caches, so never packed by itself), the pools
  // scatter; one pack puts each chunk's in pair order, with every u_t as it was.
  Simulation<3> sim = run(0, 300);
  ContactTable& table = sim.contacts();
  auto out_of_order = [&](std::size_t t) {  // handles that go down along the chunk's pairs
    std::size_t count = 0;
    std::uint32_t last = 0;
    for (std::size_t c = table.plan.chunk_start[t]; c < table.plan.chunk_start[t + 1]; ++c) {
      const std::uint32_t h = table.history[c];
      if (h >= ContactTable::k_touching_without_history) continue;
      count += h < last;
      last = h;
    }
    return count;
  };
  std::size_t scattered = 0;
  for (std::size_t t = 0; t < table.chunks(); ++t) scattered += out_of_order(t);
  REQUIRE(scattered > 0);  // without packing, the pools have scattered: the check below can fail
  const HistoryById before = history_by_id(sim.particles(), table);
  for (std::size_t t = 0; t < table.chunks(); ++t) {
    table.pools[t].pack(table.history.data(), table.plan.chunk(t));
    CHECK(out_of_order(t) == 0);
    CHECK(table.pools[t].free_handles.empty());
  }
  const HistoryById after = history_by_id(sim.particles(), table);
  REQUIRE(after.size() == before.size());
  for (const auto& [ids, shear] : before) {
    const Vec3 now = after.at(ids);
    CHECK((now.x == shear.x && now.y == shear.y && now.z == shear.z));
  }
}

TEST_CASE("reruns give the same state hash") {
  auto run_hash = [] {
    Simulation<3> sim = dense_packing<3>(contact_preset("3d-hertz"), 2);
    sim.run(500);
    return state_hash(sim.particles(), sim.contacts());
  };
  CHECK(run_hash() == run_hash());
}

TEST_CASE("gather mode equals the reference and gives the same state hash at 1 and 2 threads") {
  auto run_hash = [](int threads) {
    const ScopedThreadCount count(threads);
    Simulation<3> sim = dense_packing<3>(contact_preset("3d-hertz"), 1, false, ForceAccumulation::gather);
    sim.run(400);
    const double diff = kernel_vs_reference_difference(sim);
    CHECK(diff < 1e-12);
    return state_hash(sim.particles(), sim.contacts());
  };
  const std::uint64_t one = run_hash(1);
  const std::uint64_t two = run_hash(2);
  CHECK(one == two);
}

TEST_CASE("a run split into pieces ends bitwise equal to one run") {
  Simulation<3> whole = dense_packing<3>(contact_preset("3d-hertz"), 1);
  Simulation<3> split = dense_packing<3>(contact_preset("3d-hertz"), 1);
  whole.run(300);
  split.run(1);
  split.run(120);
  split.run(179);
  CHECK(state_hash(whole.particles(), whole.contacts()) == state_hash(split.particles(), split.contacts()));
}

// What a checkpoint resume relies on: after sync_point(), a simulation rebuilt from the columns
// and resume_point() takes the same steps, bit for bit, as the one that goes on.
TEST_CASE("a simulation rebuilt from a sync point continues bitwise equal to the original") {
  Simulation<3> original = dense_packing<3>(contact_preset("3d-hertz"), 1);
  original.run(150);
  Simulation<3> resumed = resumed_at_sync_point(original);
  original.run(250);
  resumed.run(250);
  CHECK(state_hash(resumed.particles(), resumed.contacts()) == state_hash(original.particles(), original.contacts()));
  CHECK(resumed.neighbors().builds() == original.neighbors().builds());
}

TEST_CASE("a resume whose stored contacts do not touch is refused") {
  Simulation<3> original = dense_packing<3>(contact_preset("3d-hertz"), 1);
  original.run(50);
  original.sync_point();
  Simulation<3>::Resumed point = original.resume_point();
  REQUIRE(!point.history.empty());
  // Two ids that are far apart: no pair of the table holds them.
  auto& p = original.particles();
  std::size_t far = 0;
  for (std::size_t s = 1; s < p.size(); ++s)
    if (std::abs(p.pos_z[s] - p.pos_z[0]) > 3.0) far = s;
  REQUIRE(far != 0);
  point.history.push_back({p.id[0], p.id[far], Vec3{1e-3, 0.0, 0.0}});
  CHECK_THROWS_WITH_AS(Simulation<3>(p, original.box(), original.settings(), point),
                       doctest::Contains("not touching pairs"), std::invalid_argument);
}

TEST_CASE("a scatter-mode trajectory equals the gather-mode one bit for bit, at any thread count") {
  // Scatter mode integrates most particles inside the pair loop, as soon as their rows are done,
  // and defers the shares of particles two chunks name; a particle integrated before its last
  // contact (or read after it moved) would be off by about dt^2 F / m within one step, some 1e-6 d
  // here. Both modes add each particle's shares in pair order, so they must agree exactly.
  auto packing = [](ForceAccumulation accumulation) {
    SimulationSettings s;
    s.accumulation = accumulation;
    s.contact = contact_preset("3d-hertz");
    s.body_force = BodyForce::chute(24.0);
    s.dt = 1e-4;
    return Simulation<3>(jittered_lattice<3>(24, 12, 12, 0.97, 0.05, true, 11, false),
                         PeriodicBox(24 * 0.97, 12 * 0.97), s);
  };
  Simulation<3> scatter = packing(ForceAccumulation::scatter);
  Simulation<3> gather = packing(ForceAccumulation::gather);
  auto largest_difference = [&] {
    // Slots are compared by id: a particle within rounding of a cell face may sort either way.
    const auto& a = scatter.particles();
    const auto& b = gather.particles();
    std::vector<std::size_t> slot_in_b(b.size());
    for (std::size_t s = 0; s < b.size(); ++s) slot_in_b[b.id[s].value] = s;
    double largest = 0.0;
    for (std::size_t i = 0; i < a.size(); ++i) {
      const std::size_t k = slot_in_b[a.id[i].value];
      largest = std::max({largest, std::abs(a.pos_x[i] - b.pos_x[k]), std::abs(a.pos_y[i] - b.pos_y[k]),
                          std::abs(a.pos_z[i] - b.pos_z[k])});
    }
    return largest;
  };
  scatter.run(200);
  gather.run(200);
  CHECK(scatter.neighbors().builds() > 2);
  CHECK(scatter.neighbors().reorders() >= 1);
  const double largest = largest_difference();
  MESSAGE("largest position difference after 200 steps: " << largest);
  CHECK(largest == 0.0);
  CHECK(state_hash(scatter.particles(), scatter.contacts()) == state_hash(gather.particles(), gather.contacts()));
}
