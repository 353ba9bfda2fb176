// Checks of the pair table shared by the kernel and flow-frame suites: contacts missing from it
// (against all pairs), and a simulation taken up again from a sync point.
#pragma once

#include <doctest/doctest.h>

#include <cstddef>
#include <set>
#include <utility>

#include "kernel/simulation.hpp"
#include "kernel/state_hash.hpp"

namespace dem::test {

// Touching pairs (minimum image, all pairs but frozen-frozen ones) that are not in the pair table.
template <int Dim>
std::size_t missing_contacts(const Simulation<Dim>& sim) {
  const auto& p = sim.particles();
  std::set<std::pair<ParticleIndex, ParticleIndex>> listed;
  for (std::size_t c = 0; c < sim.contacts().size(); ++c) listed.insert({sim.contacts().pair_i[c], sim.contacts().pair_j[c]});
  std::size_t missing = 0;
  for (std::size_t i = 0; i < p.size(); ++i)
    for (std::size_t j = i + 1; j < p.size(); ++j) {
      if (p.frozen[i] && p.frozen[j]) continue;
      const Vec3 r = sim.box().template separation<Dim>(p.pos_x[i], p.pos_y[i], p.pos_z[i], p.pos_x[j], p.pos_y[j],
                                                        p.pos_z[j]);
      const double reach = p.radius[i] + p.radius[j];
      if (dot(r, r) < reach * reach && !listed.count({static_cast<ParticleIndex>(i), static_cast<ParticleIndex>(j)}))
        ++missing;
    }
  return missing;
}

// Syncs `original` and builds a second simulation from its resume point (what a checkpoint
// stores), checking that the two start equal: steps, touching contacts, state hash.
template <int Dim>
Simulation<Dim> resumed_at_sync_point(Simulation<Dim>& original) {
  original.sync_point();
  Simulation<Dim> resumed(original.particles(), original.box(), original.settings(), original.resume_point());
  CHECK(resumed.steps_done() == original.steps_done());
  CHECK(resumed.contacts().touching_count() == original.contacts().touching_count());
  CHECK(state_hash(resumed.particles(), resumed.contacts()) == state_hash(original.particles(), original.contacts()));
  return resumed;
}

}  // namespace dem::test
