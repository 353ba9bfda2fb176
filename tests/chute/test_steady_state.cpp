// The steady-state detector on series whose answer is known: noise about a constant is steady, a
// relaxation is steady only once its drift is below the noise, uniform acceleration is
// accelerating, a dead flow is stopped, a flow whose base layer comes apart from its bulk while it
// speeds up has lifted off (and one that spins up from rest, dilating with its bulk, has not).
#include <doctest/doctest.h>

#include <algorithm>

#include <cmath>
#include <fstream>
#include <map>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>

#include "tools/chute/steady_state.hpp"

using namespace dem;

namespace {

constexpr std::size_t k_window = 100;
constexpr double k_max_speed = 3.0;  // rms speed: energy 4.5 per unit mass

// Feeds energy(t) and flux(t) plus Gaussian noise of relative size `noise`, window by window;
// returns the state after each window.
template <class Energy>
std::vector<FlowState> feed(SteadyStateDetector& d, std::size_t windows, Energy energy, double noise, unsigned seed = 1) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> gauss(0.0, 1.0);
  std::vector<FlowState> states;
  for (std::size_t w = 0; w < windows; ++w) {
    for (std::size_t k = 0; k < k_window; ++k) {
      const double t = static_cast<double>(w * k_window + k);
      const double e = energy(t);
      d.add(e * (1.0 + noise * gauss(rng)), 2.0 * e * (1.0 + noise * gauss(rng)));
    }
    states.push_back(d.state());
  }
  return states;
}

// A sample of a flow with its packing fractions: energy per particle, base layer, bulk.
struct LayeredSample {
  double energy, base, bulk;
};

// As feed(), with the packing fractions next to the base and in the bulk; `noise` is relative for
// the energy and the flux, `phi_noise` absolute for the packing fractions.
template <class Flow>
std::vector<FlowState> feed_layered(SteadyStateDetector& d, std::size_t windows, Flow flow, double noise,
                                    double phi_noise, unsigned seed = 1) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> gauss(0.0, 1.0);
  std::vector<FlowState> states;
  for (std::size_t w = 0; w < windows; ++w) {
    for (std::size_t k = 0; k < k_window; ++k) {
      const LayeredSample s = flow(static_cast<double>(w * k_window + k));
      d.add(s.energy * (1.0 + noise * gauss(rng)), 2.0 * s.energy * (1.0 + noise * gauss(rng)),
            {s.base + phi_noise * gauss(rng), s.bulk + phi_noise * gauss(rng)});
    }
    states.push_back(d.state());
  }
  return states;
}

// The first window (1-based) in that state, 0 if none.
std::size_t first_window(const std::vector<FlowState>& states, FlowState s) {
  const auto it = std::find(states.begin(), states.end(), s);
  return it == states.end() ? 0 : static_cast<std::size_t>(it - states.begin()) + 1;
}

// A flow that speeds up steadily (energy 1 + 0.003 t: rms speed 3, the bound, at t = 1167) while
// its base layer, as dense as the bulk (0.58) until t = 400, comes apart from it, losing 0.01 per
// 100 samples: 6 % below the bulk from t = 748.
LayeredSample lifting_off(double t) {
  return {1.0 + 0.003 * t, 0.58 - (t > 400.0 ? 1e-4 * (t - 400.0) : 0.0), 0.58};
}

}  // namespace

TEST_CASE("noise about a constant is steady from the third window on, allowing for chance") {
  // Each judgement compares two windows' means at 3 combined standard errors (estimated from 10
  // blocks): a few per cent of fair judgements fail by chance, never three in a row here.
  std::size_t steady_at_third = 0;
  for (unsigned seed = 1; seed <= 20; ++seed) {
    SteadyStateDetector d(k_window, k_max_speed);
    const auto states = feed(d, 5, [](double) { return 5.0; }, 0.05, seed);
    CHECK(states[1] == FlowState::developing);  // two windows are never enough
    steady_at_third += states[2] == FlowState::steady;
    CHECK((states[2] == FlowState::steady || states[3] == FlowState::steady || states[4] == FlowState::steady));
  }
  MESSAGE(steady_at_third << " of 20 noisy constants judged steady at the third window");
  CHECK(steady_at_third >= 15);
}

TEST_CASE("a relaxation is judged steady only once its drift per window is below the noise") {
  SteadyStateDetector d(k_window, k_max_speed);
  // e(t) = 5 (1 - exp(-t / 300)): drift per window 5 exp(-t/300) (1 - exp(-1/3)), noise 0.05 * 5 / sqrt(100)
  const auto states = feed(d, 20, [](double t) { return 5.0 * (1.0 - std::exp(-t / 300.0)); }, 0.05);
  std::size_t first_steady = 0;
  for (std::size_t w = 0; w < states.size() && !first_steady; ++w)
    if (states[w] == FlowState::steady) first_steady = w + 1;
  MESSAGE("relaxation judged steady after window " << first_steady);
  REQUIRE(first_steady > 0);
  // By then the remaining drift per window must be comparable to the window's standard error
  // (0.05 * 5 / sqrt(100) = 0.025 for the energy).
  const double t = static_cast<double>(first_steady * k_window);
  CHECK(5.0 * std::exp(-t / 300.0) * (1.0 - std::exp(-100.0 / 300.0)) < 0.15);
  CHECK(first_steady >= 6);
}

TEST_CASE("uniform acceleration is accelerating once past the speed bound, and never steady") {
  SteadyStateDetector d(k_window, k_max_speed);
  // Energy 1 + 1e-5 t^2 passes 4.5 (rms speed 3) at t = 592, in window 6.
  const auto states = feed(d, 10, [](double t) { return 1.0 + 1e-5 * t * t; }, 0.05);
  for (FlowState s : states) CHECK(s != FlowState::steady);
  CHECK(states[4] == FlowState::developing);
  CHECK(states.back() == FlowState::accelerating);
}

TEST_CASE("a restored detector judges by the speed bound it is given, not the one it was saved with") {
  // A resume may raise run.max_speed (a deep layer's steady speed is above the default): the
  // uniform acceleration above, saved at window 5 under the bound 3 and restored under 30, is
  // not accelerating by window 10 (rms speed 4.5 there), while the detector that went on is.
  SteadyStateDetector d(k_window, k_max_speed);
  feed(d, 5, [](double t) { return 1.0 + 1e-5 * t * t; }, 0.05);
  SteadyStateDetector restored = SteadyStateDetector::deserialize(d.serialize());
  restored.set_max_speed(30.0);
  auto later = [](double t) { return 1.0 + 1e-5 * (t + 500.0) * (t + 500.0); };
  const auto went_on = feed(d, 5, later, 0.05, 2);
  const auto raised = feed(restored, 5, later, 0.05, 2);
  CHECK(went_on.back() == FlowState::accelerating);
  for (FlowState s : raised) CHECK(s != FlowState::accelerating);
}

TEST_CASE("a flow started from rest that relaxes to a steady speed is not called accelerating") {
  // v = 2.5 (1 - exp(-t / 400)): its energy rises by growing steps until t = 0.7 * 400, but its
  // speed stays below the bound; the detector calls it steady in the end.
  SteadyStateDetector d(k_window, k_max_speed);
  const auto states = feed(d, 40, [](double t) { const double v = 2.5 * (1.0 - std::exp(-t / 400.0)); return 0.5 * v * v; }, 0.02);
  for (FlowState s : states) CHECK(s != FlowState::accelerating);
  CHECK(states.back() == FlowState::steady);
}

TEST_CASE("a flow that dies out is stopped") {
  SteadyStateDetector d(k_window, k_max_speed);
  const auto states = feed(d, 6, [](double t) { return 2.0 * std::exp(-t / 20.0); }, 0.01);
  CHECK(states.back() == FlowState::stopped);
}

// A pile below the angle of repose whose contacts ring (KE/N near 1e-4, as Hertz piles do for
// millions of steps) but whose flux averages to zero is stopped once a stopped flux is set; a slow
// flow of five times that flux is not.
TEST_CASE("a ringing pile that does not flow is stopped by its flux; a slow flow is not") {
  auto states_of = [](double mean_flux, double stopped_flux) {
    SteadyStateDetector d(k_window, k_max_speed);
    d.set_stopped_flux(stopped_flux);
    std::mt19937_64 rng(7);
    std::normal_distribution<double> gauss(0.0, 1.0);
    std::vector<FlowState> states;
    for (std::size_t w = 0; w < 6; ++w) {
      for (std::size_t k = 0; k < k_window; ++k) d.add(1e-4 * (1.0 + 0.5 * gauss(rng)), mean_flux + 1e-3 * gauss(rng));
      states.push_back(d.state());
    }
    return states;
  };
  const auto ringing = states_of(0.0, 0.01);
  CHECK(ringing[0] == FlowState::developing);
  CHECK(ringing[1] == FlowState::stopped);
  CHECK(ringing.back() == FlowState::stopped);
  for (FlowState s : states_of(0.0, 0.0)) CHECK(s != FlowState::stopped);  // the energy rule alone
  for (FlowState s : states_of(0.05, 0.01)) CHECK(s != FlowState::stopped);
}

// Window means that scatter far more than their block errors (slow fluctuations, as in a deep
// flow): the three-window rule cannot pass, the no-trend rule does once five windows are in; the
// same scatter on a ramp of twice its size per window is never steady.
TEST_CASE("slow fluctuations: steady by the no-trend rule without a trend, never with one") {
  auto states_of = [](double ramp_per_window, unsigned seed) {
    SteadyStateDetector d(k_window, k_max_speed);
    std::mt19937_64 rng(seed);
    std::normal_distribution<double> gauss(0.0, 1.0);
    std::vector<FlowState> states;
    for (std::size_t w = 0; w < 12; ++w) {
      const double offset = 0.5 * gauss(rng) + ramp_per_window * static_cast<double>(w);
      for (std::size_t k = 0; k < k_window; ++k)
        d.add(2.0 + offset + 1e-3 * gauss(rng), 5.0 + 2.0 * offset + 1e-3 * gauss(rng));
      states.push_back(d.state());
    }
    return states;
  };
  int steady_by_window_8 = 0;
  for (unsigned seed = 1; seed <= 20; ++seed) {
    const auto flat = states_of(0.0, seed);
    for (std::size_t w = 0; w < 4; ++w) CHECK(flat[w] == FlowState::developing);  // needs five windows
    steady_by_window_8 += std::find(flat.begin(), flat.begin() + 8, FlowState::steady) != flat.begin() + 8;
    for (FlowState s : states_of(1.0, seed)) CHECK(s != FlowState::steady);
  }
  MESSAGE(steady_by_window_8 << " of 20 trendless series steady by the eighth window");
  CHECK(steady_by_window_8 >= 16);
}

TEST_CASE("the detector's state survives a round trip through text exactly") {
  SteadyStateDetector d(k_window, k_max_speed);
  feed(d, 2, [](double) { return 3.0; }, 0.1);
  for (int k = 0; k < 37; ++k) d.add(3.0 + 0.01 * k, 6.0);
  SteadyStateDetector back = SteadyStateDetector::deserialize(d.serialize());
  CHECK(back.serialize() == d.serialize());
  feed(d, 1, [](double) { return 3.0; }, 0.1, 7);
  feed(back, 1, [](double) { return 3.0; }, 0.1, 7);
  CHECK(back.serialize() == d.serialize());
  CHECK_THROWS_AS(SteadyStateDetector::deserialize("detector 100 5"), std::runtime_error);
}

TEST_CASE("a flow whose base layer comes apart from its bulk while it speeds up has lifted off") {
  SteadyStateDetector d(k_window, k_max_speed);
  const auto states = feed_layered(d, 12, lifting_off, 0.02, 0.005);
  const std::size_t at = first_window(states, FlowState::lifted_off);
  MESSAGE("lifted off at window " << at);
  // Window 8 (t in [700, 800)) averages 6.0 % below the bulk, at the threshold but not past it by
  // twice its error (the trend inside the window makes its block error ~0.003); window 9 (7.8 %)
  // is clear of it.
  CHECK((at == 9 || at == 10));
  for (std::size_t w = 0; w + 1 < at; ++w) CHECK(states[w] == FlowState::developing);
  REQUIRE(at > 0);
  CHECK(std::sqrt(2.0 * d.windows()[at - 1].energy) < k_max_speed);  // the speed bound alone would not end it
  CHECK(first_window(states, FlowState::accelerating) == 0);
  // And a steady-mode run ends on it, as on the other verdicts above theta_max and on a stop.
  CHECK(ends_steady_run(states[at - 1]));
  CHECK(ends_steady_run(FlowState::accelerating));
  CHECK(ends_steady_run(FlowState::stopped));
  CHECK(!ends_steady_run(FlowState::developing));
  CHECK(!ends_steady_run(FlowState::steady));
}

TEST_CASE("a flow spinning up from rest, dilating next to the base with its bulk, has not lifted off") {
  // v = 2.5 (1 - exp(-t / 400)), as above; the bulk loosens from 0.59 to 0.57 and the base layer
  // from 0.59 to 3.5 % below the bulk, as the paper's 3D cell does at 22 and 26 degrees. Twenty
  // noise seeds: none lifts off, all end steady.
  for (unsigned seed = 1; seed <= 20; ++seed) {
    SteadyStateDetector d(k_window, k_max_speed);
    const auto states = feed_layered(d, 40, [](double t) {
      const double x = 1.0 - std::exp(-t / 400.0), v = 2.5 * x, bulk = 0.59 - 0.02 * x;
      return LayeredSample{0.5 * v * v, bulk * (1.0 - 0.035 * x), bulk};
    }, 0.02, 0.005, seed);
    CHECK(first_window(states, FlowState::lifted_off) == 0);
    CHECK(states.back() == FlowState::steady);
  }
}

TEST_CASE("a steady flow with a loose base layer has not lifted off, nor has a dense one that accelerates") {
  // Steady, its base layer looser than the bulk by more than the threshold (a base whose pockets
  // hold a loose first layer): no rise in the energy, no lift-off.
  SteadyStateDetector loose(k_window, k_max_speed);
  const auto steady = feed_layered(loose, 8, [](double) { return LayeredSample{2.0, 0.50, 0.58}; }, 0.05, 0.005);
  CHECK(first_window(steady, FlowState::lifted_off) == 0);
  CHECK(first_window(steady, FlowState::steady) > 0);
  // Uniform acceleration past the speed bound with the base layer as dense as the bulk: the speed
  // rule's accelerating, not lifted off.
  SteadyStateDetector dense(k_window, k_max_speed);
  const auto fast = feed_layered(dense, 10, [](double t) { return LayeredSample{1.0 + 1e-5 * t * t, 0.58, 0.58}; },
                                 0.05, 0.005);
  CHECK(first_window(fast, FlowState::lifted_off) == 0);
  CHECK(fast.back() == FlowState::accelerating);
}

TEST_CASE("a run resumed from a state without layer means is judged at its next window close") {
  // A detector whose state predates the layer means (the text ends before " layers"): four windows
  // of rising energy and half an open window, as a checkpoint of such a run holds them.
  SteadyStateDetector before(k_window, k_max_speed);
  feed(before, 4, [](double t) { return 1.0 + 0.003 * t; }, 0.02);
  for (std::size_t k = 0; k < k_window / 2; ++k) before.add(1.0 + 0.003 * static_cast<double>(4 * k_window + k), 2.0);
  std::string text = before.serialize();
  text = text.substr(0, text.find(" layers")) + "\n";
  SteadyStateDetector d = SteadyStateDetector::deserialize(text);
  REQUIRE(d.windows().size() == 4);
  CHECK(std::isnan(d.windows().back().base_phi));
  // The rest of the open window, from a flow already lifted off: its base layer 14 % below the bulk.
  for (std::size_t k = k_window / 2; k < k_window; ++k)
    d.add(1.0 + 0.003 * static_cast<double>(4 * k_window + k), 2.0, {0.50, 0.58});
  CHECK(d.windows().size() == 5);
  CHECK(d.state() == FlowState::lifted_off);
  // The old text written again carries the layer means, and reads back the same.
  CHECK(SteadyStateDetector::deserialize(d.serialize()).serialize() == d.serialize());
  // Resumed the same way, a flow that does not speed up, with the same loose base layer (nothing to
  // compare it with but the bulk): the energy says it has not lifted off.
  SteadyStateDetector level(k_window, k_max_speed);
  feed(level, 4, [](double) { return 2.0; }, 0.02);
  text = level.serialize();
  SteadyStateDetector resumed = SteadyStateDetector::deserialize(text.substr(0, text.find(" layers")) + "\n");
  feed_layered(resumed, 1, [](double) { return LayeredSample{2.0, 0.50, 0.58}; }, 0.02, 0.005);
  CHECK(resumed.state() != FlowState::lifted_off);
}

TEST_CASE("the layer means survive the text round trip; a state number past the last is refused") {
  SteadyStateDetector d(k_window, k_max_speed);
  feed_layered(d, 3, lifting_off, 0.02, 0.005);
  for (int k = 0; k < 37; ++k) d.add(3.0, 6.0, {0.55 + 1e-3 * k, 0.58});
  const SteadyStateDetector back = SteadyStateDetector::deserialize(d.serialize());
  CHECK(back.serialize() == d.serialize());
  CHECK(back.windows().back().base_phi == d.windows().back().base_phi);
  CHECK_THROWS_AS(SteadyStateDetector::deserialize("detector 100 10 0x1.8p+1 5 0 0"), std::runtime_error);
  CHECK_THROWS_AS(SteadyStateDetector::deserialize("detector 100 10 0x1.8p+1 0 0 0 extra"), std::runtime_error);
}

namespace {

// tests/chute/data/liftoff_replay.csv: per run, ten block means per detector window of KE/N and
// flux, with the packing fractions next to the base and in the bulk (extract_liftoff_replay.py).
std::map<std::string, std::vector<LayeredSample>> read_replay() {
  std::ifstream in(std::string(DEM_SOURCE_DIR) + "/tests/chute/data/liftoff_replay.csv");
  REQUIRE(in.good());
  std::map<std::string, std::vector<LayeredSample>> runs;
  std::string line;
  std::getline(in, line);  // the '#' line
  std::getline(in, line);  // the header
  while (std::getline(in, line)) {
    std::istringstream row(line);
    std::string run, cell;
    std::vector<double> v;
    std::getline(row, run, ',');
    while (std::getline(row, cell, ',')) v.push_back(std::stod(cell));
    REQUIRE(v.size() == 6);  // window, step, KE/N, flux, base layer, bulk
    runs[run].push_back({v[2], v[4], v[5]});
  }
  return runs;
}

// The replay through a detector of ten samples per window (one per block, so that its window means
// and block errors are the run's); the base layer scaled by `base_factor` in the last window.
std::vector<FlowState> replay(const std::vector<LayeredSample>& samples, double base_factor = 1.0) {
  SteadyStateDetector d(10, 50.0);
  std::vector<FlowState> states;
  for (std::size_t k = 0; k < samples.size(); ++k) {
    const bool last_window = k + 10 >= samples.size();
    const LayeredSample& s = samples[k];
    d.add(s.energy, 2.0 * s.energy, {s.base * (last_window ? base_factor : 1.0), s.bulk});
    if (d.windows().size() * 10 == k + 1) states.push_back(d.state());
  }
  return states;
}

}  // namespace

// The paper's 3D cell (8000 spheres, ~40 d deep) at 22 degrees, spinning up (KE/N 0.6 to 15), and
// at 26 degrees, KE/N rising by ~30 per window to 141 over six windows: in both the base layer
// loosens with the bulk, staying within 3.5 % of it, so neither has lifted off. At 26 the energy
// half of the rule holds (three significant rises); the same series with its last window's base
// layer a further 4 % looser (7 % below the bulk) lifts off, so it is the layer that decides.
TEST_CASE("replayed 3D runs: 22 and 26 degrees spinning up have not lifted off; 26 would with its base layer apart") {
  const auto runs = read_replay();
  REQUIRE(runs.count("3d-22"));
  REQUIRE(runs.count("3d-26"));
  for (const auto& [name, samples] : runs) {
    REQUIRE(samples.size() == 60);
    const auto states = replay(samples);
    MESSAGE(name << ": " << std::string(flow_state_name(states.back())));
    CHECK(first_window(states, FlowState::lifted_off) == 0);
    CHECK(first_window(states, FlowState::steady) == 0);  // both still rising
  }
  CHECK(replay(runs.at("3d-26"), 0.96).back() == FlowState::lifted_off);
  CHECK(replay(runs.at("3d-22"), 0.96).back() != FlowState::lifted_off);  // 1.7 + 4 %: still within 6 % of its bulk
}
