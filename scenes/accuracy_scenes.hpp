// Scenes and references for integrator accuracy, shared by tests/unit/test_integrators.cpp,
// tests/unit/test_stability.cpp and bench/work_precision.cpp. Units: d = m = g = 1.
//   - contact_reference: the 1-D damped contact m_eff x'' = -k f(x) (x + tau x'), f = 1 or
//     sqrt(x / d), integrated by classical RK4 at a small step: e_n and contact time (the linear
//     case also has a closed form, linear_contact_exact). It is written from the same reading of
//     Eq. 5 as the law; the independent Hertz values (tools/references/hertz_contact.py, scipy)
//     are pinned in tests/unit/test_hertz_law.cpp, which also checks this RK4 against them;
//   - head_on: two spheres (disks) through the real Simulation, any integrator, with an optional
//     common drift (a collision that crosses the periodic boundary);
//   - oblique: the same with a tangential relative velocity: tangential restitution and spin.
#pragma once

#include <cmath>
#include <numbers>

#include "kernel/simulation.hpp"

namespace dem::scenes {

struct ContactOutcome {
  double restitution = 0.0;   // -(v_n after) / (v_n before)
  double contact_time = 0.0;  // between the interpolated zero crossings of the overlap
};

// m_eff x'' = -k (x + tau x'): e = exp(-gamma pi / omega), t_c = pi / omega.
inline ContactOutcome linear_contact_exact(double k_n, double tau_n, double m_eff) {
  const double gamma = 0.5 * k_n * tau_n / m_eff;
  const double omega = std::sqrt(k_n / m_eff - gamma * gamma);
  return {std::exp(-gamma * std::numbers::pi / omega), std::numbers::pi / omega};
}

// RK4 at step h from x = 0, x' = speed until x < 0 again; both crossings interpolated linearly
// within a step (an O(h^2) error; h = 1e-8 makes it 1e-12 of t_c).
inline ContactOutcome contact_reference(ForceShape shape, double k_n, double tau_n, double m_eff, double speed,
                                        double h) {
  auto accel = [&](double x, double v) {
    if (x <= 0.0) return 0.0;
    const double f = shape == ForceShape::hertz ? std::sqrt(x) : 1.0;
    return -k_n * f * (x + tau_n * v) / m_eff;
  };
  double x = 0.0, v = speed, t = 0.0;
  for (long step = 0; step < 4000000000L; ++step) {
    const double k1x = v, k1v = accel(x, v);
    const double k2x = v + 0.5 * h * k1v, k2v = accel(x + 0.5 * h * k1x, v + 0.5 * h * k1v);
    const double k3x = v + 0.5 * h * k2v, k3v = accel(x + 0.5 * h * k2x, v + 0.5 * h * k2v);
    const double k4x = v + h * k3v, k4v = accel(x + h * k3x, v + h * k3v);
    const double x_new = x + h / 6.0 * (k1x + 2 * k2x + 2 * k3x + k4x);
    const double v_new = v + h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v);
    if (step > 0 && x_new <= 0.0) {
      const double w = x / (x - x_new);
      return {-(v + w * (v_new - v)) / speed, t + w * h};
    }
    x = x_new;
    v = v_new;
    t += h;
  }
  return {};
}

struct CollisionRun {
  double restitution = 0.0;   // normal: -(v_n after) / (v_n before)
  double contact_time = 0.0;
  double max_overlap = 0.0;   // in units of d
  double tangential = 0.0;    // -(contact-point slip after) / (before), oblique only
  double spin = 0.0;          // omega_y of particle 0 after, times R, over the tangential speed
  std::uint64_t steps = 0;
  int wraps = 0;              // periodic crossings in x of both particles, in total
};

// Two unit particles (d = m = 1) approach along x with relative speed `speed` and relative
// tangential speed `tangential` along z, both drifting with `drift` along x. The gap closes at
// (10 + phase) steps, with the line of centres along x at that moment (the z offset is chosen so),
// so the impact normal is x for every dt and phase. After the overlap ends, `settle` more steps
// let Gear's derivatives decay (its jerk carries the last force for two steps); then the
// velocities are read (they are constant after the contact): e_n and the tangential restitution
// are taken along the impact normal x and the tangent z.
template <int Dim>
CollisionRun collide(SimulationSettings s, double speed, double phase, double tangential = 0.0, double x0 = 5.0,
                     double drift = 0.0, double box = 20.0, int settle = 10) {
  ParticleColumns<Dim> p;
  const double dt = s.dt;
  const double approach = (10.0 + phase) * dt;
  p.add(ParticleId{0}, x0, 5.0, 5.0, 1.0, 1.0);
  p.add(ParticleId{1}, x0 + 1.0 + speed * approach, 5.0, 5.0 + tangential * approach, 1.0, 1.0);
  for (std::size_t i = 0; i < 2; ++i) p.pos_x[i] = std::fmod(p.pos_x[i] + box, box);
  p.vel_x[0] = 0.5 * speed + drift;
  p.vel_x[1] = -0.5 * speed + drift;
  p.vel_z[0] = 0.5 * tangential;
  p.vel_z[1] = -0.5 * tangential;
  Simulation<Dim> sim(std::move(p), PeriodicBox(box, box), s);
  auto slot = [&](std::uint32_t id) { return sim.neighbors().slot_of_id()[id]; };
  auto overlap = [&] {
    const auto& q = sim.particles();
    const ParticleIndex a = slot(0), b = slot(1);
    const Vec3 r = sim.box().template separation<Dim>(q.pos_x[a], q.pos_y[a], q.pos_z[a], q.pos_x[b], q.pos_y[b],
                                                      q.pos_z[b]);
    return 1.0 - norm(r);
  };
  CollisionRun out;
  double previous = overlap(), t_in = -1.0, t_out = -1.0;
  for (int step = 0; step < 100000000 && t_out < 0.0; ++step) {
    sim.run(1);
    const double now = overlap();
    out.max_overlap = std::max(out.max_overlap, now);
    const double t = sim.time();
    if (previous <= 0.0 && now > 0.0 && t_in < 0.0) t_in = t - dt * now / (now - previous);
    if (previous > 0.0 && now <= 0.0 && t_in >= 0.0) t_out = t - dt * now / (now - previous);
    previous = now;
  }
  sim.run(static_cast<std::uint64_t>(settle));
  const auto& q = sim.particles();
  const ParticleIndex a = slot(0), b = slot(1);
  out.restitution = (q.vel_x[b] - q.vel_x[a]) / speed;
  if (tangential != 0.0) {
    // Slip of b's contact point on a's along z (paper Eq. 3 with 1 = b, 2 = a, r12 = x):
    // v_z - ((w_a + w_b) x x)_z / 2 = v_z + (w_a + w_b)_y / 2; before the impact, -tangential.
    const double slip = q.vel_z[b] - q.vel_z[a] + 0.5 * (q.omega_y[a] + q.omega_y[b]);
    out.tangential = slip / tangential;
    out.spin = 0.5 * q.omega_y[a] / tangential;
  }
  out.contact_time = t_out - t_in;
  out.steps = sim.steps_done();
  out.wraps = std::abs(q.image_x[a]) + std::abs(q.image_x[b]);
  return out;
}

// The collision averaged over `phases` evenly spaced impact phases (a dense flow meets contacts
// at every phase of a step).
template <int Dim>
CollisionRun collide_phase_averaged(const SimulationSettings& s, double speed, int phases, double tangential = 0.0) {
  CollisionRun mean;
  for (int k = 0; k < phases; ++k) {
    const CollisionRun o = collide<Dim>(s, speed, (k + 0.5) / phases, tangential);
    mean.restitution += o.restitution / phases;
    mean.contact_time += o.contact_time / phases;
    mean.tangential += o.tangential / phases;
    mean.spin += o.spin / phases;
    mean.max_overlap = std::max(mean.max_overlap, o.max_overlap);
    mean.steps += o.steps;
  }
  return mean;
}

inline SimulationSettings settings_for(const ContactModel& model, double dt, Integrator integrator) {
  SimulationSettings s;
  s.contact = model;
  s.dt = dt;
  s.integrator = integrator;
  return s;
}

}  // namespace dem::scenes
