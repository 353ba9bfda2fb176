// Scatter-mode accumulation (deferred_shares.hpp): every particle sums its contact shares in pair
// order, so the result is the bits of one thread whatever the thread count and wherever the
// chunks are cut; and the cut follows the threads' measured speed.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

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

SimulationSettings sheared_settings() {
  SimulationSettings s;
  s.contact = contact_preset("3d-hertz");
  s.body_force = BodyForce::chute(24.0);
  s.dt = 1e-4;
  s.neighbors.skin = 0.1;
  s.neighbors.reorder_every = 1;
  return s;
}

Simulation<3> dense_chute_packing() {
  return Simulation<3>(jittered_lattice<3>(16, 12, 16, 0.97, 0.05, true, 5), PeriodicBox(16 * 0.97, 12 * 0.97),
                       sheared_settings());
}

struct Outcome {
  std::uint64_t hash;
  std::size_t first_boundary;  // chunk_start[1] at the end (pairs), 0 for one chunk
  std::size_t deferring_chunks;
};

// 300 steps (several builds and reorders) at `threads`, with the chunks cut in the fixed
// `shares`, or by measured speed when none are given.
Outcome run(int threads, const std::vector<double>& shares) {
  const ScopedThreadCount count(threads);
  Simulation<3> sim = dense_chute_packing();
  ContactTable& table = sim.contacts();
  if (!shares.empty()) {
    table.plan.balance_by_time = false;
    table.plan.chunk_share = shares;
    partition_chunks(table, threads);
  }
  sim.run(300);
  CHECK(sim.neighbors().builds() >= 3);
  CHECK(kernel_vs_reference_difference(sim) < 1e-12);
  std::size_t deferring = 0;
  for (std::size_t t = 1; t < table.chunks(); ++t) deferring += table.plan.deferred_sides[t] > 64;
  return {state_hash(sim.particles(), table), table.chunks() > 1 ? table.plan.chunk_start[1] : 0, deferring};
}

}  // namespace

TEST_CASE("scatter mode gives one state hash for any thread count and any cut between chunks") {
  const Outcome one = run(1, {});
  const Outcome timed = run(2, {});
  const Outcome low = run(2, {0.15, 0.85});
  const Outcome high = run(2, {0.85, 0.15});
  const Outcome three = run(3, {0.3, 0.2, 0.5});
  CHECK(timed.hash == one.hash);
  CHECK(low.hash == one.hash);
  CHECK(high.hash == one.hash);
  CHECK(three.hash == one.hash);
  // The cuts differed, and every later chunk deferred shares (so the deferred path was taken).
  CHECK(low.first_boundary * 3 < high.first_boundary);
  CHECK(low.deferring_chunks == 1);
  CHECK(high.deferring_chunks == 1);
  CHECK(three.deferring_chunks == 2);
}

// What the chute driver's resume with another run.threads relies on.
TEST_CASE("a run synced at 2 threads and resumed at 1 continues bit for bit") {
  const ScopedThreadCount count(2);
  Simulation<3> original = dense_chute_packing();
  original.run(150);
  Simulation<3> resumed = resumed_at_sync_point(original);
  original.run(200);
  {
    const ScopedThreadCount one(1);
    resumed.run(200);
  }
  CHECK(resumed.neighbors().builds() == original.neighbors().builds());
  CHECK(original.neighbors().builds() >= 3);
  CHECK(state_hash(resumed.particles(), resumed.contacts()) == state_hash(original.particles(), original.contacts()));
}

TEST_CASE("first_chunk is the lowest chunk naming each particle") {
  const ScopedThreadCount count(1);
  Simulation<3> sim = dense_chute_packing();
  ContactTable& table = sim.contacts();
  table.plan.balance_by_time = false;
  table.plan.chunk_share = {0.25, 0.4, 0.35};
  partition_chunks(table, 3);
  const std::size_t n = sim.particles().size();
  std::vector<std::size_t> lowest(n, table.chunks());
  for (std::size_t t = 0; t < table.chunks(); ++t)
    for (std::size_t c = table.plan.chunk_start[t]; c < table.plan.chunk_start[t + 1]; ++c)
      for (std::size_t q : {std::size_t{table.pair_i[c]}, std::size_t{table.pair_j[c]}}) lowest[q] = std::min(lowest[q], t);
  std::size_t named_by_several = 0;
  for (std::size_t q = 0; q < n; ++q) {
    if (lowest[q] == table.chunks()) continue;  // in no pair
    REQUIRE(table.plan.first_chunk[q] == lowest[q]);
    named_by_several += table.plan.shared[q];
  }
  CHECK(named_by_several > 0);
}

TEST_CASE("the cut between chunks follows the measured speed, half way after the first timing") {
  const ScopedThreadCount count(1);
  Simulation<3> sim = dense_chute_packing();
  ContactTable& table = sim.contacts();
  table.plan.chunk_share.clear();
  table.plan.chunk_seconds.clear();
  partition_chunks(table, 2);  // no timings yet: equal shares
  REQUIRE(table.plan.chunk_share.size() == 2);
  CHECK(table.plan.chunk_share[0] == doctest::Approx(0.5));
  // Chunk 1 took three times as long for the same work: its thread is three times slower.
  table.plan.chunk_seconds = {1.0, 3.0};
  partition_chunks(table, 2);
  CHECK(table.plan.chunk_share[0] == doctest::Approx(0.75));
  CHECK(table.plan.chunk_share[1] == doctest::Approx(0.25));
  // Now equal times: the shares are right and stay.
  table.plan.chunk_seconds = {2.0, 2.0};
  partition_chunks(table, 2);
  CHECK(table.plan.chunk_share[0] == doctest::Approx(0.75));
  // Later timings go half way: chunk 0 now took twice as long (speeds 0.375 and 0.25).
  table.plan.chunk_seconds = {2.0, 1.0};
  partition_chunks(table, 2);
  CHECK(table.plan.chunk_share[0] == doctest::Approx(0.5 * 0.75 + 0.5 * 0.6));
  // The cut is where the shares say: chunk 0's estimated cost (1 per pair, 7 more per touching
  // pair) is its share of the total, to within the 8-pair rounding of a boundary.
  auto cost_before = [&](std::size_t end) {
    double cost = 0.0;
    for (std::size_t c = 0; c < end; ++c) cost += 1.0 + (table.touching(c) ? 7.0 : 0.0);
    return cost;
  };
  const double total = cost_before(table.size());
  CHECK(std::abs(cost_before(table.plan.chunk_start[1]) - table.plan.chunk_share[0] * total) <= 8.0 * 8.0);
  // A thread that keeps stalling keeps about a quarter of an equal share.
  for (int k = 0; k < 10; ++k) {
    table.plan.chunk_seconds = {1.0, 1e9};
    partition_chunks(table, 2);
  }
  CHECK(table.plan.chunk_share[1] >= 0.125 / 1.125);
  CHECK(table.plan.chunk_share[1] < 0.125);
  // Balancing off: the shares stay as set, whatever the timings.
  table.plan.balance_by_time = false;
  table.plan.chunk_share = {0.3, 0.7};
  table.plan.chunk_seconds = {1.0, 5.0};
  partition_chunks(table, 2);
  CHECK(table.plan.chunk_share[0] == 0.3);
}
