#include "kernel/simulation.hpp"

#include <algorithm>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <utility>

#include "kernel/force_stage.hpp"
#include "kernel/primitives/exact_text.hpp"

namespace dem {
namespace {

// One thread's running maximum on a cache line of its own: each thread updates it after every
// block it integrates, and two threads writing one line would pass it back and forth.
struct alignas(64) ThreadMax {
  double value = 0.0;
};

template <ForceAccumulation Mode>
using ModeTag = std::integral_constant<ForceAccumulation, Mode>;

}  // namespace

template <int Dim>
Simulation<Dim>::Simulation(ParticleColumns<Dim> particles, PeriodicBox box, SimulationSettings settings)
    : particles_(std::move(particles)), box_(box), settings_(settings), neighbors_(settings.neighbors),
      integrator_(make_integrator(settings.integrator)) {
  validate();
  rebuild_neighbors();
  refresh_forces();
  std::visit([&](auto& integrator) { integrator.start(particles_); }, integrator_);
}

template <int Dim>
Simulation<Dim>::Simulation(ParticleColumns<Dim> particles, PeriodicBox box, SimulationSettings settings,
                            const Resumed& resumed)
    : particles_(std::move(particles)), box_(box), settings_(settings), neighbors_(settings.neighbors),
      integrator_(make_integrator(settings.integrator)) {
  validate();
  if (Gear3* gear = std::get_if<Gear3>(&integrator_); gear && !resumed.gear.empty()) {
    if (resumed.gear.size() != particles_.size())
      throw std::invalid_argument("checkpoint: " + std::to_string(resumed.gear.size()) + " Gear rows for " +
                                  std::to_string(particles_.size()) + " particles");
    gear->restore(resumed.gear);
  }
  rebuild_carrying(resumed.history, true);
  if (neighbors_.lost_history() != 0)
    throw std::invalid_argument("checkpoint: " + std::to_string(neighbors_.lost_history()) +
                                " stored contacts are not touching pairs of the stored positions");
  neighbors_.restore_builds(resumed.builds);
  std::visit([&](auto& integrator) { integrator.start(particles_); }, integrator_);
  step_ = resumed.step;
  last_good_check_ = step_;
}

template <int Dim>
void Simulation<Dim>::sync_point() {
  rebuild_carrying(carry_history(contacts_, particles_), true);
}

template <int Dim>
typename Simulation<Dim>::Resumed Simulation<Dim>::resume_point() const {
  return {carry_history(contacts_, particles_), step_, neighbors_.builds(), gear_columns()};
}

template <int Dim>
const GearColumns& Simulation<Dim>::gear_columns() const {
  static const GearColumns k_none;
  const Gear3* gear = std::get_if<Gear3>(&integrator_);
  return gear ? gear->columns() : k_none;
}

template <int Dim>
template <class F>
void Simulation<Dim>::with_step_types(F&& f) {
  std::visit(
      [&](auto& integrator) {
        visit_contact_law(settings_.contact, [&](const auto& law) {
          if (settings_.accumulation == ForceAccumulation::gather)
            f(integrator, law, ModeTag<ForceAccumulation::gather>{});
          else
            f(integrator, law, ModeTag<ForceAccumulation::scatter>{});
        });
      },
      integrator_);
}

template <int Dim>
void Simulation<Dim>::refresh_forces() {
  with_step_types([&](auto& integrator, const auto& plain, auto mode) {
    const auto& law = integrator.force_law(plain);
    using Law = std::decay_t<decltype(law)>;
    compute_contact_forces<Dim, Law, false, decltype(mode)::value>(particles_, box_, contacts_, law, settings_.dt,
                                                                   settings_.body_force, deferred_shares_);
  });
}

template <int Dim>
void Simulation<Dim>::run(std::uint64_t steps) {
  with_step_types([&](auto& integrator, const auto& plain, auto mode) {
    const auto& law = integrator.force_law(plain);
    advance<decltype(mode)::value>(integrator, law, steps);
  });
}

// Stages 1-5 of the header, for `steps` steps. Per step, the force stage's parallel region runs
// the pair loop, then on each thread the reduction of its slots and their integration sweep;
// between steps only the rebuild decision (and, when due, the rebuild) runs outside it.
template <int Dim>
template <ForceAccumulation Mode, class IntegratorPolicy, class Law>
void Simulation<Dim>::advance(IntegratorPolicy& integrator, const Law& law, std::uint64_t steps) {
  if (steps == 0) return;
  const double dt = settings_.dt;
  const BodyForce& body = settings_.body_force;
  double moved_sq = integrator.begin_run(particles_, dt, reference(dt));
  ++drifts_since_build_;
  std::vector<ThreadMax> thread_moved_sq(static_cast<std::size_t>(max_threads()));
  for (std::uint64_t s = 0; s < steps; ++s) {
    rebuild_if_due(moved_sq);
    for (ThreadMax& m : thread_moved_sq) m.value = 0.0;
    const bool last = s + 1 == steps;
    const DisplacementReference ref = reference(dt);
    compute_contact_forces<Dim, Law, true, Mode>(
        particles_, box_, contacts_, law, dt, body, deferred_shares_, s == 0, [&](int t, IndexRange own) {
          if (last) {
            integrator.end_run(particles_, own, dt, ref, body);
          } else {
            double& moved = thread_moved_sq[t].value;
            moved = std::max(moved, integrator.between_steps(particles_, own, dt, ref, body));
          }
        });
    moved_sq = 0.0;
    for (const ThreadMax& m : thread_moved_sq) moved_sq = std::max(moved_sq, m.value);
    if (!last) ++drifts_since_build_;
    ++step_;
    if (settings_.guard.on() && step_ % settings_.guard.check_every == 0) check_guards();
  }
}

template <int Dim>
void Simulation<Dim>::rebuild_if_due(double moved_sq) {
  if (!neighbors_.due(moved_sq, static_cast<double>(drifts_since_build_) * settings_.dt)) return;
  if (settings_.guard.check_finite) check_finite(particles_, step_ + 1, last_good_check_, true);  // a NaN position must not reach the cell grid
  rebuild_neighbors();
}

template <int Dim>
void Simulation<Dim>::check_guards() {
  const GuardSettings& guard = settings_.guard;
  if (guard.check_finite) check_finite(particles_, step_, last_good_check_, false);
  if (guard.overlap_limit > 0.0) check_overlap(particles_, contacts_, box_, guard.overlap_limit, step_, last_good_check_);
  last_good_check_ = step_;
}

template <int Dim>
bool Simulation<Dim>::carries_integrator_columns() const {
  return std::visit([](const auto& integrator) { return integrator.carries_columns(); }, integrator_);
}

template <int Dim>
void Simulation<Dim>::rebuild_neighbors() {
  drifts_since_build_ = 0;
  if (!carries_integrator_columns()) {
    neighbors_.rebuild(particles_, box_, contacts_);
    if (settings_.accumulation == ForceAccumulation::gather) build_gather_index(contacts_, particles_.size());
  } else {
    rebuild_carrying(carry_history(contacts_, particles_), false);
  }
}

template <int Dim>
void Simulation<Dim>::rebuild_carrying(const std::vector<CarriedHistory>& carried, bool force_reorder) {
  drifts_since_build_ = 0;
  if (!carries_integrator_columns()) {
    neighbors_.rebuild_with(particles_, box_, contacts_, carried, force_reorder);
  } else {
    const std::size_t reorders = neighbors_.reorders();
    const std::vector<ParticleId> id_before = particles_.id;  // 4 B per particle, per build
    neighbors_.rebuild_with(particles_, box_, contacts_, carried, force_reorder);
    if (neighbors_.reorders() != reorders) {
      std::vector<ParticleIndex> new_slot(id_before.size());
      for (std::size_t o = 0; o < id_before.size(); ++o) new_slot[o] = neighbors_.slot_of_id()[id_before[o].value];
      std::visit([&](auto& integrator) { integrator.follow_reorder(new_slot); }, integrator_);
    }
  }
  if (settings_.accumulation == ForceAccumulation::gather) build_gather_index(contacts_, particles_.size());
}

template <int Dim>
DisplacementReference Simulation<Dim>::reference(double dt) const {
  return {neighbors_.ref_x(), neighbors_.ref_y(), neighbors_.ref_z(),
          neighbors_.displacement_frame(static_cast<double>(drifts_since_build_ + 1) * dt)};
}

template <int Dim>
typename Simulation<Dim>::MemoryUse Simulation<Dim>::memory() const {
  const std::size_t integrator = std::visit([](const auto& i) { return i.bytes(); }, integrator_);
  return {particles_.bytes(), contacts_.bytes(), neighbors_.bytes(), deferred_shares_.bytes(), integrator};
}

template <int Dim>
void Simulation<Dim>::validate() const {
  settings_.contact.validate();
  if (!(settings_.dt > 0.0)) throw std::invalid_argument("time step dt must be > 0, got " + exact_text(settings_.dt));
  if (particles_.size() == 0) throw std::invalid_argument("simulation has no particles");
  double min_mass = 0.0, min_radius = 0.0;
  for (std::size_t i = 0; i < particles_.size(); ++i) {
    if (min_radius == 0.0 || particles_.radius[i] < min_radius) min_radius = particles_.radius[i];
    if (!particles_.frozen[i] && (min_mass == 0.0 || particles_.mass[i] < min_mass)) min_mass = particles_.mass[i];
  }
  if (!(settings_.guard.overlap_limit >= 0.0 && settings_.guard.overlap_limit < 1.0))
    throw std::invalid_argument("guard overlap_limit must be in [0, 1), got " + exact_text(settings_.guard.overlap_limit));
  if (min_mass == 0.0 || settings_.allow_unstable_dt) return;
  const double verlet_limit = velocity_verlet_dt_limit(settings_.contact, Dim, min_mass, min_radius);
  std::visit(
      [&](const auto& integrator) {
        using Policy = std::decay_t<decltype(integrator)>;
        const double limit = Policy::dt_limit(verlet_limit);
        if (settings_.dt >= limit)
          throw std::invalid_argument("time step dt = " + exact_text(settings_.dt) + " is at or above the " +
                                      Policy::k_name + " stability limit " + exact_text(limit) +
                                      " of the stiffest contact (" + Policy::k_stability + ")");
      },
      integrator_);
}

template class Simulation<2>;
template class Simulation<3>;

}  // namespace dem
