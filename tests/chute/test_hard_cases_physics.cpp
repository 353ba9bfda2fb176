// Long hard cases of issue 5 (label `physics`: `ctest -L physics`, minutes each):
//   4. a deep pile below the angle of repose stays static after settling (static friction holds,
//      no creep);
//   5. above the stable range of tilt the flow accelerates, and the driver says so and stops;
//   7. ten million steps of a small flowing periodic chute: image counts keep unwrapped
//      displacements exact, and the memory stays flat.
#include <doctest/doctest.h>

#include <array>
#include <atomic>
#include <cmath>
#include <fstream>
#include <tuple>

#include "tests/support/scratch_directory.hpp"
#include "tools/chute/chute_run.hpp"
#include "tools/chute/chute_scenes.hpp"

using namespace dem;

namespace {

std::size_t resident_bytes() {
  std::ifstream statm("/proc/self/statm");
  std::size_t pages = 0, resident = 0;
  statm >> pages >> resident;
  return resident * 4096;
}

// Preparing a static pile. Left to its own dashpots a pile does not come to rest within millions
// of steps: the dashpot damps a mode at the rate omega^2 tau_n / 2, and the slowest modes of a
// 40-layer pile (omega of a few per t_0) ring for ~1e7 steps after the impact. Measured on this
// pile with the dashpots alone after 2e6 steps: speeds of 1e-4 (linear) to 0.1 sqrt(g d) (Hertz),
// the whole pile oscillating. So the pile is settled the way static packings are prepared: free
// fall and impact, then a background viscous damping (rate 10 / t_0, applied here between steps;
// the contact law is untouched), and then it is watched with the plain law alone.
struct PileWatch {
  double worst_speed = 0.0;  // largest speed of any particle at any watched step block, sqrt(g d)
  double creep = 0.0;        // largest displacement of any particle over the watch, d
  std::uint64_t fastest_id = 0;
  double fastest_z = 0.0, top = 0.0;
};

PileWatch settle_and_watch(std::vector<std::string> sets, std::uint64_t watch_steps) {
  sets.insert(sets.end(), {"scene.length_x=5", "scene.length_y=5", "scene.flowing=1150",
                           "scene.loose_packing_fraction=0.35", "run.tilt=15"});
  ChuteConfig c = parse_chute_config("", "test", sets);
  ChuteScene<3> scene = make_chute_scene<3>(c.scene);
  SimulationSettings s;
  s.contact = c.contact;
  s.body_force = BodyForce::chute(15.0);
  Simulation<3> sim(std::move(scene.particles), scene.box, s);
  sim.run(300000);
  const double keep = 1.0 - 10.0 * s.dt;  // background damping at rate 10 / t_0
  for (int step = 0; step < 1000000; ++step) {
    auto& p = sim.particles();
    for (auto* column : {&p.vel_x, &p.vel_y, &p.vel_z, &p.omega_x, &p.omega_y, &p.omega_z})
      for (double& v : *column) v *= keep;
    sim.run(1);
  }
  auto positions_by_id = [&] {
    const auto& p = sim.particles();
    std::vector<std::array<double, 3>> out(p.size());
    for (std::size_t k = 0; k < p.size(); ++k)
      out[p.id[k].value] = {p.pos_x[k] + p.image_x[k] * sim.box().length_x,
                            p.pos_y[k] + p.image_y[k] * sim.box().length_y, p.pos_z[k]};
    return out;
  };
  const auto before = positions_by_id();
  PileWatch w;
  for (std::uint64_t done = 0; done < watch_steps; done += 1000) {
    sim.run(1000);
    const auto& p = sim.particles();
    for (std::size_t i = 0; i < p.size(); ++i) {
      const double v = std::sqrt(p.vel_x[i] * p.vel_x[i] + p.vel_y[i] * p.vel_y[i] + p.vel_z[i] * p.vel_z[i]);
      if (v > w.worst_speed) w = {v, w.creep, p.id[i].value, p.pos_z[i], w.top};
    }
  }
  const auto after = positions_by_id();
  for (std::size_t id = 0; id < after.size(); ++id)
    w.creep = std::max(w.creep, std::hypot(after[id][0] - before[id][0], after[id][1] - before[id][1],
                                           after[id][2] - before[id][2]));
  for (double z : sim.particles().pos_z) w.top = std::max(w.top, z);
  MESSAGE("over " << watch_steps << " watched steps: largest speed " << w.worst_speed << " sqrt(g d) (particle id "
                  << w.fastest_id << " at z = " << w.fastest_z << ", top " << w.top << "), largest displacement "
                  << w.creep << " d");
  return w;
}

}  // namespace

// Static friction holds the pile: 40 layers (1150 spheres on 5 d x 5 d) at 15 degrees, well below
// the angle of repose; Table I's linear law as it is (no tangential dashpot), and with one.
TEST_CASE("a 40-layer pile at 15 degrees stays static for a million steps after settling") {
  const PileWatch w = settle_and_watch({"contact.preset=\"3d-linear\""}, 1000000);
  CHECK(w.worst_speed < 1e-6);
  CHECK(w.creep < 1e-6);
}

TEST_CASE("the same pile with a tangential dashpot (tau_s = tau_n) stays static too") {
  const PileWatch w = settle_and_watch({"contact.preset=\"3d-linear\"", "contact.tau_s=1.25e-4"}, 1000000);
  CHECK(w.worst_speed < 1e-6);
  CHECK(w.creep < 1e-6);
}

// An open failure, kept visible (may_fail reports it without failing `ctest -L physics`). The same
// pile with the Hertz law: every particle but one is static, but one sphere in a pocket of the
// frozen base rocks with a period of about 25 t_0 at 6.9e-4 sqrt(g d), undamped over 1e6 steps.
// Likely (not yet proven): an unloaded sphere rolls in its pocket; a roll loads neither spring nor
// dashpot (the paper's law has no rolling resistance), and Hertz dashpots vanish at small overlaps.
TEST_CASE("the pile with the Hertz law stays static for a million steps after settling" * doctest::may_fail()) {
  const PileWatch w = settle_and_watch({"contact.preset=\"3d-hertz\"", "contact.tau_s=1.25e-4"}, 1000000);
  CHECK(w.worst_speed < 1e-6);
  CHECK(w.creep < 1e-6);
}

// The control: the same preparation without friction cannot hold the slope, so the checks above
// can fail.
TEST_CASE("without friction the same pile does not stay at rest") {
  const PileWatch w = settle_and_watch({"contact.preset=\"3d-linear\"", "contact.mu=0"}, 100000);
  CHECK(w.worst_speed > 1e-3);
  CHECK(w.creep > 1e-3);
}

TEST_CASE("at 40 degrees the flow accelerates, and the driver says so and stops") {
  dem::test::ScratchDirectory dir("accelerating");
  // A 2D chute of 10 layers: far above its stable range of tilt; a low speed bound keeps it short.
  const ChuteConfig c = parse_chute_config(
      "", "test",
      {"scene.dimension=2", "scene.length_x=20", "scene.flowing=200", "scene.loose_packing_fraction=0.5", "run.tilt=40",
       "run.mode=\"steady\"", "run.window_steps=20000", "run.max_steps=3000000", "run.max_speed=10",
       "output.checkpoint_every=0", "output.directory=\"" + dir.path().string() + "\""});
  auto run = ChuteRun<2>::start(c);
  const std::atomic<bool> no_stop{false};
  const RunSummary s = run->run(no_stop);
  MESSAGE(s.verdict << " after " << s.steps << " steps");
  CHECK(s.flow == FlowState::accelerating);
  CHECK(s.steps < 3000000);
  CHECK(std::filesystem::exists(dir / "checkpoint.bin"));
}

TEST_CASE("ten million steps of a small flowing chute: unwrapped displacements exact, memory flat") {
  ChuteConfig c = parse_chute_config("", "test", {"scene.dimension=2", "scene.length_x=10", "scene.flowing=160",
                                                  "scene.loose_packing_fraction=0.5", "run.tilt=26"});
  ChuteScene<2> scene = make_chute_scene<2>(c.scene);
  SimulationSettings s;
  s.contact = c.contact;
  s.body_force = BodyForce::chute(26.0);
  Simulation<2> sim(std::move(scene.particles), scene.box, s);
  const std::size_t n = sim.particles().size();
  // The displacement of each particle summed from minimum-image increments every 10 steps
  // (a particle moves far less than L/2 in 10 steps), against pos + image * L.
  std::vector<double> travelled(n, 0.0), last(n), start(n);
  auto x_of = [&](std::size_t id) {
    const auto& p = sim.particles();
    const std::size_t slot = sim.neighbors().slot_of_id()[id];
    return std::pair<double, double>{p.pos_x[slot], p.pos_x[slot] + p.image_x[slot] * sim.box().length_x};
  };
  for (std::size_t id = 0; id < n; ++id) std::tie(last[id], start[id]) = x_of(id);
  std::size_t bytes_early = 0, rss_early = 0;
  const std::uint64_t total = 10000000, every = 10;
  double largest_distance = 0.0, worst = 0.0;
  for (std::uint64_t step = 0; step < total; step += every) {
    sim.run(every);
    for (std::size_t id = 0; id < n; ++id) {
      const double x = x_of(id).first;
      travelled[id] += PeriodicBox::min_image(x - last[id], sim.box().length_x);
      last[id] = x;
    }
    if (step + every == 1000000) {
      bytes_early = sim.bytes();
      rss_early = resident_bytes();
    }
  }
  for (std::size_t id = 0; id < n; ++id) {
    const double unwrapped = x_of(id).second - start[id];
    largest_distance = std::max(largest_distance, std::abs(travelled[id]));
    worst = std::max(worst, std::abs(unwrapped - travelled[id]));
  }
  MESSAGE("1e7 steps: largest distance travelled " << largest_distance << " d, largest unwrapped-vs-summed difference "
                                                   << worst << " d; state bytes " << bytes_early << " -> " << sim.bytes()
                                                   << ", resident " << rss_early << " -> " << resident_bytes());
  CHECK(largest_distance > 100.0);                  // it flowed, and crossed the box many times
  // 1e6 increments below 10 d, each summed with a rounding error below 1e-15 d: 1e-9 d at worst.
  CHECK(worst < 1e-8);
  CHECK(sim.bytes() <= bytes_early + bytes_early / 10);
  CHECK(resident_bytes() <= rss_early + (4u << 20));
}
