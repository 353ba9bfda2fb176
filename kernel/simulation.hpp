// The time step, as a short list of named stages:
//   1. first half-kick and drift (velocity Verlet) or prediction (Gear), measuring displacement
//      since the last build
//   2. rebuild the pair table if some particle moved more than skin/2 (in the lab or the flow's
//      frame: kernel/neighbor_list.hpp), reordering along the cell order when due
//   3. contact and body forces
//   4. second half-kick (velocity Verlet) or correction (Gear)
//   5. every guard.check_every steps, the guards (non-finite state, overlap above a limit)
// The run-time contact model and integrator become compile-time code once per run() call; no
// virtual call or switch is made per step or per contact.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <sstream>
#include <vector>
#include <stdexcept>
#include <string>
#include <utility>

#include "integrators/body_force.hpp"
#include "integrators/gear.hpp"
#include "integrators/velocity_verlet.hpp"
#include "kernel/contact_forces.hpp"
#include "kernel/models/contact_model.hpp"
#include "kernel/neighbor_list.hpp"

namespace dem {

// velocity_verlet: kick-drift-kick, symplectic, stable for omega_0 dt < 2; the dashpot sees the
//   mid-step velocity (damping first order in dt).
// gear3: the paper's third-order Gear predictor-corrector (integrators/gear.hpp), stable for
//   omega_0 dt < sqrt(2); forces see the predicted positions and velocities; 96 B more per particle.
enum class Integrator { velocity_verlet, gear3 };

// Cheap checks between steps, every check_every steps (0 = never), at the step's end:
//   check_finite: a NaN or Inf in a position, velocity or spin (a NaN particle would otherwise
//     drop out of every touch test and of the rebuild decision without a trace); also run before
//     every neighbour build, where a non-finite position would index the cell grid out of range;
//   overlap_limit: the largest overlap delta / (R_i + R_j) of any listed pair above this
//     fraction (0 = off; 0.05 is the overlap at which the Hertz stability limit is taken).
// A failed check throws SimulationFault with the particle ids and the step; the state is left as
// found (mid-step), for inspection only. Cost per check: one pass over the spin, velocity and
// position columns (72 B per particle), and for the overlap one over the listed pairs (64 B and
// a square root each). Neither changes a bit of the trajectory.
struct GuardSettings {
  bool check_finite = true;
  double overlap_limit = 0.0;
  std::uint64_t check_every = 100;
};

struct FaultReport {
  enum class Kind { not_finite, overlap };
  Kind kind = Kind::not_finite;
  std::uint64_t step = 0;       // the step (1 = the first) at whose end, or before whose build, it was found
  std::uint64_t last_good = 0;  // steps done at the last check that passed (0: none yet)
  ParticleId first{}, second{}; // the particle (not_finite), or the pair (overlap)
  double value = 0.0;           // the non-finite value, or delta / (R_i + R_j)
};

class SimulationFault : public std::runtime_error {
 public:
  SimulationFault(const FaultReport& report, const std::string& what) : std::runtime_error(what), report_(report) {}
  const FaultReport& report() const { return report_; }

 private:
  FaultReport report_;
};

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
  Simulation(ParticleColumns<Dim> particles, PeriodicBox box, SimulationSettings settings)
      : particles_(std::move(particles)), box_(box), settings_(settings), neighbors_(settings.neighbors) {
    validate();
    rebuild_neighbors();
    refresh_forces();
    if (gear()) gear_.start_from(particles_);
  }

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
  Simulation(ParticleColumns<Dim> particles, PeriodicBox box, SimulationSettings settings, const Resumed& resumed)
      : particles_(std::move(particles)), box_(box), settings_(settings), neighbors_(settings.neighbors) {
    validate();
    if (gear() && !resumed.gear.empty()) {
      if (resumed.gear.size() != particles_.size())
        throw std::invalid_argument("checkpoint: " + std::to_string(resumed.gear.size()) + " Gear rows for " +
                                    std::to_string(particles_.size()) + " particles");
      gear_ = resumed.gear;
    }
    rebuild_carrying(resumed.history, true);
    if (neighbors_.lost_history() != 0)
      throw std::invalid_argument("checkpoint: " + std::to_string(neighbors_.lost_history()) +
                                  " stored contacts are not touching pairs of the stored positions");
    neighbors_.restore_builds(resumed.builds);
    if (gear() && gear_.empty()) gear_.start_from(particles_);
    step_ = resumed.step;
    last_good_check_ = step_;
  }

  // Rebuilds and reorders now, so that a checkpoint written next is exactly what a resume starts
  // from; the run that goes on and the resumed one then take the same steps bit for bit.
  void sync_point() { rebuild_carrying(carry_history(contacts_, particles_), true); }
  // What a checkpoint stores, right after sync_point().
  Resumed resume_point() const {
    return {carry_history(contacts_, particles_), step_, neighbors_.builds(), gear_};
  }

  // Forces and torques of the current state from the stored history, without advancing it: what
  // the first step of a run needs (and what a reference comparison needs mid-run).
  // Under Gear the stored history runs half a step ahead (integrators/gear.hpp); the force is
  // then that of u_t itself.
  void refresh_forces() {
    visit_contact_law(settings_.contact, [&](const auto& plain) {
      auto refresh = [&](const auto& law) {
        using Law = std::decay_t<decltype(law)>;
        if (settings_.accumulation == ForceAccumulation::gather)
          compute_contact_forces<Dim, Law, false, ForceAccumulation::gather>(
              particles_, box_, contacts_, law, settings_.dt, settings_.body_force, deferred_shares_);
        else
          compute_contact_forces<Dim, Law, false>(particles_, box_, contacts_, law, settings_.dt,
                                                  settings_.body_force, deferred_shares_);
      };
      if (gear())
        refresh(GearHistoryLaw<std::decay_t<decltype(plain)>>{plain});
      else
        refresh(plain);
    });
  }

  // Rebuilds the pair table now (reordering if due), keeping contact history.
  void rebuild_neighbors() {
    drifts_since_build_ = 0;
    if (gear_.empty()) {
      neighbors_.rebuild(particles_, box_, contacts_);
      if (settings_.accumulation == ForceAccumulation::gather) build_gather_index(contacts_, particles_.size());
    } else {
      rebuild_carrying(carry_history(contacts_, particles_), false);
    }
  }

  void run(std::uint64_t steps) {
    visit_contact_law(settings_.contact, [&](const auto& law) {
      if (gear()) {
        if (settings_.accumulation == ForceAccumulation::gather)
          advance_gear<ForceAccumulation::gather>(law, steps);
        else
          advance_gear<ForceAccumulation::scatter>(law, steps);
      } else if (settings_.accumulation == ForceAccumulation::gather) {
        advance<ForceAccumulation::gather>(law, steps);
      } else {
        advance<ForceAccumulation::scatter>(law, steps);
      }
    });
  }

  // The guards of settings().guard, now (run() calls this every guard.check_every steps); throws
  // SimulationFault.
  void check_guards() {
    const GuardSettings& guard = settings_.guard;
    if (guard.check_finite) check_finite(false);
    if (guard.overlap_limit > 0.0) check_overlap(guard.overlap_limit);
    last_good_check_ = step_;
  }
  // Largest delta / (R_i + R_j) over the listed pairs, and the pair (by slot), at the current positions.
  struct LargestOverlap {
    double fraction = 0.0;
    ParticleIndex i = 0, j = 0;
  };
  LargestOverlap largest_overlap() const;

  // Gear's derivative columns (empty under velocity Verlet), slot for slot with particles().
  const GearColumns& gear_columns() const { return gear_; }
  GearColumns& gear_columns() { return gear_; }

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
  MemoryUse memory() const {
    return {particles_.bytes(), contacts_.bytes(), neighbors_.bytes(), deferred_shares_.bytes(), gear_.bytes()};
  }
  std::size_t bytes() const { return memory().total(); }

 private:
  // One thread's running maximum on a cache line of its own: each thread updates it after every
  // block it integrates, and two threads writing one line would pass it back and forth.
  struct alignas(64) ThreadMax {
    double value = 0.0;
  };

  // Per step: the force stage's parallel region runs the pair loop, then on each thread the
  // reduction of its slots and their integration sweep; between steps only the rebuild decision
  // (and, when due, the rebuild) runs outside it.
  template <ForceAccumulation Mode, class Law>
  void advance(const Law& law, std::uint64_t steps) {
    if (steps == 0) return;
    const double dt = settings_.dt;
    const bool guarded = guards_on();
    double moved_sq = velocity_verlet_first_half(particles_, dt, reference(dt));
    ++drifts_since_build_;
    std::vector<ThreadMax> thread_moved_sq(static_cast<std::size_t>(max_threads()));
    for (std::uint64_t s = 0; s < steps; ++s) {
      if (neighbors_.due(moved_sq, static_cast<double>(drifts_since_build_) * dt)) {
        if (settings_.guard.check_finite) check_finite(true);  // a NaN position must not reach the cell grid
        rebuild_neighbors();
      }
      for (ThreadMax& m : thread_moved_sq) m.value = 0.0;
      const bool last = s + 1 == steps;
      const DisplacementReference ref = reference(dt);
      compute_contact_forces<Dim, Law, true, Mode>(
          particles_, box_, contacts_, law, dt, settings_.body_force, deferred_shares_, s == 0, [&](int t, IndexRange own) {
            if (last) {
              velocity_verlet_second_half(particles_, own, dt);
            } else {
              double& moved = thread_moved_sq[t].value;
              moved = std::max(moved, velocity_verlet_between_steps(particles_, own, dt, ref, settings_.body_force));
            }
          });
      moved_sq = 0.0;
      for (const ThreadMax& m : thread_moved_sq) moved_sq = std::max(moved_sq, m.value);
      if (!last) ++drifts_since_build_;
      ++step_;
      if (guarded && step_ % settings_.guard.check_every == 0) check_guards();
    }
  }

  // Gear: the same stages, predict for drift and correct for kick. The fused sweep after each
  // block's reduction corrects the step and predicts the next; the last step of a run only
  // corrects, so between run() calls the columns hold the corrected state, as for Verlet.
  template <ForceAccumulation Mode, class Plain>
  void advance_gear(const Plain& plain, std::uint64_t steps) {
    if (steps == 0) return;
    using Law = GearHistoryLaw<Plain>;
    const Law law{plain};
    const double dt = settings_.dt;
    const GearFactors factors(dt);
    const bool guarded = guards_on();
    double moved_sq = gear_predict_all(particles_, gear_, dt, reference(dt));
    ++drifts_since_build_;
    std::vector<ThreadMax> thread_moved_sq(static_cast<std::size_t>(max_threads()));
    for (std::uint64_t s = 0; s < steps; ++s) {
      if (neighbors_.due(moved_sq, static_cast<double>(drifts_since_build_) * dt)) {
        if (settings_.guard.check_finite) check_finite(true);  // a NaN position must not reach the cell grid
        rebuild_neighbors();
      }
      for (ThreadMax& m : thread_moved_sq) m.value = 0.0;
      const bool last = s + 1 == steps;
      const DisplacementReference ref = reference(dt);
      compute_contact_forces<Dim, Law, true, Mode>(
          particles_, box_, contacts_, law, dt, settings_.body_force, deferred_shares_, s == 0, [&](int t, IndexRange own) {
            if (last) {
              gear_sweep<Dim, true, false>(particles_, gear_, own, factors, ref, settings_.body_force);
            } else {
              double& moved = thread_moved_sq[t].value;
              moved = std::max(moved, gear_sweep<Dim, true, true>(particles_, gear_, own, factors, ref,
                                                                   settings_.body_force));
            }
          });
      moved_sq = 0.0;
      for (const ThreadMax& m : thread_moved_sq) moved_sq = std::max(moved_sq, m.value);
      if (!last) ++drifts_since_build_;
      ++step_;
      if (guarded && step_ % settings_.guard.check_every == 0) check_guards();
    }
  }

  bool gear() const { return settings_.integrator == Integrator::gear3; }
  bool guards_on() const {
    return settings_.guard.check_every > 0 && (settings_.guard.check_finite || settings_.guard.overlap_limit > 0.0);
  }

  // A rebuild with the given history that carries Gear's columns through a reorder by ids.
  void rebuild_carrying(const std::vector<CarriedHistory>& carried, bool force_reorder) {
    drifts_since_build_ = 0;
    if (gear_.empty()) {
      neighbors_.rebuild_with(particles_, box_, contacts_, carried, force_reorder);
    } else {
      const std::size_t reorders = neighbors_.reorders();
      const std::vector<ParticleId> id_before = particles_.id;  // 4 B per particle, per build
      neighbors_.rebuild_with(particles_, box_, contacts_, carried, force_reorder);
      if (neighbors_.reorders() != reorders) {
        std::vector<ParticleIndex> new_slot(id_before.size());
        for (std::size_t o = 0; o < id_before.size(); ++o) new_slot[o] = neighbors_.slot_of_id()[id_before[o].value];
        gear_.scatter(new_slot);
      }
    }
    if (settings_.accumulation == ForceAccumulation::gather) build_gather_index(contacts_, particles_.size());
  }

  // before_build: called in step step_ + 1 before its neighbour build, not after step step_.
  void check_finite(bool before_build) const;
  void check_overlap(double limit) const;

  // The build's positions, and the frame of the displacement made by the next drift.
  DisplacementReference reference(double dt) const {
    return {neighbors_.ref_x(), neighbors_.ref_y(), neighbors_.ref_z(),
            neighbors_.displacement_frame(static_cast<double>(drifts_since_build_ + 1) * dt)};
  }

  void validate() const {
    settings_.contact.validate();
    if (!(settings_.dt > 0.0)) throw std::invalid_argument("time step dt must be > 0, got " + exact(settings_.dt));
    if (particles_.size() == 0) throw std::invalid_argument("simulation has no particles");
    double min_mass = 0.0, min_radius = 0.0;
    for (std::size_t i = 0; i < particles_.size(); ++i) {
      if (min_radius == 0.0 || particles_.radius[i] < min_radius) min_radius = particles_.radius[i];
      if (!particles_.frozen[i] && (min_mass == 0.0 || particles_.mass[i] < min_mass)) min_mass = particles_.mass[i];
    }
    if (!(settings_.guard.overlap_limit >= 0.0 && settings_.guard.overlap_limit < 1.0))
      throw std::invalid_argument("guard overlap_limit must be in [0, 1), got " + exact(settings_.guard.overlap_limit));
    if (min_mass == 0.0 || settings_.allow_unstable_dt) return;
    const double limit = velocity_verlet_dt_limit(settings_.contact, Dim, min_mass, min_radius);
    if (!gear() && settings_.dt >= limit)
      throw std::invalid_argument("time step dt = " + exact(settings_.dt) +
                                  " is at or above the velocity Verlet stability limit " + exact(limit) +
                                  " of the stiffest contact (omega_0 dt < 2)");
    const double gear_limit = limit * 0.5 * k_gear3_stability_bound;
    if (gear() && settings_.dt >= gear_limit)
      throw std::invalid_argument("time step dt = " + exact(settings_.dt) + " is at or above the Gear stability limit " +
                                  exact(gear_limit) + " of the stiffest contact (omega_0 dt < sqrt(2))");
  }

  static std::string exact(double v) {
    std::ostringstream s;
    s.precision(17);
    s << v;
    return s.str();
  }

  ParticleColumns<Dim> particles_;
  PeriodicBox box_;
  SimulationSettings settings_;
  NeighborList<Dim> neighbors_;
  ContactTable contacts_;
  DeferredShares deferred_shares_;
  GearColumns gear_;
  std::uint64_t step_ = 0;
  std::uint64_t last_good_check_ = 0;  // steps done at the last passed check
  std::uint64_t drifts_since_build_ = 0;  // drifts (position updates) since the last neighbour build
};

template <int Dim>
void Simulation<Dim>::check_finite(bool before_build) const {
  // A sum of the state is finite iff every term is (Inf - Inf is NaN): one branch-free pass, and
  // a second, per column, only to name the culprit.
  const ParticleColumns<Dim>& p = particles_;
  const std::size_t n = p.size();
  bool all_finite = true;
#pragma omp parallel for schedule(static) reduction(&& : all_finite) if (n >= k_parallel_sweep_min)
  for (std::size_t i = 0; i < n; ++i) {
    const double sum = p.pos_x[i] + p.pos_y[i] + p.pos_z[i] + p.vel_x[i] + p.vel_y[i] + p.vel_z[i] + p.omega_x[i] +
                       p.omega_y[i] + p.omega_z[i];
    all_finite = all_finite && sum - sum == 0.0;
  }
  if (all_finite) return;
  const std::pair<const char*, const Column<double>*> columns[] = {
      {"pos_x", &p.pos_x},     {"pos_y", &p.pos_y},     {"pos_z", &p.pos_z},     {"vel_x", &p.vel_x},
      {"vel_y", &p.vel_y},     {"vel_z", &p.vel_z},     {"omega_x", &p.omega_x}, {"omega_y", &p.omega_y},
      {"omega_z", &p.omega_z}};
  for (std::size_t i = 0; i < n; ++i)
    for (const auto& [name, column] : columns) {
      const double v = (*column)[i];
      if (std::isfinite(v)) continue;
      FaultReport r;
      r.kind = FaultReport::Kind::not_finite;
      r.step = before_build ? step_ + 1 : step_;
      r.last_good = last_good_check_;
      r.first = r.second = p.id[i];
      r.value = v;
      std::ostringstream msg;
      msg << "non-finite " << name << " = " << v << " of particle id " << p.id[i].value << " at step " << r.step
          << (before_build ? ", before its neighbour build" : "") << " (all finite at the check of step "
          << last_good_check_ << ")";
      throw SimulationFault(r, msg.str());
    }
}

template <int Dim>
typename Simulation<Dim>::LargestOverlap Simulation<Dim>::largest_overlap() const {
  // Per pair: 2 slots, 2 positions and radii (64 B), one sqrt.
  const ParticleColumns<Dim>& p = particles_;
  const ContactTable& table = contacts_;
  const int threads = max_threads();
  std::vector<LargestOverlap> per_thread(static_cast<std::size_t>(threads));
#pragma omp parallel num_threads(threads) if (table.size() >= k_parallel_sweep_min)
  {
    const int t = thread_id();
    const IndexRange range = split_range(table.size(), team_size(), t, 1);
    LargestOverlap best;
    for (std::size_t c = range.begin; c < range.end; ++c) {
      const ParticleIndex i = table.pair_i[c], j = table.pair_j[c];
      const Vec3 r = box_.separation<Dim>(p.pos_x[i], p.pos_y[i], p.pos_z[i], p.pos_x[j], p.pos_y[j], p.pos_z[j]);
      const double reach = p.radius[i] + p.radius[j];
      const double fraction = (reach - std::sqrt(dot(r, r))) / reach;
      if (fraction > best.fraction) best = {fraction, i, j};
    }
    per_thread[t] = best;
  }
  LargestOverlap best;
  for (const LargestOverlap& o : per_thread)
    if (o.fraction > best.fraction) best = o;
  return best;
}

template <int Dim>
void Simulation<Dim>::check_overlap(double limit) const {
  const LargestOverlap o = largest_overlap();
  if (!(o.fraction > limit)) return;
  FaultReport r;
  r.kind = FaultReport::Kind::overlap;
  r.step = step_;
  r.last_good = last_good_check_;
  r.first = particles_.id[o.i];
  r.second = particles_.id[o.j];
  r.value = o.fraction;
  std::ostringstream msg;
  msg << "overlap " << o.fraction << " of the contact diameter between particle ids " << r.first.value << " and "
      << r.second.value << " at step " << step_ << " exceeds the guard's limit " << limit
      << " (all below it at the check of step " << last_good_check_ << ")";
  throw SimulationFault(r, msg.str());
}

}  // namespace dem
