// Momentum conservation of an isolated frictional cluster: no body force, no frozen particles, a
// box wide enough that no contact crosses the periodic boundary. Every contact force acts with
// its negative on the partner (Newton's third law, Eqs. 5 and 6), so total linear momentum is
// conserved; the paper's torques -(R_i / d) r12 x F_t and -(R_j / d) r12 x F_t add up to
// -r12 x F_t, which cancels the orbital torque r12 x F_t of the pair, so total angular momentum
// (orbital plus spin) is conserved too. Velocity Verlet keeps both exactly, up to round-off,
// whatever the time step: each half kick adds dt/2 times a force (torque) sum that vanishes.
// Units: d = m = 1.
#include <doctest/doctest.h>

#include "tests/support/brute_force.hpp"

#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "kernel/simulation.hpp"

using namespace dem;

namespace {

// Big enough that the clusters (radius < 10 d by the end of a run) never reach a periodic image.
constexpr double k_box = 60.0;
const Vec3 k_centre{30.0, 30.0, 0.0};

// Two isolated clusters of 80 unit spheres with random spins (|w| ~ 1) whose contacts exercise
// different things; both are fixed by their seed.
enum class Cluster {
  // The 80 sites of an FCC lattice (neighbour distance 0.998 d, so touching neighbours overlap
  // by 2e-3 d) nearest the centre, squeezed inwards: ~300 lasting contacts that load and slide
  // together, before the ball flies apart (by t = 0.4).
  squeezed_ball,
  // Spheres dropped at random into a ball of radius 4 (packing fraction 0.16) and sent inwards
  // at -r / 2: a stream of binary collisions until t = 1.5, with strong spin exchange.
  collapsing_gas,
};

ParticleColumns<3> make_cluster(Cluster kind) {
  std::mt19937_64 rng(777);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  std::vector<Vec3> sites, velocities;
  if (kind == Cluster::squeezed_ball) {
    const double a = 0.998 * std::sqrt(2.0);
    constexpr double basis[4][3] = {{0.0, 0.0, 0.0}, {0.5, 0.5, 0.0}, {0.5, 0.0, 0.5}, {0.0, 0.5, 0.5}};
    for (int k = -3; k <= 3; ++k)
      for (int j = -3; j <= 3; ++j)
        for (int i = -3; i <= 3; ++i)
          for (const auto& b : basis) sites.push_back(a * Vec3{i + b[0] - 0.25, j + b[1] - 0.25, k + b[2] - 0.25});
    std::stable_sort(sites.begin(), sites.end(), [](const Vec3& l, const Vec3& r) { return dot(l, l) < dot(r, r); });
    sites.resize(80);
    for (const Vec3& r : sites)
      velocities.push_back((-0.3 / std::max(norm(r), 0.5)) * r + 0.3 * Vec3{unit(rng), unit(rng), unit(rng)});
  } else {
    constexpr double ball = 4.0;
    while (sites.size() < 80) {
      const Vec3 r = ball * Vec3{unit(rng), unit(rng), unit(rng)};
      if (dot(r, r) > ball * ball) continue;
      bool free = true;
      for (const Vec3& q : sites) free = free && dot(r - q, r - q) >= 1.0;
      if (!free) continue;
      sites.push_back(r);
      velocities.push_back(-0.5 * r + 0.05 * Vec3{unit(rng), unit(rng), unit(rng)});
    }
  }
  ParticleColumns<3> p;
  for (std::uint32_t id = 0; id < sites.size(); ++id) {
    const Vec3 x = k_centre + sites[id];
    const ParticleIndex s = p.add(ParticleId{id}, x.x, x.y, x.z, 1.0, 1.0);
    p.vel_x[s] = velocities[id].x;
    p.vel_y[s] = velocities[id].y;
    p.vel_z[s] = velocities[id].z;
    p.omega_x[s] = unit(rng);
    p.omega_y[s] = unit(rng);
    p.omega_z[s] = unit(rng);
  }
  return p;
}

struct Momenta {
  Vec3 linear, angular, spin;
  double linear_scale = 0.0, angular_scale = 0.0;
};

// Angular momentum about the fixed point k_centre (conserved about any fixed point once linear
// momentum is), with unwrapped positions. The scales are sums of magnitudes, sum |m v| and
// sum |(x - c) x m v| + |I w|: what round-off in the individual terms can reach, independent of
// how much of the total happens to cancel. About the box origin instead, every orbital term
// would carry a lever of ~40 d that has nothing to do with the cluster and inflate the scale.
Momenta momenta(const ParticleColumns<3>& p, const PeriodicBox& box) {
  Momenta m;
  for (std::size_t i = 0; i < p.size(); ++i) {
    const Vec3 x{p.pos_x[i] + p.image_x[i] * box.length_x, p.pos_y[i] + p.image_y[i] * box.length_y, p.pos_z[i]};
    const Vec3 mv = p.mass[i] * Vec3{p.vel_x[i], p.vel_y[i], p.vel_z[i]};
    const Vec3 iw = (1.0 / p.inv_inertia[i]) * Vec3{p.omega_x[i], p.omega_y[i], p.omega_z[i]};
    const Vec3 orbital = cross(x - k_centre, mv);
    m.linear += mv;
    m.angular += orbital + iw;
    m.spin += iw;
    m.linear_scale += norm(mv);
    m.angular_scale += norm(orbital) + norm(iw);
  }
  return m;
}

struct Drift {
  // Maxima over samples, relative to the initial scales.
  double linear = 0.0;          // |P - P(0)|
  double angular = 0.0;         // |L - L(0)|
  double torque_balance = 0.0;  // |L - L(0) - integral of the net torque|
  double spin_exchange = 0.0;   // |spin - spin(0)|: friction torques at work
  std::size_t max_touching = 0, contact_steps = 0, lost_history = 0;
  std::uint64_t steps = 0;
};

// Net torque about k_centre of every force and torque the last force stage produced.
Vec3 net_torque(const ParticleColumns<3>& p, const PeriodicBox& box) {
  Vec3 tau;
  for (std::size_t i = 0; i < p.size(); ++i) {
    const Vec3 x{p.pos_x[i] + p.image_x[i] * box.length_x, p.pos_y[i] + p.image_y[i] * box.length_y, p.pos_z[i]};
    tau += cross(x - k_centre, Vec3{p.force_x[i], p.force_y[i], p.force_z[i]});
    tau += Vec3{p.torque_x[i], p.torque_y[i], p.torque_z[i]};
  }
  return tau;
}

Drift run_cluster(const ContactModel& model, Cluster kind) {
  SimulationSettings settings;
  settings.contact = model;
  settings.body_force = BodyForce::none();
  settings.dt = 1e-4;
  Simulation<3> sim(make_cluster(kind), PeriodicBox(k_box, k_box), settings);
  const Momenta start = momenta(sim.particles(), sim.box());
  // Velocity Verlet changes L by dt/2 (tau_k + tau_k+1) per step, tau_k the net torque of the
  // forces at step k: the trapezoid sum below is what L must have gained.
  Vec3 torque_integral, tau = net_torque(sim.particles(), sim.box());
  Drift d;
  for (int sample = 0; sample < 200; ++sample) {
    for (int s = 0; s < 100; ++s) {
      sim.run(1);
      const Vec3 tau_next = net_torque(sim.particles(), sim.box());
      torque_integral += (0.5 * settings.dt) * (tau + tau_next);
      tau = tau_next;
      const std::size_t touching = test::overlapping_pairs(sim);
      d.contact_steps += touching;
      d.max_touching = std::max(d.max_touching, touching);
    }
    const Momenta now = momenta(sim.particles(), sim.box());
    d.linear = std::max(d.linear, norm(now.linear - start.linear) / start.linear_scale);
    d.angular = std::max(d.angular, norm(now.angular - start.angular) / start.angular_scale);
    d.torque_balance =
        std::max(d.torque_balance, norm(now.angular - start.angular - torque_integral) / start.angular_scale);
    d.spin_exchange = std::max(d.spin_exchange, norm(now.spin - start.spin) / start.angular_scale);
  }
  d.lost_history = sim.neighbors().lost_history();
  d.steps = sim.steps_done();
  return d;
}

std::string name(Cluster kind) { return kind == Cluster::squeezed_ball ? "squeezed ball" : "collapsing gas"; }

ContactModel lammps_hertz() {
  ContactModel m;
  m.parametrization = Parametrization::lammps;
  m.shape = ForceShape::hertz;
  m.k_n = 4e5;  // the paper's 2e5 for d = 1: LAMMPS's Hertz factor is sqrt(delta R_i R_j / (R_i + R_j))
  m.k_t = 2.0 / 7.0 * m.k_n;
  m.damping_n = 100.0;
  m.damping_t = 50.0;
  m.mu = 0.5;
  return m;
}

}  // namespace

TEST_CASE("isolated frictional cluster conserves linear and angular momentum over 2e4 steps (paper law)") {
  ContactModel damped_t = contact_preset("3d-hertz");
  damped_t.damping_t = damped_t.damping_n;  // exercise the tangential dashpot too
  for (const ContactModel& model : {contact_preset("3d-hertz"), damped_t})
    for (Cluster kind : {Cluster::squeezed_ball, Cluster::collapsing_gas}) {
      const Drift d = run_cluster(model, kind);
      MESSAGE(name(kind) << ", " << model.describe() << ": max |dP| / sum |m v| = " << d.linear
                         << ", max |dL| / sum(|r x m v| + |I w|) = " << d.angular << ", spin exchanged "
                         << d.spin_exchange << ", " << d.contact_steps << " contact-steps, up to " << d.max_touching
                         << " at once");
      // The run must really load contacts and move spin between particles.
      CHECK(d.steps == 20000);
      CHECK(d.contact_steps > 50000);
      CHECK(d.spin_exchange > 1e-2);
      CHECK(d.lost_history == 0);
      CHECK(d.linear < 1e-10);
      CHECK(d.angular < 1e-10);
    }
}

TEST_CASE("isolated frictional cluster, LAMMPS law: momentum conserved, angular momentum leaks by LAMMPS's lever") {
  // LAMMPS's gran/*/history torques are -R_i n x F_t and -R_j n x F_t: levers to the particle
  // surfaces, which overlap by delta, not to one contact point. Each contact then applies a net
  // torque -delta n x F_t, so L is not conserved, by design of the law being reproduced. What
  // must hold is that L changes by exactly the time integral of the net torque the forces
  // produce (no torque is lost or invented by the force loop or the integrator).
  const ContactModel model = lammps_hertz();
  for (Cluster kind : {Cluster::squeezed_ball, Cluster::collapsing_gas}) {
    const Drift d = run_cluster(model, kind);
    MESSAGE(name(kind) << ", " << model.describe() << ": max |dP| / sum |m v| = " << d.linear
                       << ", max |dL| / sum(|r x m v| + |I w|) = " << d.angular
                       << ", max |dL - integral of net torque| / scale = " << d.torque_balance << ", "
                       << d.contact_steps << " contact-steps");
    CHECK(d.contact_steps > 50000);
    CHECK(d.lost_history == 0);
    CHECK(d.linear < 1e-10);
    CHECK(d.torque_balance < 1e-10);
    CHECK(d.angular > 1e-6);  // the leak is real: a change to the LAMMPS lever shows up here
  }
}

TEST_CASE("net torque of one frictional contact: zero for the paper law, -delta n x F_t for LAMMPS's") {
  std::mt19937_64 rng(4242);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  const ContactModel paper_model = contact_preset("3d-hertz");
  const ContactModel lammps_model = lammps_hertz();
  for (int trial = 0; trial < 20; ++trial) {
    // Unequal radii, an overlap of up to 2% of the contact diameter, random motion and history.
    ContactKinematics k;
    k.radius_i = 0.5 + 0.3 * std::fabs(unit(rng));
    k.radius_j = 0.5 + 0.3 * std::fabs(unit(rng));
    const Vec3 dir{unit(rng), unit(rng), unit(rng)};
    const double dist = (k.radius_i + k.radius_j) * (1.0 - 0.02 * std::fabs(unit(rng)));
    k.r12 = (dist / norm(dir)) * dir;
    k.dist_sq = dot(k.r12, k.r12);
    k.inv_mass_i = 1.0;
    k.inv_mass_j = 0.5;
    k.v12 = Vec3{unit(rng), unit(rng), unit(rng)};
    k.omega_i = Vec3{unit(rng), unit(rng), unit(rng)};
    k.omega_j = Vec3{unit(rng), unit(rng), unit(rng)};
    const Vec3 n = (1.0 / dist) * k.r12;
    Vec3 history = 1e-4 * Vec3{unit(rng), unit(rng), unit(rng)};
    history -= dot(history, n) * n;
    const double delta = k.radius_i + k.radius_j - dist;
    visit_contact_law(paper_model, [&](const auto& law) {
      Vec3 u = history;
      ContactResult res;
      law.template evaluate<true>(k, u, 1e-4, res);
      const Vec3 f_t = res.force_i - dot(res.force_i, n) * n;
      const Vec3 net = cross(k.r12, res.force_i) + res.torque_i + res.torque_j;
      CHECK(norm(f_t) > 0.0);
      CHECK(norm(net) < 1e-13 * dist * norm(res.force_i));
    });
    visit_contact_law(lammps_model, [&](const auto& law) {
      Vec3 u = history;
      ContactResult res;
      law.template evaluate<true>(k, u, 1e-4, res);
      const Vec3 f_t = res.force_i - dot(res.force_i, n) * n;
      const Vec3 net = cross(k.r12, res.force_i) + res.torque_i + res.torque_j;
      const Vec3 expected = -delta * cross(n, f_t);
      CHECK(norm(f_t) > 0.0);
      CHECK(norm(net - expected) < 1e-13 * dist * norm(res.force_i));
    });
  }
}
