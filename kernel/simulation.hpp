// A DEM simulation: particles in a periodic box, their pair table and contact history, and the
// time step, as a short list of named stages (kernel/simulation.cpp, docs/architecture.md):
//   1. drift: the integrator's first sweep of a run (velocity Verlet's half-kick and drift, or
//      Gear's prediction), measuring each particle's displacement since the last build
//   2. rebuild the pair table if some particle moved more than skin/2 (in the lab or the flow's
//      frame: kernel/neighbor_list.hpp), reordering along the cell order when due
//   3. contact and body forces (kernel/force_stage.hpp), with
//   4. the integrator's sweep fused into it, block by block as forces become final: the second
//      half-kick and the next drift (Verlet) or correction and prediction (Gear)
//   5. every guard.check_every steps, the guards (kernel/guards.hpp)
// The run-time contact model, integrator and accumulation become types once per run() call; no
// virtual call or switch is made per step or per contact. Simulation<2> and Simulation<3> are
// compiled once, in kernel/simulation.cpp.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "integrators/integrator.hpp"
#include "kernel/deferred_shares.hpp"
#include "kernel/force_accumulation.hpp"
#include "kernel/guards.hpp"
#include "kernel/models/contact_model.hpp"
#include "kernel/neighbor_list.hpp"
#include "kernel/primitives/body_force.hpp"
#include "kernel/primitives/displacement.hpp"

namespace dem {

struct SimulationSettings {
  ContactModel contact;
  BodyForce body_force;
  double dt = 1e-4;
  NeighborSettings neighbors;
  ForceAccumulation accumulation = ForceAccumulation::scatter;
  Integrator integrator = Integrator::velocity_verlet;
  GuardSettings guard;
  bool allow_unstable_dt = false;  // skip the stability check (for stability studies only)
};

template <int Dim>
class Simulation {
 public:
  Simulation(ParticleColumns<Dim> particles, PeriodicBox box, SimulationSettings settings);

  // A checkpointed run taken up again: the columns hold the forces and torques of the saved step
  // (they are not recomputed: the velocities are those after the step, not those the force saw),
  // `history` the touching contacts, and the build repeats the one that preceded the save.
  // `gear`: a Gear run's derivative columns, slot for slot with the particles (empty for velocity
  // Verlet; a Gear run resumed without them restarts Gear from the stored forces, rates zero).
  struct Resumed {
    std::vector<CarriedHistory> history;
    std::uint64_t step = 0;
    std::size_t builds = 0;
    GearColumns gear;
  };
  Simulation(ParticleColumns<Dim> particles, PeriodicBox box, SimulationSettings settings, const Resumed& resumed);

  // Rebuilds and reorders now, so that a checkpoint written next is exactly what a resume starts
  // from; the run that goes on and the resumed one then take the same steps bit for bit.
  void sync_point();
  // What a checkpoint stores, right after sync_point().
  Resumed resume_point() const;

  // Forces and torques of the current state from the stored history, without advancing it: what
  // the first step of a run needs (and what a reference comparison needs mid-run). Under Gear the
  // stored history runs half a step ahead (integrators/gear.hpp); the force is that of u_t itself.
  void refresh_forces();
  // Rebuilds the pair table now (reordering if due), keeping contact history.
  void rebuild_neighbors();
  void run(std::uint64_t steps);

  // The guards of settings().guard, now (run() calls this every guard.check_every steps); throws
  // SimulationFault.
  void check_guards();
  // Largest delta / (R_i + R_j) over the listed pairs at the current positions.
  LargestOverlap largest_overlap() const { return dem::largest_overlap(particles_, contacts_, box_); }

  // Gear's derivative columns (empty under velocity Verlet), slot for slot with particles().
  const GearColumns& gear_columns() const;

  ParticleColumns<Dim>& particles() { return particles_; }
  const ParticleColumns<Dim>& particles() const { return particles_; }
  ContactTable& contacts() { return contacts_; }
  const ContactTable& contacts() const { return contacts_; }
  const PeriodicBox& box() const { return box_; }
  const SimulationSettings& settings() const { return settings_; }
  const NeighborList<Dim>& neighbors() const { return neighbors_; }
  std::uint64_t steps_done() const { return step_; }
  double time() const { return static_cast<double>(step_) * settings_.dt; }

  // Bytes held (vector capacities) by each part of the state, and their sum.
  struct MemoryUse {
    std::size_t particles, contacts, neighbors, deferred_shares, integrator;
    std::size_t total() const { return particles + contacts + neighbors + deferred_shares + integrator; }
  };
  MemoryUse memory() const;
  std::size_t bytes() const { return memory().total(); }

 private:
  template <ForceAccumulation Mode, class IntegratorPolicy, class Law>
  void advance(IntegratorPolicy& integrator, const Law& law, std::uint64_t steps);
  // Calls f(integrator, law, mode) with the run-time choices as types.
  template <class F>
  void with_step_types(F&& f);

  void rebuild_if_due(double moved_sq);
  // A rebuild with the given history that carries the integrator's columns through a reorder.
  void rebuild_carrying(const std::vector<CarriedHistory>& carried, bool force_reorder);
  bool carries_integrator_columns() const;
  // The build's positions, and the frame of the displacement made by the next drift.
  DisplacementReference reference(double dt) const;
  void validate() const;

  ParticleColumns<Dim> particles_;
  PeriodicBox box_;
  SimulationSettings settings_;
  NeighborList<Dim> neighbors_;
  ContactTable contacts_;
  DeferredShares deferred_shares_;
  IntegratorState integrator_;
  std::uint64_t step_ = 0;
  std::uint64_t last_good_check_ = 0;     // steps done at the last passed check
  std::uint64_t drifts_since_build_ = 0;  // drifts (position updates) since the last neighbour build
};

extern template class Simulation<2>;
extern template class Simulation<3>;

}  // namespace dem
