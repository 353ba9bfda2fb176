// Hard cases for the time step: the largest stable dt of each integrator against linear stability
// theory, the overlap guard on violent impacts, the abort on a non-finite state, and a collision
// across the periodic boundary. Units: d = m = g = 1.
#include <doctest/doctest.h>

#include <array>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "kernel/simulation.hpp"
#include "scenes/accuracy_scenes.hpp"
#include "tests/support/thread_count.hpp"

using namespace dem;
using namespace dem::test;
using namespace dem::scenes;

namespace {

constexpr Integrator k_vv = Integrator::velocity_verlet;
constexpr Integrator k_gear = Integrator::gear3;

std::string name_of(Integrator integrator) { return integrator == k_gear ? "Gear" : "Verlet"; }

// --- Linear stability theory: one step of each scheme on x'' = -x - 2 zeta x' (omega_0 = 1) is
// a linear map of the state; the scheme is stable iff all eigenvalues lie inside the unit
// circle. Both maps are written out here from the schemes' definitions, independently of the
// kernel code, and tested by the Schur-Cohn criterion on their characteristic polynomial.
using Matrix = std::vector<std::vector<double>>;

// Velocity Verlet with the dashpot at the mid-step velocity; state (x, w = v(t - dt/2)).
Matrix verlet_map(double u, double zeta) {
  // w' = w + u (-x - 2 zeta w),  x' = x + u w'
  return {{1.0 - u * u, u * (1.0 - 2.0 * zeta * u)}, {-u, 1.0 - 2.0 * zeta * u}};
}

// Gear (1/6, 5/6, 1, 1/3) with the force at the predicted x and v; state (x, v, a, b).
Matrix gear_map(double u, double zeta) {
  Matrix m(4, std::vector<double>(4));
  for (int k = 0; k < 4; ++k) {
    std::array<double, 4> s{};
    s[k] = 1.0;
    const double xp = s[0] + u * s[1] + u * u / 2 * s[2] + u * u * u / 6 * s[3];
    const double vp = s[1] + u * s[2] + u * u / 2 * s[3];
    const double ap = s[2] + u * s[3];
    const double an = -xp - 2.0 * zeta * vp;
    const double e = an - ap;
    const double out[4] = {xp + u * u / 12 * e, vp + 5.0 * u / 12 * e, an, s[3] + e / u};
    for (int r = 0; r < 4; ++r) m[r][k] = out[r];
  }
  return m;
}

// Characteristic polynomial det(z I - A), coefficients c[0] + c[1] z + ... + z^n (Faddeev-LeVerrier).
std::vector<double> characteristic_polynomial(const Matrix& a) {
  const std::size_t n = a.size();
  std::vector<double> c(n + 1, 0.0);
  c[n] = 1.0;
  Matrix m(n, std::vector<double>(n, 0.0));  // M_0 = 0
  for (std::size_t k = 1; k <= n; ++k) {
    Matrix next(n, std::vector<double>(n, 0.0));
    for (std::size_t i = 0; i < n; ++i) {
      for (std::size_t j = 0; j < n; ++j)
        for (std::size_t l = 0; l < n; ++l) next[i][j] += a[i][l] * m[l][j];
      next[i][i] += c[n - k + 1];
    }
    double trace = 0.0;
    for (std::size_t i = 0; i < n; ++i)
      for (std::size_t l = 0; l < n; ++l) trace += a[i][l] * next[l][i];
    c[n - k] = -trace / static_cast<double>(k);
    m = next;
  }
  return c;
}

// Schur-Cohn: all roots strictly inside the unit circle iff |c_0| < |c_n| and the reduced
// polynomial (c_n c_k - c_0 c_{n-k}, k = 1..n, of degree n - 1) has the same property. Applied to
// p((1 + 1e-12) z), so that roots on the circle (velocity Verlet without damping) count as stable.
bool roots_inside_unit_circle(std::vector<double> c) {
  double scale = 1.0;
  for (double& ck : c) {
    ck *= scale;
    scale *= 1.0 + 1e-12;
  }
  while (c.size() > 1) {
    const std::size_t n = c.size() - 1;
    if (!(std::fabs(c[0]) < std::fabs(c[n]))) return false;
    std::vector<double> reduced(n);
    for (std::size_t k = 1; k <= n; ++k) reduced[k - 1] = c[n] * c[k] - c[0] * c[n - k];
    c = reduced;
  }
  return true;
}

// The largest omega_0 dt at which `stable(u)` holds, by bisection from a stable lo and unstable hi.
template <class Stable>
double stability_edge(Stable&& stable, double lo, double hi, int iterations) {
  REQUIRE(stable(lo));
  REQUIRE(!stable(hi));
  for (int k = 0; k < iterations; ++k) {
    const double mid = 0.5 * (lo + hi);
    (stable(mid) ? lo : hi) = mid;
  }
  return lo;
}

double theory_limit(Integrator integrator, double zeta) {
  return stability_edge(
      [&](double u) {
        return roots_inside_unit_circle(characteristic_polynomial(integrator == k_gear ? gear_map(u, zeta)
                                                                                         : verlet_map(u, zeta)));
      },
      0.1, 3.0, 60);
}

// --- The same through the real Simulation: a sphere pressed onto a frozen one by a body force
// oscillates about the equilibrium overlap without leaving the contact (a bonded pair, with the
// real force loop, neighbour list and integrator), starting at rest `start` delta_eq from it.
// Unstable: over the last third of `steps` the amplitude exceeds 1.5 times the initial one, or
// the state becomes non-finite. (A growth test, not a blow-up test: above its limit Gear's
// predictor overshoots out of the contact, where the force vanishes, and the growing mode
// saturates into a bounded chatter of about 3 times the initial amplitude.)
bool pressed_pair_stable(const ContactModel& model, Integrator integrator, double dt, double g, int steps,
                         double start = 0.2) {
  ParticleColumns<3> p;
  p.add(ParticleId{0}, 5.0, 5.0, 5.0, 1.0, 1.0);
  const double delta_eq = model.shape == ForceShape::linear ? g / model.k_n : std::pow(g / model.k_n, 2.0 / 3.0);
  const double amplitude = start * delta_eq;
  p.add(ParticleId{1}, 5.0, 5.0, 6.0 - delta_eq - amplitude, 1.0, 1.0);
  p.freeze(0);
  SimulationSettings s = settings_for(model, dt, integrator);
  s.body_force = {0.0, 0.0, -g};
  s.allow_unstable_dt = true;
  s.guard.check_finite = false;  // a non-finite overlap fails the amplitude test below
  Simulation<3> sim(std::move(p), PeriodicBox(20.0, 20.0), s);
  const ParticleIndex mobile = sim.neighbors().slot_of_id()[1], base = sim.neighbors().slot_of_id()[0];
  constexpr int k_stride = 7;  // sampled every 7 steps: odd, so a period-2 mode cannot hide
  for (int step = 0; step < steps; step += k_stride) {
    sim.run(k_stride);
    const double delta = 1.0 - (sim.particles().pos_z[mobile] - sim.particles().pos_z[base]);
    const double limit = 3 * step < 2 * steps ? 10.0 : 1.5;
    if (!(std::fabs(delta - delta_eq) < limit * amplitude)) return false;
  }
  return true;
}

ContactModel normal_only(const char* preset, bool damped) {
  ContactModel m = contact_preset(preset);
  m.mu = 0.0;
  if (!damped) m.damping_n = 0.0;
  return m;
}

}  // namespace

TEST_CASE("linear stability theory: velocity Verlet omega_0 dt < 2 (sqrt(1 + zeta^2) - zeta), Gear sqrt(2) undamped") {
  for (double zeta : {0.0, 0.01873, 0.1, 0.3}) {
    const double closed_form = 2.0 * (std::sqrt(1.0 + zeta * zeta) - zeta);
    CHECK(theory_limit(k_vv, zeta) == doctest::Approx(closed_form).epsilon(1e-12));
    MESSAGE("zeta " << zeta << ": Verlet " << theory_limit(k_vv, zeta) << ", Gear " << theory_limit(k_gear, zeta));
  }
  CHECK(theory_limit(k_gear, 0.0) == doctest::Approx(k_gear3_stability_bound).epsilon(1e-12));
  CHECK(theory_limit(k_gear, 0.01873) < theory_limit(k_gear, 0.0));  // damping lowers both limits
}

TEST_CASE("the largest stable dt of a pressed contact, found by bisection, is the theory's") {
  const SingleThreaded one_thread;  // two particles
  // 2d-linear normal spring, with and without its dashpot, on a sphere pressed by g = 100 onto a
  // frozen one: omega_0 = sqrt(k_n / m), zeta = k_n tau_n / (2 m omega_0) = 0.01873.
  for (bool damped : {false, true}) {
    const ContactModel model = normal_only("2d-linear", damped);
    const double omega_0 = std::sqrt(model.k_n);
    const double zeta = 0.5 * model.k_n * model.damping_n / omega_0;
    for (Integrator integrator : {k_vv, k_gear}) {
      const double theory = theory_limit(integrator, zeta);
      const double measured = stability_edge(
          [&](double u) { return pressed_pair_stable(model, integrator, u / omega_0, 100.0, 6000); }, 0.9 * theory,
          1.1 * theory, 12);
      MESSAGE(name_of(integrator) << std::string(damped ? " damped" : " undamped") << ": largest stable omega_0 dt "
                                  << measured << " (dt = " << measured / omega_0 << "), theory " << theory);
      CHECK(measured == doctest::Approx(theory).epsilon(2e-3));
    }
  }
}

TEST_CASE("the largest stable dt of a pressed Hertz contact follows its tangent stiffness at the overlap") {
  const SingleThreaded one_thread;  // two particles
  // Hertz: omega_0^2 = 1.5 k_n sqrt(delta / d) / m at the equilibrium overlap (g = 2236 presses
  // to delta = 0.05 d, the overlap velocity_verlet_dt_limit assumes). Small oscillations about it
  // (amplitude 0.01 delta_eq: the stiffness varies by 0.5%) see the tangent stiffness, so the
  // limits are the linear ones for that omega_0.
  const ContactModel model = normal_only("3d-hertz", false);
  const double g = 2236.0;
  const double delta_eq = std::pow(g / model.k_n, 2.0 / 3.0);
  const double omega_0 = std::sqrt(1.5 * model.k_n * std::sqrt(delta_eq));
  CHECK(delta_eq == doctest::Approx(0.05).epsilon(1e-3));
  CHECK(velocity_verlet_dt_limit(model, 3, 1.0, 0.5) == doctest::Approx(2.0 / omega_0 / std::sqrt(2.0)).epsilon(2e-3));
  for (Integrator integrator : {k_vv, k_gear}) {
    const double theory = theory_limit(integrator, 0.0);
    const double measured = stability_edge(
        [&](double u) { return pressed_pair_stable(model, integrator, u / omega_0, g, 6000, 0.01); }, 0.9 * theory,
        1.1 * theory, 12);
    MESSAGE(name_of(integrator) << " Hertz at delta = 0.05: largest stable omega_0 dt " << measured
                                << " (dt = " << measured / omega_0 << "), theory " << theory);
    CHECK(measured == doctest::Approx(theory).epsilon(5e-3));
  }
}

TEST_CASE("a Gear time step at or above its stability limit is refused, naming Gear") {
  ParticleColumns<3> p;
  p.add(ParticleId{0}, 5.0, 5.0, 5.0, 1.0, 1.0);
  p.add(ParticleId{1}, 7.0, 5.0, 5.0, 1.0, 1.0);
  const ContactModel model = contact_preset("2d-linear");
  const double verlet_limit = velocity_verlet_dt_limit(model, 3, 1.0, 0.5);
  const double gear_limit = verlet_limit * k_gear3_stability_bound / 2.0;
  CHECK_NOTHROW(Simulation<3>(p, PeriodicBox(20.0, 20.0), settings_for(model, 0.99 * gear_limit, k_gear)));
  CHECK_THROWS_WITH_AS(Simulation<3>(p, PeriodicBox(20.0, 20.0), settings_for(model, 1.01 * gear_limit, k_gear)),
                       doctest::Contains("Gear stability limit"), std::invalid_argument);
  CHECK_NOTHROW(Simulation<3>(p, PeriodicBox(20.0, 20.0), settings_for(model, 1.01 * gear_limit, k_vv)));
}

TEST_CASE("impacts at 10 and 100 sqrt(g d): the overlap guard reports the pair and the step past its limit") {
  // Relative impact speed v, m_eff = 1/2: the largest overlap is v sqrt(m_eff / k_n) (linear:
  // 0.016 at 10, 0.16 at 100) and (5 m_eff v^2 / (4 k_n))^(2/5) (Hertz: 0.040, 0.25). With the
  // guard at 0.05 d the run at 10 completes with the model's e_n; the one at 100 stops with a
  // SimulationFault naming both particles and a step inside the contact.
  for (const std::string preset : {"3d-linear", "3d-hertz"}) {
    const ContactModel model = contact_preset(preset);
    for (Integrator integrator : {k_vv, k_gear}) {
      SimulationSettings s = settings_for(model, 1e-4, integrator);
      s.guard.overlap_limit = 0.05;
      s.guard.check_every = 1;
      const CollisionRun slow = collide<3>(s, 10.0, 0.5);
      const double expected = model.shape == ForceShape::linear
                                  ? linear_contact_exact(model.k_n, model.damping_n, 0.5).restitution
                                  : contact_reference(model.shape, model.k_n, model.damping_n, 0.5, 10.0, 1e-8).restitution;
      MESSAGE(preset << " " << name_of(integrator) << " at 10: max overlap " << slow.max_overlap << ", e_n "
                     << slow.restitution << " (model " << expected << ")");
      CHECK(slow.max_overlap < 0.05);
      CHECK(std::fabs(slow.restitution - expected) < 5e-3);
      try {
        collide<3>(s, 100.0, 0.5);
        FAIL("the guard let an overlap above 0.05 d pass");
      } catch (const SimulationFault& fault) {
        const FaultReport& r = fault.report();
        MESSAGE(preset << " " << name_of(integrator) << " at 100: " << std::string(fault.what()));
        CHECK(r.kind == FaultReport::Kind::overlap);
        CHECK(r.value > 0.05);
        CHECK(r.value < 0.05 + 100.0 * 1e-4);  // caught within the step that crossed the limit
        CHECK(((r.first.value == 0 && r.second.value == 1) || (r.first.value == 1 && r.second.value == 0)));
        CHECK(r.step > 10);  // the contact begins after 10.5 steps
        CHECK(r.last_good == r.step - 1);
        CHECK(std::string(fault.what()).find("step " + std::to_string(r.step)) != std::string::npos);
        CHECK(std::string(fault.what()).find("(all below it at the check of step " + std::to_string(r.step - 1) + ")") !=
              std::string::npos);
      }
      // With the guard off the same impact runs to its end, well outside the contact model's
      // small-overlap regime: what the guard exists to flag.
      s.guard.overlap_limit = 0.0;
      const CollisionRun fast = collide<3>(s, 100.0, 0.5);
      MESSAGE("  unguarded at 100: max overlap " << fast.max_overlap << ", e_n " << fast.restitution);
      CHECK(fast.max_overlap > 0.14);
    }
  }
}

// A state that starts with an overlap above the limit: the periodic check at step 10 finds it, and
// no check had passed before (the starting state is checked only when asked), so the report must
// not claim one did; asked for, the check of the starting state says that is where it is.
TEST_CASE("an overlap in the starting state: the report says no check had passed, or that it is the start") {
  auto overlapping_pair = [] {
    ParticleColumns<3> p;
    p.add(ParticleId{0}, 5.0, 5.0, 5.0, 1.0, 1.0);
    p.add(ParticleId{1}, 5.8, 5.0, 5.0, 1.0, 1.0);  // overlap 0.2 of the contact diameter
    SimulationSettings s = settings_for(contact_preset("3d-linear"), 1e-4, k_vv);
    s.guard.overlap_limit = 0.05;
    s.guard.check_every = 10;
    return Simulation<3>(std::move(p), PeriodicBox(20.0, 20.0), s);
  };
  Simulation<3> unchecked = overlapping_pair();
  try {
    unchecked.run(50);
    FAIL("the guard let an overlap of 0.2 pass");
  } catch (const SimulationFault& fault) {
    const std::string what = fault.what();
    MESSAGE(what);
    CHECK(fault.report().step == 10);
    CHECK(fault.report().last_good == 0);
    CHECK(what.find("(no periodic check had passed since step 0)") != std::string::npos);
    CHECK(what.find("at the check of step") == std::string::npos);
  }
  Simulation<3> checked = overlapping_pair();
  try {
    checked.check_guards();
    FAIL("the check of the starting state let an overlap of 0.2 pass");
  } catch (const SimulationFault& fault) {
    const std::string what = fault.what();
    MESSAGE(what);
    CHECK(fault.report().step == 0);
    CHECK(what.find("at step 0 exceeds the guard's limit 0.05 (in the state the run starts from)") != std::string::npos);
  }
  // The same for a NaN: found at the first periodic check, none passed before it.
  Simulation<3> not_finite = overlapping_pair();
  not_finite.particles().vel_x[0] = std::numeric_limits<double>::quiet_NaN();
  try {
    not_finite.run(50);
    FAIL("a NaN went unnoticed");
  } catch (const SimulationFault& fault) {
    const std::string what = fault.what();
    MESSAGE(what);
    CHECK(fault.report().kind == FaultReport::Kind::not_finite);
    CHECK(what.find("(no periodic check had passed since step 0)") != std::string::npos);
    CHECK(what.find("at the check of step") == std::string::npos);
  }
}

// Two overlaps whose largest relative one (the guard's measure) and largest absolute one (the
// time series' max_overlap) are different pairs: each maximum must be taken on its own.
TEST_CASE("the largest overlap: its fraction of the contact diameter and its depth, each the largest of its kind") {
  ParticleColumns<3> p;
  p.add(ParticleId{0}, 5.0, 5.0, 5.0, 2.0, 1.0);
  p.add(ParticleId{1}, 6.9, 5.0, 5.0, 2.0, 1.0);    // depth 0.1, 0.05 of the contact diameter 2
  p.add(ParticleId{2}, 5.0, 12.0, 5.0, 0.5, 1.0);
  p.add(ParticleId{3}, 5.46, 12.0, 5.0, 0.5, 1.0);  // depth 0.04, 0.08 of the contact diameter 0.5
  Simulation<3> sim(std::move(p), PeriodicBox(20.0, 20.0), settings_for(contact_preset("3d-linear"), 1e-4, k_vv));
  const LargestOverlap o = sim.largest_overlap();
  CHECK(o.fraction == doctest::Approx(0.08).epsilon(1e-12));
  const auto& id = sim.particles().id;
  CHECK(std::min(id[o.i].value, id[o.j].value) == 2);
  CHECK(std::max(id[o.i].value, id[o.j].value) == 3);
  CHECK(o.depth == doctest::Approx(0.1).epsilon(1e-12));
}

TEST_CASE("a NaN or Inf in the state stops the run naming the particle id and the step") {
  for (Integrator integrator : {k_vv, k_gear}) {
    for (double bad : {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity()}) {
      ParticleColumns<3> p;
      for (std::uint32_t k = 0; k < 6; ++k) p.add(ParticleId{10 + k}, 2.0 + 1.5 * k, 5.0, 5.0, 1.0, 1.0);
      SimulationSettings s = settings_for(contact_preset("3d-hertz"), 1e-4, integrator);
      s.body_force = BodyForce::chute(20.0);
      s.guard.check_every = 1;
      Simulation<3> sim(std::move(p), PeriodicBox(20.0, 20.0), s);
      sim.run(40);
      const ParticleIndex victim = sim.neighbors().slot_of_id()[13];
      sim.particles().vel_z[victim] = bad;  // what a force blow-up leaves behind
      try {
        sim.run(100);
        FAIL("a non-finite velocity went unnoticed");
      } catch (const SimulationFault& fault) {
        const FaultReport& r = fault.report();
        MESSAGE(name_of(integrator) << ": " << std::string(fault.what()));
        CHECK(r.kind == FaultReport::Kind::not_finite);
        CHECK(r.first.value == 13);
        CHECK(r.step == 41);
        CHECK(std::string(fault.what()).find("id 13") != std::string::npos);
        CHECK(std::string(fault.what()).find("step 41") != std::string::npos);
      }
    }
  }
  // The default check (every 100 steps) catches it too, naming the step bracket.
  ParticleColumns<3> p;
  p.add(ParticleId{0}, 5.0, 5.0, 5.0, 1.0, 1.0);
  p.add(ParticleId{1}, 7.0, 5.0, 5.0, 1.0, 1.0);
  Simulation<3> sim(std::move(p), PeriodicBox(20.0, 20.0), settings_for(contact_preset("3d-hertz"), 1e-4, k_vv));
  sim.run(130);
  sim.particles().pos_x[sim.neighbors().slot_of_id()[1]] = std::numeric_limits<double>::quiet_NaN();
  try {
    sim.run(500);
    FAIL("a non-finite position went unnoticed");
  } catch (const SimulationFault& fault) {
    CHECK(fault.report().step == 200);
    CHECK(fault.report().last_good == 100);
  }
}

TEST_CASE("a collision across the periodic boundary gives the same e_n and contact time as one inside the box") {
  // The pair drifts at 3 d per time unit; particle 0's centre crosses x = L at mid-contact while
  // particle 1 sits across the boundary throughout, and a skin of 0.004 d forces a neighbour
  // build (each wrapping the positions back into the box) every 6 steps while they touch.
  for (Integrator integrator : {k_vv, k_gear}) {
    for (const std::string preset : {"2d-linear", "3d-hertz"}) {
      const ContactModel model = contact_preset(preset);
      SimulationSettings s = settings_for(model, 1e-4, integrator);
      s.neighbors.skin = 0.004;
      const double box = 12.0, drift = 3.0, phase = 0.37;
      const double t_c = model.shape == ForceShape::linear ? 4.97e-3 : 1.85e-2;  // at v = 1
      const double t_mid = (10.0 + phase) * s.dt + 0.5 * t_c;
      const CollisionRun inside = collide<3>(s, 1.0, phase, 0.0, 5.0, drift, box);
      const CollisionRun across = collide<3>(s, 1.0, phase, 0.0, box - (drift + 0.5) * t_mid, drift, box);
      MESSAGE(name_of(integrator) << " " << preset << ": e_n inside " << inside.restitution << ", across "
                                  << across.restitution << " (difference " << across.restitution - inside.restitution
                                  << "), t_c difference " << across.contact_time - inside.contact_time);
      CHECK(inside.wraps == 0);
      CHECK(across.wraps == 1);
      CHECK(std::fabs(across.restitution - inside.restitution) < 1e-9);
      CHECK(std::fabs(across.contact_time - inside.contact_time) < 1e-9);
    }
  }
}
