// Keeps the contact-pair table valid: decides when to rebuild (Verlet skin), rebuilds it from the
// cell grid, reorders the particle columns along the cell order at a set interval, and carries
// contact history across both by stable ids.
//
// Guarantee: a pair absent from the table was at least R_i + R_j + skin apart at the last build;
// the table is rebuilt before any particle has moved more than skin/2 since then, so such a pair
// cannot touch. Pairs of two frozen particles are never listed.
#pragma once

#include <cstddef>
#include <vector>

#include "kernel/cell_grid.hpp"
#include "kernel/contact_table.hpp"
#include "kernel/periodic_box.hpp"
#include "kernel/thread_range.hpp"

namespace dem {

struct NeighborSettings {
  double skin = 0.1;          // in units of d; LAMMPS's chute benchmark uses 0.1
  int reorder_every = 1;      // reorder slots along the cell order every this many rebuilds; 0 = never
  CellOrder cell_order = CellOrder::columns;
};

template <int Dim>
class NeighborList {
 public:
  explicit NeighborList(NeighborSettings settings = {});

  // Rebuilds the table from the current positions; reorders the columns first when due.
  void rebuild(ParticleColumns<Dim>& p, const PeriodicBox& box, ContactTable& table) {
    rebuild_with(p, box, table, carry_history(table, p), false);
  }
  // The same, with the history given (a checkpoint's) and, if asked, a reorder whatever the interval:
  // a checkpoint is written right after such a build, and a resume repeats it, so both continue
  // from the same slots and pairs.
  void rebuild_with(ParticleColumns<Dim>& p, const PeriodicBox& box, ContactTable& table,
                    const std::vector<CarriedHistory>& carried, bool force_reorder);
  // Restores the build count of a checkpointed run (it decides when the next reorder is due).
  void restore_builds(std::size_t builds) { builds_ = builds; }

  // True when some particle moved more than skin/2 since the last build (max_displacement_sq is
  // the largest squared displacement, as the integrator measures it).
  bool due(double max_displacement_sq) const { return max_displacement_sq > 0.25 * settings_.skin * settings_.skin; }

  const NeighborSettings& settings() const { return settings_; }
  // Positions at the last build, to measure displacements against.
  const Column<double>& ref_x() const { return ref_x_; }
  const Column<double>& ref_y() const { return ref_y_; }
  const Column<double>& ref_z() const { return ref_z_; }
  const std::vector<ParticleIndex>& slot_of_id() const { return slot_of_id_; }
  std::size_t builds() const { return builds_; }
  // Builds that permuted the slots (a due reorder is skipped when the slots are already in order).
  std::size_t reorders() const { return reorders_; }
  // Touching contacts whose history found no pair in the new table; zero unless the skin rule broke.
  std::size_t lost_history() const { return lost_history_; }
  bool uses_grid() const { return uses_grid_; }
  std::size_t bytes() const;

 private:
  void find_pairs(const ParticleColumns<Dim>& p, const PeriodicBox& box, ContactTable& table);
  template <class EmitRange>
  void emit_rows(std::size_t n, const std::vector<IndexRange>& ranges, ContactTable& table, EmitRange&& emit);

  NeighborSettings settings_;
  CellGrid<Dim> grid_;
  bool uses_grid_ = false;
  Column<double> ref_x_, ref_y_, ref_z_;
  std::vector<ParticleIndex> slot_of_id_;
  std::vector<std::vector<ParticleIndex>> thread_pairs_;  // scratch: partners found by each thread
  std::size_t builds_ = 0, reorders_ = 0, lost_history_ = 0;
};

}  // namespace dem
