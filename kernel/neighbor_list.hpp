// Keeps the contact-pair table valid: decides when to rebuild (Verlet skin), rebuilds it from the
// cell grid, reorders the particle columns along the cell order at a set interval, and carries
// contact history across both by stable ids.
//
// Guarantee: a pair absent from the table was at least R_i + R_j + skin apart at the last build;
// the table is rebuilt before any particle has moved more than skin/2 since then, so such a pair
// cannot touch. With flow_frame, for each interval between builds where it should last longer,
// the displacement is measured from the mean flow carried since the build, and the test widened
// by the flow's shear (kernel/primitives/flow_profile.hpp has the proof). Pairs of two frozen particles are
// never listed.
#pragma once

#include <cmath>
#include <cstddef>
#include <vector>

#include "kernel/cell_grid.hpp"
#include "kernel/primitives/flow_profile.hpp"
#include "kernel/contact_table.hpp"
#include "kernel/primitives/periodic_box.hpp"
#include "kernel/primitives/thread_range.hpp"

namespace dem {

struct NeighborSettings {
  double skin = 0.1;          // in units of d; LAMMPS's chute benchmark uses 0.1
  int reorder_every = 1;      // reorder slots along the cell order every this many rebuilds; 0 = never
  CellOrder cell_order = CellOrder::automatic;  // cell_grid.hpp
  // Measure displacements in the frame of the mean flow u(z) (measured at each build): the same
  // pairs stay valid for as long as relative motion allows, not absolute motion. On data.chute
  // (surface at 15 d/tau over a base at rest) builds are several times rarer. Same physics; the
  // trajectory differs from the lab-frame test's by rounding only (other build steps).
  bool flow_frame = false;
  double flow_bin_width = 2.0;  // height bins of the flow profile, in d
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

  // True when the table may miss a contact after this step: in the lab frame, when some particle
  // moved more than skin/2 since the last build; in the flow frame, when (1 + t G)(a + 2 E) is
  // above a + skin (kernel/primitives/flow_profile.hpp). max_displacement_sq: the largest squared
  // displacement E^2, as the integrator measures it in displacement_frame(); elapsed: t, the time
  // since the build.
  bool due(double max_displacement_sq, double elapsed) const {
    if (!in_flow_frame_) return max_displacement_sq > 0.25 * settings_.skin * settings_.skin;
    // The carries are u(z_ref) rounded to float, a profile u' with |u' - u| <= carry_rounding_:
    // a pair's carried part then grows by up to 2 t carry_rounding_ more than t G |z_ij| bounds,
    // which E + t carry_rounding_ in place of E covers.
    const double carried = elapsed * flow_.shear_bound();
    const double e = std::sqrt(max_displacement_sq) + elapsed * carry_rounding_;
    const double reach = (1.0 + carried) * (reach_max_ + 2.0 * e);
    return reach > (reach_max_ + settings_.skin) * (1.0 - 1e-10);  // margin: rounding of u (in double) and of E
  }
  // The frame the integrator measures displacements in, at `elapsed` after the build.
  FlowFrame displacement_frame(double elapsed) const {
    return in_flow_frame_ ? FlowFrame{carry_x_.data(), carry_y_.data(), elapsed} : FlowFrame{};
  }
  // Whether the interval since the last build is measured in the flow frame: flow_frame set and,
  // judged from the velocities at the build, the flow frame outlasting the lab frame
  // (FlowProfile::outlasts_lab_frame).
  bool in_flow_frame() const { return in_flow_frame_; }
  const FlowProfile& flow_profile() const { return flow_; }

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
  void find_all_pairs(const ParticleColumns<Dim>& p, const PeriodicBox& box, ContactTable& table);
  void find_pairs_in_cell_order(const ParticleColumns<Dim>& p, const PeriodicBox& box, ContactTable& table);
  void find_pairs_by_lookup(const ParticleColumns<Dim>& p, const PeriodicBox& box, ContactTable& table);
  void rows_of_cells(const ParticleColumns<Dim>& p, const PeriodicBox& box, std::uint32_t first_cell,
                     std::uint32_t end_cell, std::vector<ParticleIndex>& out, std::uint32_t* counts) const;
  struct NeighbourColumn {
    std::uint32_t first_rank;  // its cell at z = 0
    double shift_x, shift_y;   // periodic image shift
    enum Kind : std::uint8_t { earlier, own, later } kind;
  };
  int neighbour_columns(std::uint32_t column, const PeriodicBox& box, NeighbourColumn* out) const;
  struct ForwardRanges;  // neighbor_list.cpp
  void forward_ranges_by_column(std::uint32_t cell, const PeriodicBox& box, ForwardRanges& near) const;
  void forward_ranges_by_rank(std::uint32_t cell, const PeriodicBox& box, ForwardRanges& near) const;
  void rows_of_cell(const ParticleColumns<Dim>& p, std::uint32_t cell, const ForwardRanges& near,
                    std::vector<ParticleIndex>& out, std::size_t& used, std::uint32_t* counts) const;
  template <class EmitRange>
  void emit_rows(std::size_t n, const std::vector<IndexRange>& ranges, ContactTable& table, EmitRange&& emit);

  NeighborSettings settings_;
  CellGrid<Dim> grid_;
  bool uses_grid_ = false;
  Column<double> ref_x_, ref_y_, ref_z_;
  FlowProfile flow_;
  bool in_flow_frame_ = false;
  // Each slot's u(z_ref), in the flow frame only (empty otherwise), and a bound on the length of
  // its rounding error.
  Column<float> carry_x_, carry_y_;
  double carry_rounding_ = 0.0;
  double reach_max_ = 0.0;  // the largest R_i + R_j
  std::vector<ParticleIndex> slot_of_id_;
  std::vector<std::vector<ParticleIndex>> thread_pairs_;  // scratch: partners found by each thread
  std::size_t builds_ = 0, reorders_ = 0, lost_history_ = 0;
};

}  // namespace dem
