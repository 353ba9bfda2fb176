// Two-particle collisions run through the real Simulation (neighbour list, force loop, integrator),
// for the analytic contact-law tests.
#pragma once

#include <cmath>

#include "kernel/simulation.hpp"

namespace dem::test {

struct CollisionOutcome {
  double restitution_normal = 0.0;  // -(v_n after) / (v_n before), after the contact has ended
  double contact_time = 0.0;        // between the interpolated zero crossings of the overlap
  double max_overlap = 0.0;
  ParticleColumns<3> final_state;   // 2D results are copied into 3D columns' x, z, omega_y
};

// Two unit particles (d = m = 1) approach head-on along x with relative speed `speed`; the gap
// closes at (10 + phase) steps, so phase in [0, 1) picks where in a step the contact begins.
template <int Dim>
CollisionOutcome collide_head_on(const ContactModel& model, double speed, double dt, double phase) {
  ParticleColumns<Dim> p;
  const double gap = speed * (10.0 + phase) * dt;
  p.add(ParticleId{0}, 5.0, 5.0, 5.0, 1.0, 1.0);
  p.add(ParticleId{1}, 6.0 + gap, 5.0, 5.0, 1.0, 1.0);
  p.vel_x[0] = 0.5 * speed;
  p.vel_x[1] = -0.5 * speed;
  SimulationSettings s;
  s.contact = model;
  s.dt = dt;
  Simulation<Dim> sim(std::move(p), PeriodicBox(20.0, 20.0), s);
  CollisionOutcome out;
  auto overlap = [&] {
    const auto& q = sim.particles();
    const ParticleIndex a = sim.neighbors().slot_of_id()[0], b = sim.neighbors().slot_of_id()[1];
    return 1.0 - std::fabs(q.pos_x[b] - q.pos_x[a]);
  };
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
  const auto& q = sim.particles();
  const ParticleIndex a = sim.neighbors().slot_of_id()[0], b = sim.neighbors().slot_of_id()[1];
  out.restitution_normal = (q.vel_x[b] - q.vel_x[a]) / speed;
  out.contact_time = t_out - t_in;
  return out;
}

// Phase-averaged head-on collision: a dense flow meets contacts at every phase of a step.
template <int Dim>
CollisionOutcome collide_head_on_phase_averaged(const ContactModel& model, double speed, double dt, int phases) {
  CollisionOutcome mean;
  for (int k = 0; k < phases; ++k) {
    const CollisionOutcome o = collide_head_on<Dim>(model, speed, dt, (k + 0.5) / phases);
    mean.restitution_normal += o.restitution_normal / phases;
    mean.contact_time += o.contact_time / phases;
    mean.max_overlap = std::max(mean.max_overlap, o.max_overlap);
  }
  return mean;
}

}  // namespace dem::test
