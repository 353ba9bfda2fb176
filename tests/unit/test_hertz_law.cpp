// The Hertz law of Table I (f = sqrt(delta / d), tau_s = 0) against targets that share no code with
// it. Units: d = m = g = 1.
//   - head-on e_n and contact time at five impact speeds, and the velocity and spin after oblique
//     impacts on a frozen sphere, pinned from tools/references/hertz_contact.py (scipy's DOP853 on
//     the paper's Eqs. 1-6 in variables of its own: two free spheres' own coordinates for the
//     head-on impact, the contact's polar frame with event-located stick-slip switches for the
//     oblique one), all through the real Simulation;
//   - the Coulomb cap following mu |F_n| step by step while the normal force changes, from a
//     scalar reading of Eqs. 4 and 6 in this file;
//   - the history carried across rebuilds and reorders: the same forces per particle id from a
//     shuffled storage order with a rebuild forced every few steps.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>

#include "kernel/simulation.hpp"
#include "scenes/accuracy_scenes.hpp"
#include "scenes/packings.hpp"
#include "tests/support/brute_force.hpp"
#include "tests/support/thread_count.hpp"
#include "tests/support/two_body.hpp"

using namespace dem;

namespace {

// Numbers printed by `python3 tools/references/hertz_contact.py` (Table I Hertz: k_n = 2e5,
// k_s = 2/7 k_n, tau_n = 1.25e-4, tau_s = 0, mu = 0.5; integrated to a relative tolerance of 1e-12).
struct HeadOnReference {
  double speed, restitution, contact_time;
};
constexpr HeadOnReference k_head_on[] = {
    {0.01, 0.990065748851, 4.647365297284e-02}, {0.1, 0.984310018313, 2.934023244546e-02},
    {1.0, 0.975269406157, 1.852990183306e-02},  {3.0, 0.969304462011, 1.488412785320e-02},
    {10.0, 0.961142598204, 1.170924566388e-02},
};

struct ObliqueReference {
  double v_n, v_t;
  double v_x, v_z, omega_y;  // of the mobile sphere after the contact
  double tangential;         // -(contact-point slip after) / (slip before)
  double exit_angle;         // turn of the contact normal, radians
  double sliding_time;       // time spent at the Coulomb cap (of a contact time near 0.024)
};
constexpr ObliqueReference k_oblique[] = {
    {1.0, 0.5, 0.221445723027, 0.977926076888, 1.435883989653, 1.010237585514, 8.808479e-03, 1.079548e-04},
    {1.0, 1.5, 0.668252383393, 0.951813733112, 4.285648250776, 0.999969183695, 2.642498e-02, 3.029495e-03},
    {1.0, 5.0, 4.353955289425, 0.489526514084, 3.610569646338, -0.494520249513, 1.058299e-01, 2.257052e-02},
};

ContactModel table_one_hertz() { return contact_preset("3d-hertz"); }

}  // namespace

TEST_CASE_TEMPLATE("Hertz head-on e_n and contact time match the independent scipy integration", T,
                   std::integral_constant<int, 2>, std::integral_constant<int, 3>) {
  // dt = 1e-5 (1170 to 4650 steps per contact), averaged over 8 impact phases: velocity Verlet's
  // dashpot lag leaves a first-order e_n error near 5e-6 at this dt (5e-5 at 1e-4 for the linear
  // law), and the contact time's crossings are interpolated to O(dt^2).
  constexpr int dim = T::value;
  const dem::test::SingleThreaded one_thread;
  const ContactModel model = table_one_hertz();
  for (const HeadOnReference& ref : k_head_on) {
    const auto o = dem::test::collide_head_on_phase_averaged<dim>(model, ref.speed, 1e-5, 8);
    const double rk4 = dem::scenes::contact_reference(ForceShape::hertz, model.k_n, model.damping_n, 0.5, ref.speed, 1e-7)
                           .restitution;
    MESSAGE("dim " << dim << " v " << ref.speed << ": e_n " << o.restitution_normal << " (scipy " << ref.restitution
                   << ", RK4 " << rk4 << "), t_c " << o.contact_time << " (scipy " << ref.contact_time << ")");
    CHECK(std::fabs(o.restitution_normal - ref.restitution) < 2e-5);
    CHECK(std::fabs(o.contact_time - ref.contact_time) < 1e-4 * ref.contact_time);
    CHECK(std::fabs(rk4 - ref.restitution) < 1e-8);  // the RK4 reference of accuracy_scenes.hpp agrees
  }
}

namespace {

struct HertzImpact {
  Vec3 velocity, spin;
  double exit_angle = 0.0;  // angle of the contact normal from z when the contact opened (interpolated)
  std::uint64_t contact_steps = 0;
};

// A spinless unit sphere moving (v_t, 0, -v_n) meets a frozen one directly below it: the gap closes
// `phase` of a step after the 10th step, with the normal along z at that moment.
HertzImpact hertz_oblique_impact(double v_n, double v_t, double dt, double phase) {
  const double lead = (10.0 + phase) * dt;
  ParticleColumns<3> p;
  p.freeze(p.add(ParticleId{0}, 10.0, 10.0, 10.0, 1.0, 1.0));
  const ParticleIndex s = p.add(ParticleId{1}, 10.0 - v_t * lead, 10.0, 11.0 + v_n * lead, 1.0, 1.0);
  p.vel_x[s] = v_t;
  p.vel_z[s] = -v_n;
  SimulationSettings settings;
  settings.contact = table_one_hertz();
  settings.body_force = BodyForce::none();
  settings.dt = dt;
  Simulation<3> sim(std::move(p), PeriodicBox(20.0, 20.0), settings);
  auto mobile = [&] { return sim.neighbors().slot_of_id()[1]; };
  auto frozen = [&] { return sim.neighbors().slot_of_id()[0]; };
  auto separation = [&] {
    const auto& q = sim.particles();
    const ParticleIndex a = mobile(), b = frozen();
    return sim.box().separation<3>(q.pos_x[a], q.pos_y[a], q.pos_z[a], q.pos_x[b], q.pos_y[b], q.pos_z[b]);
  };
  HertzImpact out;
  bool touched = false;
  double previous_gap = norm(separation()) - 1.0, previous_angle = 0.0;
  for (int step = 0; step < 1000000; ++step) {
    sim.run(1);
    const Vec3 r = separation();
    const double gap = norm(r) - 1.0, angle = std::atan2(r.x, r.z);
    if (gap < 0.0) {
      touched = true;
      ++out.contact_steps;
    }
    if (touched && gap >= 0.0) {
      const double w = -previous_gap / (gap - previous_gap);
      out.exit_angle = previous_angle + w * (angle - previous_angle);
      break;
    }
    previous_gap = gap;
    previous_angle = angle;
  }
  REQUIRE(touched);
  const auto& q = sim.particles();
  out.velocity = {q.vel_x[mobile()], q.vel_y[mobile()], q.vel_z[mobile()]};
  out.spin = {q.omega_x[mobile()], q.omega_y[mobile()], q.omega_z[mobile()]};
  return out;
}

}  // namespace

TEST_CASE("oblique Hertz impacts on a frozen sphere match the independent contact-frame integration") {
  // Three regimes of the same impact (v_n = 1): v_t / v_n = 0.5 sticks except at the last
  // 1e-4 of the contact (the cap falls to zero with the normal force); 1.5 slides for 3e-3 of
  // its 0.024; 5 slides throughout (the contact point's slip keeps its sign). The targets are the
  // sphere's velocity and spin after the contact, in the lab frame: they carry the normal's turn
  // (up to 6 degrees), the tangential spring k_s f(delta) u_t and the cap at once. dt = 2e-5 and
  // 1e-5 (1200 and 2400 steps per contact), four impact phases each.
  const dem::test::SingleThreaded one_thread;
  const int phases = 4;
  struct Mean {
    double v_x = 0.0, v_z = 0.0, omega_y = 0.0, tangential = 0.0;
  };
  for (const ObliqueReference& ref : k_oblique) {
    const double scale = std::hypot(ref.v_n, ref.v_t);  // velocities and omega R, against it
    Mean mean[2];
    const double dts[2] = {2e-5, 1e-5};
    for (int level = 0; level < 2; ++level)
      for (int k = 0; k < phases; ++k) {
        const HertzImpact o = hertz_oblique_impact(ref.v_n, ref.v_t, dts[level], (k + 0.5) / phases);
        // The slip of the contact point along the exit tangent t = (cos phi, 0, -sin phi):
        // v . t - omega_y d / 2 (Eq. 3, frozen partner), against v_t before.
        const double phi = o.exit_angle;
        const double slip_after = o.velocity.x * std::cos(phi) - o.velocity.z * std::sin(phi) - 0.5 * o.spin.y;
        const double tangential = -slip_after / ref.v_t;
        // One phase: the contact's edges (where the dashpot force and the cap jump) and each
        // stick-slip switch are placed to within a step, an O(dt / t_c) = 4e-4 to 8e-4 error.
        CHECK(std::fabs(o.velocity.x - ref.v_x) < 2e-3 * scale);
        CHECK(std::fabs(o.velocity.z - ref.v_z) < 2e-3 * scale);
        CHECK(std::fabs(o.spin.y - ref.omega_y) * 0.5 < 2e-3 * scale);
        CHECK(std::fabs(tangential - ref.tangential) < 4e-3);
        CHECK(std::fabs(phi - ref.exit_angle) < 1e-4);
        CHECK(std::fabs(o.velocity.y) + std::fabs(o.spin.x) + std::fabs(o.spin.z) == 0.0);  // stays planar
        Mean& m = mean[level];
        m.v_x += o.velocity.x / phases;
        m.v_z += o.velocity.z / phases;
        m.omega_y += o.spin.y / phases;
        m.tangential += tangential / phases;
      }
    // Velocity Verlet's error here is first order in dt (the dashpot's lag, the cap applied once
    // per step), so the phase averages at dt and dt/2 extrapolate (2 x(dt/2) - x(dt)) to the
    // reference with an O(dt^2) remainder.
    auto extrapolated = [&](double Mean::*field) { return 2.0 * mean[1].*field - mean[0].*field; };
    const double e_x = extrapolated(&Mean::v_x) - ref.v_x, e_z = extrapolated(&Mean::v_z) - ref.v_z;
    const double e_spin = 0.5 * (extrapolated(&Mean::omega_y) - ref.omega_y);
    const double e_tangential = extrapolated(&Mean::tangential) - ref.tangential;
    MESSAGE("v_t/v_n " << ref.v_t / ref.v_n << ": phase-averaged differences from scipy at dt = 2e-5 and 1e-5: v_x "
                       << mean[0].v_x - ref.v_x << ", " << mean[1].v_x - ref.v_x << "; v_z " << mean[0].v_z - ref.v_z
                       << ", " << mean[1].v_z - ref.v_z << "; omega_y R " << 0.5 * (mean[0].omega_y - ref.omega_y)
                       << ", " << 0.5 * (mean[1].omega_y - ref.omega_y) << "; tangential restitution "
                       << mean[0].tangential - ref.tangential << ", " << mean[1].tangential - ref.tangential
                       << "; extrapolated: " << e_x << ", " << e_z << ", " << e_spin << ", " << e_tangential);
    CHECK(std::fabs(e_x) < 2e-5 * scale);
    CHECK(std::fabs(e_z) < 2e-5 * scale);
    CHECK(std::fabs(e_spin) < 2e-5 * scale);
    CHECK(std::fabs(e_tangential) < 4e-5);
  }
}

namespace {

// The stick-slip schedule of one contact, driven kinematically: the overlap breathes,
// delta(t) = delta_0 (1 + 0.6 sin(2 pi t / period)), so |F_n| changes eightfold, and particle i
// spins about y so that the contact point slips along x at +speed, then -speed, then +speed
// (Eq. 3 with v_t = -(omega_i / 2) y x r12). Positions are those at the end of each step, the
// velocities those at its middle (what velocity Verlet's force call sees).
struct Drive {
  double delta_0 = 1e-3, period = 0.02, speed = 0.3;
  double delta(double t) const { return delta_0 * (1.0 + 0.6 * std::sin(2.0 * std::numbers::pi * t / period)); }
  double delta_rate(double t) const {
    return delta_0 * 0.6 * 2.0 * std::numbers::pi / period * std::cos(2.0 * std::numbers::pi * t / period);
  }
  double slip(double t) const { return t < 0.02 ? speed : t < 0.032 ? -speed : speed; }
};

}  // namespace

TEST_CASE("the Hertz tangential force sticks, then slides at mu |F_n| of the same step as F_n changes") {
  // The expected force is a scalar reading of the paper: while stuck, u_x grows by the slip times
  // dt (Eq. 4; the spin keeps the line of centres fixed, so its second term is zero) and
  // F_t = -k_s sqrt(delta/d) u_x (Eq. 6); when that would exceed mu |F_n| of this step
  // (F_n = k_n sqrt(delta/d) (delta + tau_n d delta/dt), Eq. 5), F_t = mu |F_n| against u, and u
  // is truncated to give it. The law sees the same kinematics, in vector form.
  const ContactModel model = table_one_hertz();
  const PaperLaw<ForceShape::hertz, true, false> law{model.k_n, model.k_t, model.damping_n, 0.0, model.mu};
  const Drive drive;
  const double dt = 1e-5;
  Vec3 u_t{};
  double u_expected = 0.0;
  int stuck = 0, sliding_rising = 0, sliding_falling = 0, sticks_again = 0;
  bool was_sliding = false;
  double worst_force = 0.0, worst_cap = 0.0, worst_u = 0.0, previous_cap = 0.0;
  for (int step = 0; step < 4500; ++step) {
    const double t_end = (step + 1) * dt, t_mid = (step + 0.5) * dt;
    const double delta = drive.delta(t_end), delta_rate = drive.delta_rate(t_mid);
    const double dist = 1.0 - delta, omega = -2.0 * drive.slip(t_mid) / dist;
    ContactKinematics k{};
    k.r12 = {0.0, 0.0, dist};
    k.dist_sq = dist * dist;
    k.radius_i = k.radius_j = 0.5;
    k.inv_mass_i = k.inv_mass_j = 1.0;
    k.v12 = {0.0, 0.0, -delta_rate};
    k.omega_i = {0.0, omega, 0.0};
    ContactResult r;
    law.evaluate<true>(k, u_t, dt, r);

    const double f = std::sqrt(delta);
    const double normal = model.k_n * f * (delta + model.damping_n * delta_rate);
    const double cap = model.mu * std::fabs(normal);
    u_expected += dt * drive.slip(t_mid);
    double force = -model.k_t * f * u_expected;
    const bool sliding = std::fabs(force) > cap;
    if (sliding) {
      force = std::copysign(cap, force);
      u_expected = -force / (model.k_t * f);
      (cap > previous_cap ? sliding_rising : sliding_falling) += 1;
    } else {
      ++stuck;
      sticks_again += was_sliding;
    }
    was_sliding = sliding;
    previous_cap = cap;
    const Vec3 force_t = r.force_i - Vec3{0.0, 0.0, normal};
    worst_force = std::max(worst_force, std::fabs(force_t.x - force) / cap);
    worst_u = std::max(worst_u, norm(u_t - Vec3{u_expected, 0.0, 0.0}) / (cap / (model.k_t * f)));
    if (sliding) worst_cap = std::max(worst_cap, std::fabs(norm(force_t) - cap) / cap);
    REQUIRE(std::fabs(r.force_i.z - normal) <= 1e-12 * std::fabs(normal));
  }
  MESSAGE("steps stuck " << stuck << ", sliding with |F_n| rising " << sliding_rising << ", falling "
                         << sliding_falling << ", stuck again after sliding " << sticks_again
                         << " times; largest |F_t - expected| / (mu |F_n|) " << worst_force
                         << ", while sliding | |F_t| - mu |F_n| | / (mu |F_n|) " << worst_cap
                         << ", |u_t - expected| / cap displacement " << worst_u);
  // The schedule visits every regime: stuck, sliding under a rising and under a falling cap, and
  // stuck again after each reversal of the slip.
  CHECK(stuck > 500);
  CHECK(sliding_rising > 300);
  CHECK(sliding_falling > 300);
  CHECK(sticks_again == 2);
  CHECK(worst_force < 1e-9);
  CHECK(worst_cap < 1e-12);
  CHECK(worst_u < 1e-9);
}

namespace {

// A Hertz packing under chute gravity: 6 x 5 x 7 spheres on a lattice of spacing 0.99 (overlaps
// up to 5 % after jitter), bottom layer frozen.
ParticleColumns<3> hertz_packing() { return dem::scenes::jittered_lattice<3>(6, 5, 7, 0.99, 0.03, true, 3); }

std::map<std::uint32_t, Vec3> forces_by_id(const ParticleColumns<3>& p, bool torque) {
  std::map<std::uint32_t, Vec3> out;
  for (std::size_t i = 0; i < p.size(); ++i)
    out[p.id[i].value] = torque ? Vec3{p.torque_x[i], p.torque_y[i], p.torque_z[i]}
                                : Vec3{p.force_x[i], p.force_y[i], p.force_z[i]};
  return out;
}

}  // namespace

TEST_CASE("Hertz history carried across rebuilds and reorders: a shuffled, often rebuilt run has the same forces per id") {
  // Run A keeps its storage order (no reorder) with a wide skin, so it never rebuilds here; run B
  // starts from a random permutation of the slots, reorders at every build, uses a narrow skin
  // and is forced through a rebuild with reorder every 7 steps. Both integrate the same physics;
  // their force sums run in different orders, so they agree to rounding, which a 300-step
  // trajectory in a dense packing grows to about 1e-12 of the largest force. A history lost,
  // reset or mixed up at any of B's builds would show at the size of the tangential forces,
  // which are checked to matter: forces with the history dropped differ by a few per cent.
  SimulationSettings a_settings;
  a_settings.contact = table_one_hertz();
  a_settings.body_force = BodyForce::chute(24.0);
  a_settings.neighbors.skin = 0.4;
  a_settings.neighbors.reorder_every = 0;
  SimulationSettings b_settings = a_settings;
  b_settings.neighbors.skin = 0.05;
  b_settings.neighbors.reorder_every = 1;

  ParticleColumns<3> shuffled = hertz_packing();
  std::vector<ParticleIndex> order(shuffled.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = static_cast<ParticleIndex>(i);
  std::shuffle(order.begin(), order.end(), std::mt19937_64(42));
  Column<double> scratch;
  shuffled.apply_permutation(order, scratch);
  const PeriodicBox box(6 * 0.99, 5 * 0.99);
  Simulation<3> a(hertz_packing(), box, a_settings);
  Simulation<3> b(std::move(shuffled), box, b_settings);

  double worst = 0.0, history_effect = 1e300;
  std::size_t fewest_sticky = 1 << 30;
  for (int block = 0; block < 43; ++block) {
    a.run(7);
    b.run(7);
    b.sync_point();  // a rebuild with reorder now, whatever the skin says
    // The force columns hold the forces of the last step (B's permuted with its slots).
    const auto fa = forces_by_id(a.particles(), false), fb = forces_by_id(b.particles(), false);
    const auto ta = forces_by_id(a.particles(), true), tb = forces_by_id(b.particles(), true);
    double scale = 0.0, diff = 0.0;
    for (const auto& [id, f] : fa) {
      scale = std::max(scale, norm(f));
      diff = std::max({diff, norm(f - fb.at(id)), norm(ta.at(id) - tb.at(id))});
    }
    worst = std::max(worst, diff / scale);
    // How much the history matters in this state: A's forces with and without its u_t.
    visit_contact_law(a_settings.contact, [&](const auto& law) {
      const auto& p = a.particles();
      const auto with = dem::test::brute_force_forces<3>(p, box, law, a_settings.body_force,
                                                         dem::test::history_by_id(p, a.contacts()));
      const auto without = dem::test::brute_force_forces<3>(p, box, law, a_settings.body_force, {});
      double effect = 0.0;
      for (const auto& [id, f] : with.force) effect = std::max(effect, norm(f - without.force.at(id)));
      history_effect = std::min(history_effect, effect / scale);
    });
    std::size_t sticky = 0;
    for (std::size_t c = 0; c < b.contacts().size(); ++c) sticky += b.contacts().touching(c) && norm(b.contacts().shear(c)) > 0.0;
    fewest_sticky = std::min(fewest_sticky, sticky);
  }
  MESSAGE("builds A " << a.neighbors().builds() << ", B " << b.neighbors().builds() << " (reorders "
                      << b.neighbors().reorders() << "); largest force or torque difference per id " << worst
                      << " of the largest force; dropping the history moves forces by at least " << history_effect
                      << "; fewest contacts with history " << fewest_sticky);
  CHECK(a.neighbors().builds() < 10);
  CHECK(b.neighbors().builds() >= 44);
  CHECK(b.neighbors().reorders() >= 20);  // permutations applied (a build that finds the order kept does none)
  CHECK(b.neighbors().lost_history() == 0);
  CHECK(fewest_sticky > 100);
  CHECK(history_effect > 1e-3);
  CHECK(worst < 1e-10);
}
