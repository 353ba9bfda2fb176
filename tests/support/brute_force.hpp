// O(N^2) reference for the fast kernel: every pair by minimum image, history looked up by ids,
// forces summed serially per particle id. Shares only the contact law and the pair's kinematics
// (kernel/contact_probe.hpp, not the vectorised path the kernel runs) with the kernel; the law is
// proven against analytic results elsewhere.
#pragma once

#include <algorithm>
#include <map>
#include <utility>
#include <vector>

#include "kernel/primitives/body_force.hpp"
#include "kernel/contact_table.hpp"
#include "kernel/force_stage.hpp"
#include "kernel/contact_probe.hpp"
#include "kernel/simulation.hpp"

namespace dem::test {

struct ReferenceForces {
  std::map<std::uint32_t, Vec3> force, torque;  // by particle id
};

// History keyed by (id of first, id of second) as stored, oriented to the first.
using HistoryById = std::map<std::pair<std::uint32_t, std::uint32_t>, Vec3>;

template <int Dim>
HistoryById history_by_id(const ParticleColumns<Dim>& p, const ContactTable& t) {
  HistoryById h;
  for (std::size_t c = 0; c < t.size(); ++c)
    if (t.touching(c)) h[{p.id[t.pair_i[c]].value, p.id[t.pair_j[c]].value}] = t.shear(c);
  return h;
}

// Forces of the current state with the given history, without advancing it (the setup force call).
template <int Dim, class Law>
ReferenceForces brute_force_forces(const ParticleColumns<Dim>& p, const PeriodicBox& box, const Law& law,
                                   const BodyForce& body, const HistoryById& history) {
  ReferenceForces out;
  const std::size_t n = p.size();
  for (std::size_t i = 0; i < n; ++i) {
    const double m = p.frozen[i] ? 0.0 : p.mass[i];
    out.force[p.id[i].value] = {m * body.g_x, m * body.g_y, m * body.g_z};
    out.torque[p.id[i].value] = {};
  }
  for (std::size_t i = 0; i < n; ++i) {
    for (std::size_t j = 0; j < n; ++j) {
      if (i == j || (p.frozen[i] && p.frozen[j])) continue;
      // Orient each pair as its lower id first, the way the history was recorded or its reverse.
      const std::uint32_t a = p.id[i].value, b = p.id[j].value;
      if (a > b) continue;
      ContactKinematics k = pair_kinematics(p, box, i, j);
      if (k.dist_sq >= (k.radius_i + k.radius_j) * (k.radius_i + k.radius_j)) continue;
      Vec3 shear{};
      if (auto it = history.find({a, b}); it != history.end()) shear = it->second;
      else if (auto rev = history.find({b, a}); rev != history.end()) shear = -rev->second;
      ContactResult r;
      law.template evaluate<false>(k, shear, 0.0, r);
      out.force[a] += r.force_i;
      out.force[b] -= r.force_i;
      out.torque[a] += r.torque_i;
      out.torque[b] += r.torque_j;
    }
  }
  return out;
}

// Listed pairs that overlap now, counted from positions alone (R_i + R_j), not from the kernel's
// touching flags.
template <int Dim>
std::size_t overlapping_pairs(const Simulation<Dim>& sim) {
  const auto& p = sim.particles();
  const ContactTable& t = sim.contacts();
  std::size_t count = 0;
  for (std::size_t c = 0; c < t.size(); ++c) {
    const ParticleIndex i = t.pair_i[c], j = t.pair_j[c];
    const Vec3 r = sim.box().template separation<Dim>(p.pos_x[i], p.pos_y[i], p.pos_z[i], p.pos_x[j], p.pos_y[j], p.pos_z[j]);
    const double reach = p.radius[i] + p.radius[j];
    count += dot(r, r) < reach * reach;
  }
  return count;
}

// Refreshes the kernel's forces of the current state and returns the largest force or torque
// difference from the reference, relative to the largest reference force or torque.
template <int Dim>
double kernel_vs_reference_difference(Simulation<Dim>& sim) {
  sim.refresh_forces();
  const auto& p = sim.particles();
  double worst = 0.0, scale = 0.0;
  visit_contact_law(sim.settings().contact, [&](const auto& law) {
    const ReferenceForces ref =
        brute_force_forces<Dim>(p, sim.box(), law, sim.settings().body_force, history_by_id(p, sim.contacts()));
    for (std::size_t i = 0; i < p.size(); ++i) {
      const Vec3 f = ref.force.at(p.id[i].value), t = ref.torque.at(p.id[i].value);
      scale = std::max({scale, norm(f), norm(t)});
      worst = std::max(worst, norm(Vec3{p.force_x[i], p.force_y[i], p.force_z[i]} - f));
      worst = std::max(worst, norm(Vec3{p.torque_x[i], p.torque_y[i], p.torque_z[i]} - t));
    }
  });
  return worst / scale;
}

}  // namespace dem::test
