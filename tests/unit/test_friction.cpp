// Friction against analytic results: a sphere on an incline (rolling, sticking, sliding), the
// elastic tangential displacement u_t turned with a rigidly turning contact (the paper's Eq. 4),
// the Coulomb force against the slip on a turning normal, and oblique impacts in the sticking and
// sliding regimes (Eqs. 3, 4 and 6). Units: d = m = g = 1.
//
// The incline is the top of a huge frozen sphere (radius 1000) under gravity tilted by theta
// (Eq. 7): over the short runs here the sphere moves less than 2 d, so the contact normal turns by
// less than 2e-3 rad and the surface is flat to far better than the 1% asked of accelerations.
// The box is 5000 d wide, which leaves the cell grid fewer than 3 cells: the neighbour list then
// checks all pairs. Each scene has two particles, so it runs on one thread (thousands of tiny
// steps would otherwise be dominated by fork-join time).
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <string>
#include <vector>

#include "kernel/simulation.hpp"
#include "tests/support/thread_count.hpp"

using namespace dem;

namespace {

constexpr double k_mu = 0.5;
constexpr double k_radius = 0.5;      // of the unit sphere (disk)
constexpr double k_big_radius = 1000.0;

double radians(double degrees) { return degrees * std::numbers::pi / 180.0; }

ContactModel linear_model(double tau_n, double tau_s) {
  ContactModel m;
  m.parametrization = Parametrization::paper;
  m.shape = ForceShape::linear;
  m.k_n = 2e5;
  m.k_t = 2.0 / 7.0 * m.k_n;
  m.damping_n = tau_n;
  m.damping_t = tau_s;
  m.mu = k_mu;
  return m;
}

// One mobile particle (id 1) touching one frozen particle (id 0), seen through the simulation.
template <int Dim>
struct Pair {
  Simulation<Dim> sim;

  ParticleIndex slot(std::uint32_t id) const { return sim.neighbors().slot_of_id()[id]; }
  ParticleIndex mobile() const { return slot(1); }
  // Unit normal from the frozen particle's centre to the mobile one's.
  Vec3 normal() const {
    const auto& p = sim.particles();
    const ParticleIndex a = slot(1), b = slot(0);
    const Vec3 r = sim.box().template separation<Dim>(p.pos_x[a], p.pos_y[a], p.pos_z[a], p.pos_x[b], p.pos_y[b],
                                                      p.pos_z[b]);
    return (1.0 / norm(r)) * r;
  }
  double overlap() const {
    const auto& p = sim.particles();
    const ParticleIndex a = slot(1), b = slot(0);
    const Vec3 r = sim.box().template separation<Dim>(p.pos_x[a], p.pos_y[a], p.pos_z[a], p.pos_x[b], p.pos_y[b],
                                                      p.pos_z[b]);
    return p.radius[a] + p.radius[b] - norm(r);
  }
  // The stored elastic tangential displacement of the pair, as the mobile particle sees it (the
  // table keeps it for pair_i, whose force is -k_s u_t); zero if the pair is not listed.
  Vec3 u_t() const {
    const ContactTable& t = sim.contacts();
    const ParticleIndex a = slot(0), b = slot(1);
    for (std::size_t c = 0; c < t.size(); ++c)
      if ((t.pair_i[c] == a && t.pair_j[c] == b) || (t.pair_i[c] == b && t.pair_j[c] == a)) {
        const Vec3 u = t.shear(c);
        return t.pair_i[c] == mobile() ? u : -u;
      }
    return {};
  }
  Vec3 velocity() const {
    const auto& p = sim.particles();
    return {p.vel_x[mobile()], p.vel_y[mobile()], p.vel_z[mobile()]};
  }
  Vec3 spin() const {
    const auto& p = sim.particles();
    if constexpr (Dim == 2) return {0.0, p.omega_y[mobile()], 0.0};
    return {p.omega_x[mobile()], p.omega_y[mobile()], p.omega_z[mobile()]};
  }
  // Velocity of the mobile particle's surface at the contact point, less its normal part: the
  // slip against the frozen particle.
  Vec3 slip() const {
    const Vec3 n = normal();
    const Vec3 v_c = velocity() + cross(spin(), (-k_radius) * n);
    return v_c - dot(v_c, n) * n;
  }
};

// A unit sphere resting on top of the huge frozen sphere, at the overlap where the spring carries
// the normal weight m g cos(theta), so the normal spring starts in equilibrium.
Pair<3> sphere_on_incline(double theta_degrees, bool rotation, double tau_s) {
  const ContactModel model = linear_model(contact_preset("3d-linear").damping_n, tau_s);
  const double overlap = std::cos(radians(theta_degrees)) / model.k_n;
  ParticleColumns<3> p;
  p.freeze(p.add(ParticleId{0}, 2500.0, 2500.0, 0.0, 2.0 * k_big_radius, 1.0));
  const ParticleIndex s = p.add(ParticleId{1}, 2500.0, 2500.0, k_big_radius + k_radius - overlap, 1.0, 1.0);
  if (!rotation) p.inv_inertia[s] = 0.0;
  SimulationSettings settings;
  settings.contact = model;
  settings.body_force = BodyForce::chute(theta_degrees);
  settings.dt = 1e-4;
  return {Simulation<3>(std::move(p), PeriodicBox(5000.0, 5000.0), settings)};
}

struct Trace {
  std::vector<double> t, v_x, omega_y, x;
  double max_slip = 0.0, max_u_t = 0.0, mean_u_x = 0.0;
};

// Steps to t_end, recording each step after t_begin.
template <int Dim>
Trace record(Pair<Dim>& pair, double t_begin, double t_end) {
  Trace tr;
  while (pair.sim.time() < t_end - 0.5 * pair.sim.settings().dt) {
    pair.sim.run(1);
    if (pair.sim.time() < t_begin) continue;
    const Vec3 u = pair.u_t();
    tr.t.push_back(pair.sim.time());
    tr.v_x.push_back(pair.velocity().x);
    tr.omega_y.push_back(pair.spin().y);
    tr.x.push_back(pair.sim.particles().pos_x[pair.mobile()]);
    tr.max_slip = std::max(tr.max_slip, norm(pair.slip()));
    tr.max_u_t = std::max(tr.max_u_t, norm(u));
    tr.mean_u_x += u.x;
  }
  tr.mean_u_x /= static_cast<double>(tr.t.size());
  return tr;
}

// Least-squares slope of y against t.
double slope(const std::vector<double>& t, const std::vector<double>& y) {
  double mean_t = 0.0, mean_y = 0.0;
  for (std::size_t k = 0; k < t.size(); ++k) {
    mean_t += t[k];
    mean_y += y[k];
  }
  mean_t /= static_cast<double>(t.size());
  mean_y /= static_cast<double>(t.size());
  double s_ty = 0.0, s_tt = 0.0;
  for (std::size_t k = 0; k < t.size(); ++k) {
    s_ty += (t[k] - mean_t) * (y[k] - mean_y);
    s_tt += (t[k] - mean_t) * (t[k] - mean_t);
  }
  return s_ty / s_tt;
}

double relative_error(double measured, double expected) { return std::fabs(measured - expected) / std::fabs(expected); }

}  // namespace

TEST_CASE("sphere on an incline with rotation: rolls below tan(theta) = 3.5 mu, slides above") {
  const dem::test::ScopedThreadCount one_thread(1);
  const double k_s = linear_model(0.0, 0.0).k_t;
  SUBCASE("rolling without slip at theta = 20 degrees") {
    const double theta = radians(20.0);
    Pair<3> pair = sphere_on_incline(20.0, true, 0.0);
    const Trace tr = record(pair, 0.1, 1.1);
    const double a = slope(tr.t, tr.v_x), alpha = slope(tr.t, tr.omega_y);
    const double a_exact = 5.0 / 7.0 * std::sin(theta);
    // The undamped tangential spring (tau_s = 0) rings about its mean load (2/7) m g sin(theta)
    // at omega_t^2 = k_s (1/m + R^2/I) = k_s 7/2, starting from u_t = 0: u_t stays within twice
    // the mean displacement and the slip speed within mean displacement times omega_t, while the
    // sphere rolls 0.15 d.
    const double u_mean = 2.0 / 7.0 * std::sin(theta) / k_s, omega_t = std::sqrt(3.5 * k_s);
    MESSAGE("rolling: a = " << a << " (theory " << a_exact << "), alpha = " << alpha << " (a/R = " << a / k_radius
                            << "), max slip speed " << tr.max_slip << " (elastic bound " << u_mean * omega_t
                            << "), max |u_t| " << tr.max_u_t << " (elastic bound " << 2.0 * u_mean << ")");
    CHECK(relative_error(a, a_exact) < 0.01);
    CHECK(relative_error(alpha, a_exact / k_radius) < 0.01);
    CHECK(tr.max_slip < 1.05 * u_mean * omega_t);
    CHECK(tr.max_u_t < 1.05 * 2.0 * u_mean);
  }
  SUBCASE("sliding at theta = 70 degrees") {
    const double theta = radians(70.0);
    REQUIRE(std::tan(theta) > 3.5 * k_mu);
    Pair<3> pair = sphere_on_incline(70.0, true, 0.0);
    const Trace tr = record(pair, 0.1, 1.1);
    const double a = slope(tr.t, tr.v_x), alpha = slope(tr.t, tr.omega_y);
    const double a_exact = std::sin(theta) - k_mu * std::cos(theta);
    const double alpha_exact = 5.0 * k_mu * std::cos(theta) / (2.0 * k_radius);  // torque mu N R over 2/5 m R^2
    MESSAGE("sliding with rotation: a = " << a << " (theory " << a_exact << "), alpha = " << alpha << " (theory "
                                          << alpha_exact << "), slip speed at t = 1.1: " << tr.max_slip);
    CHECK(relative_error(a, a_exact) < 0.01);
    CHECK(relative_error(alpha, alpha_exact) < 0.01);
    CHECK(tr.max_slip > 0.9 * (a_exact - alpha_exact * k_radius) * 1.1);
  }
}

TEST_CASE("sphere on an incline with rotation locked: sticks below tan(theta) = mu, slides above") {
  const dem::test::ScopedThreadCount one_thread(1);
  const double k_s = linear_model(0.0, 0.0).k_t;
  SUBCASE("sticking at theta = 20 degrees, tangential dashpot on: comes to rest at u_t = m g sin(theta) / k_s") {
    // Without a tangential dashpot (tau_s = 0) the stuck contact is an undamped oscillator, so the
    // decay needs tau_s > 0; tau_s = tau_n here. The final state is static, so the spring alone
    // carries the load.
    const double theta = radians(20.0);
    REQUIRE(std::tan(theta) < k_mu);
    Pair<3> pair = sphere_on_incline(20.0, false, contact_preset("3d-linear").damping_n);
    const double x0 = pair.sim.particles().pos_x[pair.mobile()];
    pair.sim.run(50000);
    const double u_exact = std::sin(theta) / k_s;
    const double speed = norm(pair.velocity()), u = pair.u_t().x;
    const double moved = pair.sim.particles().pos_x[pair.mobile()] - x0;
    MESSAGE("stuck, damped: |v| = " << speed << ", u_t,x = " << u << " (theory " << u_exact << "), centre moved "
                                    << moved);
    CHECK(speed < 1e-8);
    CHECK(relative_error(u, u_exact) < 1e-4);
    CHECK(std::fabs(moved) < 2.0 * k_mu * std::cos(theta) / k_s);  // the elastic range: it never slid far
  }
  SUBCASE("sticking at theta = 20 degrees, tau_s = 0: u_t rings about m g sin(theta) / k_s") {
    // Load G = m g sin(theta), cap C = mu m g cos(theta), both per unit k_s as displacements.
    // Released from u_t = 0 the spring overshoots to 2G > C, so the sphere first slips: it sticks
    // until u_t = C / k_s, slides against C - G until it stops, then rings undamped between
    // (2G - C) / k_s and C / k_s. That puts the centre's furthest excursion at
    // C / k_s + (G C - C^2 / 2) / (k_s (C - G)) (energy balance at the slip) and the ringing speed
    // at (C - G) / sqrt(k_s m); over many periods (2 pi sqrt(m / k_s) = 0.026) u_t averages G / k_s.
    const double theta = radians(20.0);
    const double load = std::sin(theta), cap = k_mu * std::cos(theta);
    REQUIRE(2.0 * load > cap);
    Pair<3> pair = sphere_on_incline(20.0, false, 0.0);
    const double x0 = pair.sim.particles().pos_x[pair.mobile()];
    const Trace tr = record(pair, 0.1, 1.1);
    double max_moved = 0.0, max_speed = 0.0;
    for (double x : tr.x) max_moved = std::max(max_moved, std::fabs(x - x0));
    for (double v : tr.v_x) max_speed = std::max(max_speed, std::fabs(v));
    const double u_exact = load / k_s;
    const double moved_exact = cap / k_s + (load * cap - 0.5 * cap * cap) / (k_s * (cap - load));
    const double speed_exact = (cap - load) / std::sqrt(k_s);
    MESSAGE("stuck, undamped: mean u_t,x = " << tr.mean_u_x << " (theory " << u_exact << "), max |x - x0| = "
                                             << max_moved << " (theory " << moved_exact << "), ringing speed "
                                             << max_speed << " (theory " << speed_exact << "), mean a = "
                                             << slope(tr.t, tr.v_x));
    CHECK(relative_error(tr.mean_u_x, u_exact) < 0.01);
    CHECK(relative_error(max_moved, moved_exact) < 0.01);
    CHECK(relative_error(max_speed, speed_exact) < 0.01);
  }
  SUBCASE("sliding at theta = 35 degrees") {
    const double theta = radians(35.0);
    REQUIRE(std::tan(theta) > k_mu);
    Pair<3> pair = sphere_on_incline(35.0, false, 0.0);
    const Trace tr = record(pair, 0.1, 1.1);
    const double a = slope(tr.t, tr.v_x);
    const double a_exact = std::sin(theta) - k_mu * std::cos(theta);
    MESSAGE("sliding, rotation locked: a = " << a << " (theory " << a_exact << ")");
    CHECK(relative_error(a, a_exact) < 0.01);
    CHECK(tr.omega_y.back() == 0.0);
  }
}

TEST_CASE("a stuck contact turned rigidly through 90 degrees carries u_t with it (Eq. 4)") {
  // Two touching spheres turning together about y at Omega, as one rigid body: v12 = Omega y x r12
  // and omega_i = omega_j = Omega y, so the contact point does not slip (v_t = 0, Eq. 3) and Eq. 4
  // reduces to its second term, whose exact solution turns u_t with the pair: u = a t(theta) + b y
  // with t = (cos theta, 0, -sin theta) the tangent in the plane of the turn. A u_t kept fixed in
  // space would end along the new normal; projected onto each new tangent plane without that
  // term's turn it ends along the new normal too. The law is driven directly (positions at the end
  // of each step, velocities at its middle, as velocity Verlet's force call sees them).
  // Two discretisation errors shrink the in-plane part, both vanishing with dt: the projection
  // onto each new tangent plane (which removes the O(d theta^3) normal remainder) acts on the
  // whole turn, a factor cos(d theta) per step, a relative loss theta d theta / 2; and the
  // mid-step v12 against the end-of-step r12 makes a slip -Omega |r12| (1 - cos(d theta / 2)) t
  // per step, an absolute loss theta |r12| d theta^2 / 8. Their sum, with 10 % to spare, bounds
  // the loss; no loss at all (an exact rotation) would pass too.
  const double omega = 10.0, dt = 1e-5, d_theta = omega * dt, overlap = 1e-3, dist = 1.0 - overlap;
  const double a = 2e-5, b = -1e-5;  // below the cap: mu k_n / k_s delta = 1.75e-3 (linear)
  auto turn = [&](const auto& law, const char* name) {
    const double f = law.k_shape == ForceShape::hertz ? std::sqrt(overlap) : 1.0;
    Vec3 u{a, b, 0.0};  // a t(0) + b y
    const int steps = static_cast<int>(std::lround(0.5 * std::numbers::pi / d_theta));
    double worst_y = 0.0, worst_force = 0.0;
    ContactResult r;
    for (int k = 0; k < steps; ++k) {
      const double end = (k + 1) * d_theta, mid = (k + 0.5) * d_theta;
      ContactKinematics c{};
      c.r12 = {dist * std::sin(end), 0.0, dist * std::cos(end)};
      c.dist_sq = dist * dist;
      c.radius_i = c.radius_j = 0.5;
      c.inv_mass_i = c.inv_mass_j = 1.0;
      c.v12 = {omega * dist * std::cos(mid), 0.0, -omega * dist * std::sin(mid)};
      c.omega_i = c.omega_j = {0.0, omega, 0.0};
      law.template evaluate<true>(c, u, dt, r);
      worst_y = std::max(worst_y, std::fabs(u.y - b) / std::fabs(b));
      const Vec3 n{std::sin(end), 0.0, std::cos(end)};
      const Vec3 force_t = r.force_i - dot(r.force_i, n) * n;
      worst_force = std::max(worst_force, norm(force_t + (law.k_s * f) * u) / (law.k_s * f * norm(u)));
    }
    const double theta = steps * d_theta;
    const Vec3 t{std::cos(theta), 0.0, -std::sin(theta)}, n{std::sin(theta), 0.0, std::cos(theta)};
    const double along = dot(u, t), loss = 1.0 - along / a;
    const double expected_loss = 0.5 * theta * d_theta + theta * dist * d_theta * d_theta / (8.0 * a);
    MESSAGE(std::string(name) << ": after " << steps << " steps (" << theta * 180.0 / std::numbers::pi << " degrees) u . t = "
                 << along << " (a = " << a << ", relative loss " << loss << ", estimate "
                 << expected_loss << "), u . n_0 = " << u.x << " of " << a << ", largest |u_y - b| / |b| "
                 << worst_y << ", largest |F_t + k_s f u| / |k_s f u| " << worst_force);
    CHECK(loss >= 0.0);
    CHECK(loss < 1.1 * expected_loss);
    CHECK(std::fabs(dot(u, n)) < 1e-12 * a);
    CHECK(worst_y < 1e-12);
    CHECK(worst_force < 1e-12);
  };
  const ContactModel m = linear_model(contact_preset("3d-linear").damping_n, 0.0);
  turn(PaperLaw<ForceShape::linear, true, false>{m.k_n, m.k_t, m.damping_n, 0.0, m.mu}, "linear");
  turn(PaperLaw<ForceShape::hertz, true, false>{m.k_n, m.k_t, m.damping_n, 0.0, m.mu}, "hertz");
}

TEST_CASE("sliding off the top of a frozen sphere: F_t = mu |F_n| against the slip as the normal turns") {
  const dem::test::ScopedThreadCount one_thread(1);
  // Vertical gravity; the sphere starts 30 degrees from the top (tan 30 > mu, so it slides from
  // the start, rotation locked) and slides until the contact opens, the normal turning by tens of
  // degrees. At every step the contact force (the sphere's force less its weight) is split along
  // the current normal: the tangential part must be mu times the normal part and point against
  // the slip of the contact point, which is measured from the sphere's motion, not from u_t.
  const ContactModel model = linear_model(contact_preset("3d-linear").damping_n, 0.0);
  const double start = radians(30.0), overlap = std::cos(start) / model.k_n, reach = 1.0 - overlap;
  ParticleColumns<3> p;
  p.freeze(p.add(ParticleId{0}, 10.0, 10.0, 10.0, 1.0, 1.0));
  const ParticleIndex s =
      p.add(ParticleId{1}, 10.0 + reach * std::sin(start), 10.0, 10.0 + reach * std::cos(start), 1.0, 1.0);
  p.inv_inertia[s] = 0.0;
  SimulationSettings settings;
  settings.contact = model;
  settings.body_force = BodyForce::chute(0.0);
  Pair<3> pair{Simulation<3>(std::move(p), PeriodicBox(20.0, 20.0), settings)};
  const Vec3 n0 = pair.normal();
  // It starts at rest, so the tangential spring first loads (stuck) for a few tens of steps.
  double worst_cap = 0.0, worst_direction = -1.0, turned = 0.0;
  std::size_t steps = 0, stuck_first = 0;
  bool sliding = false;
  while (pair.overlap() > 0.0 && steps < 200000) {
    pair.sim.run(1);
    if (pair.overlap() <= 0.0) break;
    const auto& q = pair.sim.particles();
    const ParticleIndex i = pair.mobile();
    const Vec3 force = Vec3{q.force_x[i], q.force_y[i], q.force_z[i] + 1.0};  // less the weight -m g z
    const Vec3 n = pair.normal();
    const Vec3 force_n = dot(force, n) * n, force_t = force - force_n;
    const Vec3 slip = pair.slip();
    const double off_cap = std::fabs(norm(force_t) - k_mu * norm(force_n)) / (k_mu * norm(force_n));
    sliding = sliding || off_cap < 1e-9;
    ++steps;
    if (!sliding) {
      ++stuck_first;
      continue;
    }
    worst_cap = std::max(worst_cap, off_cap);
    worst_direction = std::max(worst_direction, dot(force_t, slip) / (norm(force_t) * norm(slip)));
    turned = std::acos(std::min(1.0, dot(n0, n)));
  }
  MESSAGE("slide-off: contact lasted " << steps << " steps (the first " << stuck_first << " stuck), normal turned "
                                       << turned * 180.0 / std::numbers::pi
                                       << " degrees; while sliding, largest | |F_t| / (mu |F_n|) - 1 | " << worst_cap
                                       << ", largest cos(F_t, slip) " << worst_direction);
  CHECK(turned > radians(10.0));
  CHECK(stuck_first < 200);
  CHECK(worst_cap < 1e-9);
  CHECK(worst_direction < -0.999999);
}

namespace {

struct ImpactOutcome {
  Vec3 v_before, v_after, spin_after;
  double restitution = 0.0;  // -(v . n) after / (v . n) before, n the normal at exit and at entry
};

// A spinless unit particle moving (v_t, 0, -v_n) hits a frozen one directly below it: the contact
// opens with the normal along z, `phase` of a step after the 10th step.
template <int Dim>
ImpactOutcome oblique_impact(double v_t, double v_n, double phase) {
  const ContactModel model = linear_model(0.0, 0.0);
  const double dt = 1e-4, lead = (10.0 + phase) * dt;
  ParticleColumns<Dim> p;
  p.freeze(p.add(ParticleId{0}, 10.0, 10.0, 10.0, 1.0, 1.0));
  const ParticleIndex s = p.add(ParticleId{1}, 10.0 - v_t * lead, 10.0, 11.0 + v_n * lead, 1.0, 1.0);
  p.vel_x[s] = v_t;
  p.vel_z[s] = -v_n;
  SimulationSettings settings;
  settings.contact = model;
  settings.body_force = BodyForce::none();
  settings.dt = dt;
  Pair<Dim> pair{Simulation<Dim>(std::move(p), PeriodicBox(20.0, 20.0), settings)};
  ImpactOutcome out{pair.velocity(), {}, {}};
  bool touched = false;
  Vec3 n_in{}, n_out{};
  for (int step = 0; step < 100000; ++step) {
    pair.sim.run(1);
    if (pair.overlap() > 0.0) {
      if (!touched) n_in = pair.normal();
      n_out = pair.normal();
      touched = true;
    }
    if (touched && pair.overlap() <= 0.0) break;
  }
  REQUIRE(touched);
  REQUIRE(pair.overlap() <= 0.0);
  out.v_after = pair.velocity();
  out.spin_after = pair.spin();
  out.restitution = -dot(out.v_after, n_out) / dot(out.v_before, n_in);
  return out;
}

}  // namespace

TEST_CASE("oblique impact on a frozen sphere, sticking regime: tangential velocity falls to 3/7") {
  const dem::test::ScopedThreadCount one_thread(1);
  // With k_s / k_n = 2/7 a sphere's tangential contact oscillator (mass m / (1 + m R^2 / I) = 2m/7)
  // has the normal one's period, and F_t / F_n = (2/7) v_t / v_n throughout, below mu when
  // v_t / v_n < 3.5 mu. The contact point's tangential velocity is then reversed, which leaves the
  // centre with 3/7 of its tangential velocity and a spin of (10/7) v_t / R. Slow impacts keep the
  // turn of the normal during the contact (v_t t_c / d, t_c = pi sqrt(m / k_n) = 7e-3) small.
  const double v_n = 0.01, v_t = 0.5 * v_n;
  for (double phase : {0.0, 0.5}) {
    const ImpactOutcome o = oblique_impact<3>(v_t, v_n, phase);
    const double ratio = o.v_after.x / o.v_before.x;
    const double spin_ratio = o.spin_after.y * k_radius / v_t;
    MESSAGE("phase " << phase << ": v_t after / before = " << ratio << " (theory 3/7 = " << 3.0 / 7.0
                     << "), omega_y R / v_t = " << spin_ratio << " (theory 10/7), e_n = " << o.restitution);
    CHECK(relative_error(ratio, 3.0 / 7.0) < 0.01);
    CHECK(relative_error(spin_ratio, 10.0 / 7.0) < 0.01);
    CHECK(std::fabs(o.restitution - 1.0) < 1e-3);
  }
}

TEST_CASE_TEMPLATE("oblique impact on a frozen particle, sliding regime: the Coulomb impulse", T,
                   std::integral_constant<int, 2>, std::integral_constant<int, 3>) {
  const dem::test::ScopedThreadCount one_thread(1);
  // v_t / v_n = 5: F_t would exceed mu F_n from the first step and the slip never reverses (it
  // falls by 2 mu v_n (1 + m R^2 / I) < 5 v_n), so the friction impulse is mu times the normal one:
  // delta v_t = -mu (1 + e_n) v_n with e_n = 1, and the spin is delta v_t R m / I over R^2:
  // 5 |delta v_t| / (2R) for a sphere, 2 |delta v_t| / R for a disk.
  // Sliding across the round partner, the particle needs the centripetal m v_t^2 / d less normal
  // force, which shrinks the friction impulse by a relative v_t^2 t_c / (2 d v_n) = 12.5 v_n t_c:
  // 0.1% at v_n = 0.01 (at v_n = 0.05 it is 0.45%, and measured so).
  constexpr int dim = T::value;
  const double v_n = 0.01, v_t = 5.0 * v_n;
  const double dv_exact = -k_mu * 2.0 * v_n;
  const double spin_exact = -(dim == 3 ? 2.5 : 2.0) * dv_exact / k_radius;
  for (double phase : {0.0, 0.5}) {
    const ImpactOutcome o = oblique_impact<dim>(v_t, v_n, phase);
    const double dv = o.v_after.x - o.v_before.x;
    MESSAGE("dim " << dim << " phase " << phase << ": delta v_t = " << dv << " (theory " << dv_exact
                   << "), omega_y = " << o.spin_after.y << " (theory " << spin_exact << "), e_n = "
                   << o.restitution);
    CHECK(relative_error(dv, dv_exact) < 0.01);
    CHECK(relative_error(o.spin_after.y, spin_exact) < 0.01);
    CHECK(std::fabs(o.restitution - 1.0) < 1e-3);
  }
}
