// Cheap checks of a running simulation, every check_every steps (0 = never), at the step's end:
//   check_finite: a NaN or Inf in a position, velocity or spin (a NaN particle would otherwise
//     drop out of every touch test and of the rebuild decision without a trace); also run before
//     every neighbour build, where a non-finite position would index the cell grid out of range;
//   overlap_limit: the largest overlap delta / (R_i + R_j) of any listed pair above this
//     fraction (0 = off; 0.05 is the overlap at which the Hertz stability limit is taken).
// A failed check throws SimulationFault with the particle ids and the step; the state is left as
// found (mid-step), for inspection only. Cost per check: one pass over the spin, velocity and
// position columns (72 B per particle), and for the overlap one over the listed pairs (64 B and
// a square root each). Neither changes a bit of the trajectory.
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>

#include "kernel/contact_table.hpp"
#include "kernel/primitives/periodic_box.hpp"
#include "soa/particle_columns.hpp"

namespace dem {

struct GuardSettings {
  bool check_finite = true;
  double overlap_limit = 0.0;
  std::uint64_t check_every = 100;

  bool on() const { return check_every > 0 && (check_finite || overlap_limit > 0.0); }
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

// Largest delta / (R_i + R_j) over the listed pairs, and the pair (by slot); and the largest
// delta itself (in length units), which in a polydisperse scene may belong to another pair.
struct LargestOverlap {
  double fraction = 0.0;
  ParticleIndex i = 0, j = 0;
  double depth = 0.0;
};

template <int Dim>
LargestOverlap largest_overlap(const ParticleColumns<Dim>& p, const ContactTable& table, const PeriodicBox& box);

// Throws SimulationFault naming the first non-finite value. `step` is the step it is reported at
// (before_build: the step whose neighbour build it precedes); last_good the last passed check.
template <int Dim>
void check_finite(const ParticleColumns<Dim>& p, std::uint64_t step, std::uint64_t last_good, bool before_build);

// Throws SimulationFault when the largest overlap exceeds `limit`.
template <int Dim>
void check_overlap(const ParticleColumns<Dim>& p, const ContactTable& table, const PeriodicBox& box, double limit,
                   std::uint64_t step, std::uint64_t last_good);

}  // namespace dem
