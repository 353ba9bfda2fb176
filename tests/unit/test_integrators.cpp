// The Gear predictor-corrector (integrators/gear.hpp) against analytic and high-accuracy
// references, against velocity Verlet, and against an O(N^2) evaluation of the forces at the
// predicted state; its bookkeeping (split runs, resume, reorders, frozen particles). Units:
// d = m = g = 1.
//
// Convergence is measured at dt = t_c / n (t_c the contact time), so that a contact spans a whole
// number of steps: the O(dt) jumps of a single collision's e_n with the impact phase (the dashpot
// force jumps at both contact edges) then sit at the ends of the phase interval, and a midpoint
// average over a few phases is free of them. At other dt, far more phases are needed to average
// them out (256 in test_head_on_collision.cpp).
#include <doctest/doctest.h>

#include <cmath>
#include <map>
#include <string>
#include <vector>

#include "kernel/simulation.hpp"
#include "kernel/state_hash.hpp"
#include "scenes/accuracy_scenes.hpp"
#include "scenes/packings.hpp"
#include "tests/support/brute_force.hpp"
#include "tests/support/thread_count.hpp"

using namespace dem;
using namespace dem::test;
using namespace dem::scenes;

namespace {

constexpr Integrator k_vv = Integrator::velocity_verlet;
constexpr Integrator k_gear = Integrator::gear3;

ContactModel undamped(ContactModel m) {
  m.damping_n = 0.0;
  return m;
}

// A dense packing under chute gravity with a frozen bottom layer (as in the kernel tests).
SimulationSettings packing_settings(const ContactModel& model, double dt, Integrator integrator,
                                    int reorder_every = 1) {
  SimulationSettings s = settings_for(model, dt, integrator);
  s.body_force = BodyForce::chute(24.0);
  s.neighbors.skin = 0.1;
  s.neighbors.reorder_every = reorder_every;
  return s;
}
template <int Dim>
Simulation<Dim> dense_packing(const SimulationSettings& s, bool polydisperse = false) {
  const int ny = Dim == 3 ? 6 : 1;
  return Simulation<Dim>(jittered_lattice<Dim>(8, ny, 8, 0.97, 0.05, true, 7, polydisperse),
                         PeriodicBox(8 * 0.97, 6 * 0.97), s);
}

// Positions by id, unwrapped (pos + image * L).
template <int Dim>
std::map<std::uint32_t, Vec3> unwrapped_by_id(const Simulation<Dim>& sim) {
  const auto& p = sim.particles();
  std::map<std::uint32_t, Vec3> out;
  for (std::size_t i = 0; i < p.size(); ++i)
    out[p.id[i].value] = {p.pos_x[i] + p.image_x[i] * sim.box().length_x,
                          Dim == 3 ? p.pos_y[i] + p.image_y[i] * sim.box().length_y : 0.0, p.pos_z[i]};
  return out;
}
double largest_distance(const std::map<std::uint32_t, Vec3>& a, const std::map<std::uint32_t, Vec3>& b) {
  double worst = 0.0;
  for (const auto& [id, r] : a) worst = std::max(worst, norm(r - b.at(id)));
  return worst;
}

}  // namespace

TEST_CASE("Gear, damped linear head-on collision: e_n converges faster than first order, t_c at third order") {
  const SingleThreaded one_thread;  // two particles
  const ContactModel model = contact_preset("2d-linear");
  const ContactOutcome exact = linear_contact_exact(model.k_n, model.damping_n, 0.5);
  double previous_e = 0.0, previous_t = 0.0;
  for (int n : {50, 100, 200}) {  // dt = 9.9e-5, 5.0e-5, 2.5e-5
    const double dt = exact.contact_time / n;
    const CollisionRun o = collide_phase_averaged<2>(settings_for(model, dt, k_gear), 1.0, 16);
    const double err_e = std::fabs(o.restitution - exact.restitution);
    const double err_t = std::fabs(o.contact_time - exact.contact_time);
    MESSAGE("dt " << dt << ": |e_n error| = " << err_e << ", |t_c error| = " << err_t);
    if (n == 50) CHECK(err_e < 1e-5);  // velocity Verlet: 5.1e-5 at dt = 1e-4 (first order)
    if (previous_e > 0.0) {
      CHECK(previous_e / err_e > 5.0);  // first order would be 2
      CHECK(previous_t / err_t > 7.0);  // 8 for third order
    }
    previous_e = err_e;
    previous_t = err_t;
  }
}

TEST_CASE("Gear, undamped linear head-on collision: e_n (numerical dissipation) and t_c errors fall fast") {
  const SingleThreaded one_thread;  // two particles
  const ContactModel model = undamped(contact_preset("2d-linear"));
  const ContactOutcome exact = linear_contact_exact(model.k_n, 0.0, 0.5);
  double previous_e = 0.0, previous_t = 0.0;
  for (int n : {25, 50, 100}) {
    const double dt = exact.contact_time / n;
    const CollisionRun o = collide_phase_averaged<3>(settings_for(model, dt, k_gear), 1.0, 8);
    const double err_e = std::fabs(o.restitution - 1.0);
    const double err_t = std::fabs(o.contact_time - exact.contact_time);
    MESSAGE("dt " << dt << ": |e_n - 1| = " << err_e << ", |t_c error| = " << err_t);
    CHECK(o.restitution < 1.0);  // Gear dissipates; it never gains energy on a contact
    if (previous_e > 0.0) {
      CHECK(previous_e / err_e > 12.0);  // 16 for fourth order
      CHECK(previous_t / err_t > 5.0);   // 5.4 and 6.8 measured, tending to 8
    }
    previous_e = err_e;
    previous_t = err_t;
  }
}

TEST_CASE("Gear, Hertz head-on collision against an RK4 reference: e_n and t_c at v = 0.1, 1, 10") {
  const SingleThreaded one_thread;  // two particles
  const ContactModel model = contact_preset("3d-hertz");
  for (double speed : {0.1, 1.0, 10.0}) {
    const ContactOutcome ref = contact_reference(ForceShape::hertz, model.k_n, model.damping_n, 0.5, speed, 1e-8);
    double previous_e = 0.0, previous_t = 0.0;
    for (int n : {50, 100, 200}) {
      const double dt = ref.contact_time / n;
      const CollisionRun o = collide_phase_averaged<3>(settings_for(model, dt, k_gear), speed, 8);
      const double err_e = std::fabs(o.restitution - ref.restitution);
      const double err_t = std::fabs(o.contact_time - ref.contact_time) / ref.contact_time;
      MESSAGE("v " << speed << " dt " << dt << ": e_n " << o.restitution << " (ref " << ref.restitution
                   << "), |e_n error| = " << err_e << ", relative t_c error " << err_t);
      CHECK(err_e < 1e-5);
      if (previous_e > 0.0) {
        CHECK(previous_e / err_e > 2.5);  // 2.9 to 4.7 measured (first order would be 2)
        CHECK(previous_t / err_t > 5.0);
      }
      previous_e = err_e;
      previous_t = err_t;
    }
  }
}

TEST_CASE("Gear, undamped frictionless collision: energy during the contact") {
  const SingleThreaded one_thread;  // two particles
  // Kinetic plus spring energy is conserved by the exact motion. The largest error while in
  // contact (worst of 8 impact phases) falls as dt^2 for both integrators on the linear spring
  // (whose kink at delta = 0 limits both), smaller for Gear; on Hertz as dt^2.5 for Gear against
  // dt^2 for Verlet.
  for (ForceShape shape : {ForceShape::linear, ForceShape::hertz}) {
    ContactModel model = undamped(contact_preset("3d-linear"));
    model.shape = shape;
    model.mu = 0.0;
    double previous = 0.0;
    for (double dt : {1e-4, 5e-5, 2.5e-5}) {
      double drift[2] = {0.0, 0.0};
      for (Integrator integrator : {k_gear, k_vv}) {
        double& worst = drift[integrator == k_gear ? 0 : 1];
        for (int phase = 0; phase < 8; ++phase) {
          ParticleColumns<3> p;
          p.add(ParticleId{0}, 5.0, 5.0, 5.0, 1.0, 1.0);
          p.add(ParticleId{1}, 6.0 + (10.0 + (phase + 0.5) / 8) * dt, 5.0, 5.0, 1.0, 1.0);
          p.vel_x[0] = 0.5;
          p.vel_x[1] = -0.5;
          Simulation<3> sim(std::move(p), PeriodicBox(20.0, 20.0), settings_for(model, dt, integrator));
          visit_contact_law(model, [&](const auto& law) {
            for (int step = 0; step < static_cast<int>(0.025 / dt); ++step) {  // Hertz: t_c = 0.0185
              sim.run(1);
              const auto& q = sim.particles();
              const double delta = 1.0 - std::fabs(q.pos_x[1] - q.pos_x[0]);
              if (delta <= 0.0) continue;
              const double e = 0.5 * (q.vel_x[0] * q.vel_x[0] + q.vel_x[1] * q.vel_x[1]) +
                               law.normal_energy(delta, 0.5, 0.5);
              worst = std::max(worst, std::fabs(e / 0.25 - 1.0));
            }
          });
        }
      }
      MESSAGE((shape == ForceShape::linear ? std::string("linear") : std::string("hertz"))
              << " dt " << dt << ": largest |E/E0 - 1| in contact, Gear " << drift[0] << ", Verlet " << drift[1]);
      CHECK(drift[0] < drift[1]);
      if (previous > 0.0) CHECK(previous / drift[0] > (shape == ForceShape::linear ? 3.8 : 5.0));
      previous = drift[0];
    }
  }
}

TEST_CASE("Gear and velocity Verlet converge to the same trajectory of a dense packing") {
  // 0.02 time units of a frictional Hertz packing under gravity, started with overlaps up to
  // 0.13 d and unit random velocities (many contacts open and close, each an O(dt) edge error).
  // The two integrators must approach each other as dt falls; a wrong coefficient or a force
  // seen at the wrong time level would leave them apart.
  const ContactModel model = contact_preset("3d-hertz");
  auto run = [&](Integrator integrator, double dt) {
    Simulation<3> sim = dense_packing<3>(packing_settings(model, dt, integrator));
    sim.run(static_cast<std::uint64_t>(std::llround(0.02 / dt)));
    return unwrapped_by_id(sim);
  };
  const auto reference = run(k_gear, 1.25e-5 / 2);
  double previous = 0.0;
  for (double dt : {1e-4, 5e-5, 2.5e-5}) {
    const auto gear = run(k_gear, dt), verlet = run(k_vv, dt);
    const double apart = largest_distance(gear, verlet);
    MESSAGE("dt " << dt << ": largest position difference at t = 0.02, Gear to Verlet " << apart
                  << "; to Gear at dt = 6.25e-6: Gear " << largest_distance(gear, reference) << ", Verlet "
                  << largest_distance(verlet, reference));
    if (previous > 0.0) CHECK(previous / apart > 1.8);
    previous = apart;
  }
  CHECK(previous < 2e-4);
}

TEST_CASE_TEMPLATE("Gear forces are the brute-force forces of the predicted positions and velocities", T,
                   std::integral_constant<int, 2>, std::integral_constant<int, 3>) {
  // After a Gear step the acceleration column holds F/m exactly (c2 = 1), F the force the step
  // evaluated. Here the predictor is written out again and every pair evaluated by minimum
  // image with the history looked up by id and advanced half a step (the step's first half of
  // the trapezoid, integrators/gear.hpp); both must agree, and the forces of the uncorrected
  // state must not.
  constexpr int dim = T::value;
  for (const ContactModel& model : {contact_preset("3d-hertz"), contact_preset("2d-linear")}) {
    for (bool poly : {false, true}) {
      const double dt = 1e-4;
      Simulation<dim> sim = dense_packing<dim>(packing_settings(model, dt, k_gear), poly);
      sim.run(77);
      const ParticleColumns<dim> before = sim.particles();
      const GearColumns gear = sim.gear_columns();
      const HistoryById history = history_by_id(before, sim.contacts());
      // The prediction, by slot of `before`.
      ParticleColumns<dim> predicted = before;
      for (std::size_t i = 0; i < before.size(); ++i) {
        const double h = dt, h2 = dt * dt / 2, h3 = dt * dt * dt / 6;
        predicted.pos_x[i] += h * before.vel_x[i] + h2 * gear.acc_x[i] + h3 * gear.jerk_x[i];
        predicted.pos_y[i] += h * before.vel_y[i] + h2 * gear.acc_y[i] + h3 * gear.jerk_y[i];
        predicted.pos_z[i] += h * before.vel_z[i] + h2 * gear.acc_z[i] + h3 * gear.jerk_z[i];
        predicted.vel_x[i] += h * gear.acc_x[i] + h2 * gear.jerk_x[i];
        predicted.vel_y[i] += h * gear.acc_y[i] + h2 * gear.jerk_y[i];
        predicted.vel_z[i] += h * gear.acc_z[i] + h2 * gear.jerk_z[i];
        predicted.omega_x[i] += h * gear.ang_acc_x[i] + h2 * gear.ang_jerk_x[i];
        predicted.omega_y[i] += h * gear.ang_acc_y[i] + h2 * gear.ang_jerk_y[i];
        predicted.omega_z[i] += h * gear.ang_acc_z[i] + h2 * gear.ang_jerk_z[i];
      }
      auto reference_forces = [&](const ParticleColumns<dim>& state) {
        std::map<std::uint32_t, Vec3> force;
        visit_contact_law(model, [&](const auto& law) {
          for (std::size_t i = 0; i < state.size(); ++i)
            force[state.id[i].value] = state.frozen[i] ? Vec3{} : state.mass[i] * Vec3{sim.settings().body_force.g_x, 0.0,
                                                                                         sim.settings().body_force.g_z};
          for (std::size_t i = 0; i < state.size(); ++i)
            for (std::size_t j = 0; j < state.size(); ++j) {
              const std::uint32_t a = state.id[i].value, b = state.id[j].value;
              if (a >= b || (state.frozen[i] && state.frozen[j])) continue;
              ContactKinematics k;
              k.r12 = sim.box().template separation<dim>(state.pos_x[i], state.pos_y[i], state.pos_z[i],
                                                         state.pos_x[j], state.pos_y[j], state.pos_z[j]);
              k.dist_sq = dot(k.r12, k.r12);
              k.radius_i = state.radius[i];
              k.radius_j = state.radius[j];
              if (k.dist_sq >= (k.radius_i + k.radius_j) * (k.radius_i + k.radius_j)) continue;
              k.inv_mass_i = state.inv_mass[i];
              k.inv_mass_j = state.inv_mass[j];
              k.v12 = load_vec<dim>(state.vel_x, state.vel_y, state.vel_z, i) -
                      load_vec<dim>(state.vel_x, state.vel_y, state.vel_z, j);
              k.omega_i = load_spin<dim>(state.omega_x, state.omega_y, state.omega_z, i);
              k.omega_j = load_spin<dim>(state.omega_x, state.omega_y, state.omega_z, j);
              Vec3 u{};
              if (auto it = history.find({a, b}); it != history.end()) u = it->second;
              else if (auto rev = history.find({b, a}); rev != history.end()) u = -rev->second;
              ContactResult r;
              law.template evaluate<true>(k, u, 0.5 * dt, r);
              force[a] += r.force_i;
              force[b] -= r.force_i;
            }
        });
        return force;
      };
      const auto expected = reference_forces(predicted);
      const auto unpredicted = reference_forces(before);
      sim.run(1);
      const auto& p = sim.particles();
      const GearColumns& after = sim.gear_columns();
      double worst = 0.0, worst_unpredicted = 0.0, scale = 0.0;
      for (std::size_t i = 0; i < p.size(); ++i) {
        if (p.frozen[i]) continue;
        const Vec3 f = p.mass[i] * Vec3{after.acc_x[i], dim == 3 ? after.acc_y[i] : 0.0, after.acc_z[i]};
        scale = std::max(scale, norm(expected.at(p.id[i].value)));
        worst = std::max(worst, norm(f - expected.at(p.id[i].value)));
        worst_unpredicted = std::max(worst_unpredicted, norm(f - unpredicted.at(p.id[i].value)));
      }
      MESSAGE(model.describe() << " poly " << poly << ": largest difference " << worst / scale
                               << " of the largest force; from the unpredicted state " << worst_unpredicted / scale);
      CHECK(worst / scale < 1e-12);
      CHECK(worst_unpredicted / scale > 1e-6);
    }
  }
}

TEST_CASE("Gear: a run split into pieces ends bitwise equal to one run, through rebuilds and reorders") {
  const SimulationSettings s = packing_settings(contact_preset("3d-hertz"), 1e-4, k_gear);
  Simulation<3> whole = dense_packing<3>(s), split = dense_packing<3>(s);
  whole.run(300);
  split.run(1);
  split.run(120);
  split.run(179);
  CHECK(whole.neighbors().reorders() >= 1);
  CHECK(state_hash(whole.particles(), whole.contacts()) == state_hash(split.particles(), split.contacts()));
  CHECK(whole.gear_columns().acc_z == split.gear_columns().acc_z);
  CHECK(whole.gear_columns().ang_jerk_y == split.gear_columns().ang_jerk_y);
}

TEST_CASE("Gear: a simulation rebuilt from a sync point continues bitwise equal to the original") {
  const SimulationSettings s = packing_settings(contact_preset("3d-hertz"), 1e-4, k_gear);
  Simulation<3> original = dense_packing<3>(s);
  original.run(150);
  original.sync_point();
  const Simulation<3>::Resumed point = original.resume_point();
  CHECK(point.gear.size() == original.particles().size());
  const ParticleColumns<3> point_particles = original.particles();
  Simulation<3> resumed(point_particles, original.box(), original.settings(), point);
  original.run(250);
  resumed.run(250);
  CHECK(state_hash(resumed.particles(), resumed.contacts()) == state_hash(original.particles(), original.contacts()));
  CHECK(resumed.gear_columns().jerk_x == original.gear_columns().jerk_x);
  // A resume without the columns restarts Gear from the stored forces with zero rates: close to
  // the original (a start-up error), not equal.
  Simulation<3>::Resumed cold = point;
  cold.gear = {};
  Simulation<3> restarted(point_particles, original.box(), original.settings(), cold);
  restarted.run(250);
  const double apart = largest_distance(unwrapped_by_id(restarted), unwrapped_by_id(original));
  MESSAGE("resumed without Gear's columns: " << apart << " from the original after 250 steps");
  CHECK(apart > 0.0);
  CHECK(apart < 1e-4);
}

TEST_CASE("Gear: the derivative columns follow the particles through reorders") {
  // The same run with a reorder at every build and with none: the slots differ, the physics not.
  // Were the columns left behind, particles would swap accelerations at the first reorder.
  for (CellOrder order : {CellOrder::columns, CellOrder::layers, CellOrder::morton}) {
    SimulationSettings reordered = packing_settings(contact_preset("3d-hertz"), 1e-4, k_gear, 1);
    reordered.neighbors.cell_order = order;
    const SimulationSettings kept = packing_settings(contact_preset("3d-hertz"), 1e-4, k_gear, 0);
    Simulation<3> a = dense_packing<3>(reordered, true), b = dense_packing<3>(kept, true);
    a.run(300);
    b.run(300);
    CHECK(a.neighbors().reorders() >= 1);
    const double apart = largest_distance(unwrapped_by_id(a), unwrapped_by_id(b));
    MESSAGE("reordered vs kept slots after 300 steps: " << apart);
    CHECK(apart < 1e-10);
  }
}

TEST_CASE_TEMPLATE("Gear: frozen particles stay exactly put", T, std::integral_constant<int, 2>,
                   std::integral_constant<int, 3>) {
  constexpr int dim = T::value;
  Simulation<dim> sim = dense_packing<dim>(packing_settings(contact_preset("3d-hertz"), 1e-4, k_gear));
  std::map<std::uint32_t, Vec3> frozen_at;
  const auto start = unwrapped_by_id(sim);
  for (std::size_t i = 0; i < sim.particles().size(); ++i)
    if (sim.particles().frozen[i]) frozen_at[sim.particles().id[i].value] = start.at(sim.particles().id[i].value);
  REQUIRE(frozen_at.size() > 5);
  sim.run(400);
  const auto end = unwrapped_by_id(sim);
  const auto& p = sim.particles();
  for (const auto& [id, r] : frozen_at) {
    const Vec3 now = end.at(id);
    CHECK((now.x == r.x && now.y == r.y && now.z == r.z));
  }
  for (std::size_t i = 0; i < p.size(); ++i)
    if (p.frozen[i]) CHECK((p.vel_x[i] == 0.0 && p.vel_z[i] == 0.0 && p.omega_y[i] == 0.0 && sim.gear_columns().acc_z[i] == 0.0));
}

TEST_CASE("Gear in gather mode gives the same state hash at 1 and 2 threads") {
  auto run_hash = [](int threads) {
    const ScopedThreadCount count(threads);
    SimulationSettings s = packing_settings(contact_preset("3d-hertz"), 1e-4, k_gear);
    s.accumulation = ForceAccumulation::gather;
    Simulation<3> sim = dense_packing<3>(s);
    sim.run(300);
    return state_hash(sim.particles(), sim.contacts());
  };
  const std::uint64_t one = run_hash(1), two = run_hash(2);
  CHECK(one == two);
}
