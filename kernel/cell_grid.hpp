// Cell list over the periodic box, with cells numbered along a space-filling order.
//
// The orders (CellOrder): `morton`, the Z-order curve; `columns`: each vertical column of cells
// consecutive (z fastest), the columns in strips of a few rows of y, x slowest within a strip, the
// strips one after the other; `layers`: each horizontal layer of cells consecutive (z slowest, x
// fastest). Chute scenes are thin slabs (tens of cells in z, many in x and y): in column order
// the three cells (x, y, z-1..z+1) are one contiguous slot range, and a column's neighbours lie
// within about two strip-widths of columns in slot order, so the force loop's working set is a
// few strips' columns whatever the box's width; the Z-order curve puts a share of neighbours half
// the system away. A strip holds k_strip_cells cells across (width times nz), or all of y when the
// box is narrower: data.chute (18 columns in y) is one strip.
// Threads take contiguous ranges of slots (chunk_plan.hpp), and the particles near where two
// ranges meet are shared: their data crosses between the cores at every step. In column order
// two threads meet at two vertical planes (the cut and the x wrap); in layer order at one
// horizontal plane, z being open: on the paper's 3D cell (18.6 d x 9.3 d, 40 d deep) a quarter
// of the shared area. A layer's neighbours lie a layer of cells away in slot order, so layers
// keep the working set small only while a layer is: `automatic` (the default) takes layer order
// when a layer has at most k_layer_cells cells (data.chute and the paper's cells), else column
// order. The choice depends on the box and the cutoff only, never on the thread count, so the
// bits are those of one thread for any thread count (docs/performance.md has what it buys).
//
// Cells are at least `cutoff` wide, so two particles closer than cutoff sit in the same or in
// adjacent cells. x (and y in 3D) wrap; z is open: the grid spans [z_min, z_max] of the particles
// but has at most a bounded number of layers (proportional to N / cells per layer), and every
// particle above the top layer is counted in it. Clamping a layer index is monotone and never
// increases the distance between two indices, so adjacent particles stay in adjacent layers: a
// sphere thrown far above the surface costs nothing but a slightly fuller top layer, never memory.
//
// Built by count, prefix sum and fill (stable in slot order, so the result is deterministic).
#pragma once

#include <algorithm>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "kernel/primitives/periodic_box.hpp"
#include "soa/particle_columns.hpp"

namespace dem {

struct CellCoord {
  int x, y, z;
};

enum class CellOrder { automatic, columns, layers, morton };

// automatic: layer order up to this many cells per layer (about a strip's worth), else column order.
constexpr int k_layer_cells = 768;

// The orders by name, as configs and command lines spell them.
inline const std::vector<std::pair<std::string, CellOrder>>& cell_order_names() {
  static const std::vector<std::pair<std::string, CellOrder>> names = {{"automatic", CellOrder::automatic},
                                                                       {"columns", CellOrder::columns},
                                                                       {"layers", CellOrder::layers},
                                                                       {"morton", CellOrder::morton}};
  return names;
}

template <int Dim>
class CellGrid {
 public:
  // Until the first build, automatic reads as column order (no rank tables needed).
  explicit CellGrid(CellOrder order = CellOrder::automatic)
      : requested_(order), order_(order == CellOrder::automatic ? CellOrder::columns : order) {}

  // Returns false (and leaves the grid empty) if the periodic box is narrower than three cells in a
  // periodic direction, where a 3-wide stencil would visit a cell twice.
  bool build(const ParticleColumns<Dim>& p, const PeriodicBox& box, double cutoff);

  CellCoord cell_of(double x, double y, double z) const {
    CellCoord c{static_cast<int>(x * inv_cell_x_), 0, static_cast<int>((z - z_min_) * inv_cell_z_)};
    if constexpr (Dim == 3) c.y = static_cast<int>(y * inv_cell_y_);
    c.x = c.x < 0 ? 0 : (c.x >= nx_ ? nx_ - 1 : c.x);
    c.y = c.y < 0 ? 0 : (c.y >= ny_ ? ny_ - 1 : c.y);
    c.z = c.z < 0 ? 0 : (c.z >= nz_ ? nz_ - 1 : c.z);
    return c;
  }
  // Column and layer order are arithmetic (a layer-order rank is the linear cell index); only the
  // Morton order keeps rank tables.
  std::uint32_t rank_of(const CellCoord& c) const {
    if (order_ == CellOrder::columns) return column_rank(c.x, c.y) * static_cast<std::uint32_t>(nz_) + c.z;
    const std::uint32_t linear = static_cast<std::uint32_t>((c.z * ny_ + c.y) * nx_ + c.x);
    return order_ == CellOrder::layers ? linear : rank_of_cell_[linear];
  }
  CellCoord coord_of_rank(std::uint32_t r) const {
    if (order_ == CellOrder::columns) {
      CellCoord c{0, 0, static_cast<int>(r % static_cast<std::uint32_t>(nz_))};
      column_coord(r / static_cast<std::uint32_t>(nz_), c.x, c.y);
      return c;
    }
    const int linear = static_cast<int>(order_ == CellOrder::layers ? r : cell_of_rank_[r]);
    return {linear % nx_, (linear / nx_) % ny_, linear / (nx_ * ny_)};
  }
  // Column order: the rank of column (x, y) among all columns: strips of strip_width() rows of y
  // one after the other, x slowest within a strip, then y (the last strip may be narrower).
  std::uint32_t column_rank(int x, int y) const {
    const int strip = y / strip_, first_y = strip * strip_;
    const int width = std::min(strip_, ny_ - first_y);
    return static_cast<std::uint32_t>(first_y * nx_ + x * width + (y - first_y));
  }
  void column_coord(std::uint32_t column, int& x, int& y) const {
    const int col = static_cast<int>(column), strip = col / (nx_ * strip_), first_y = strip * strip_;
    const int width = std::min(strip_, ny_ - first_y), within = col - first_y * nx_;
    x = within / width;
    y = first_y + within % width;
  }
  int strip_width() const { return strip_; }
  // True when slots are already in cell order (right after a Morton reorder).
  bool slots_in_cell_order() const { return in_cell_order_; }
  // The columns were just permuted by cell_particles(): the same particles sit in the same cells,
  // now in cell order, so cell_start() stands and only the slot list goes (what a rebuild would
  // find, without the pass).
  void adopt_cell_order() {
    in_cell_order_ = true;
    std::vector<ParticleIndex>().swap(cell_particles_);
  }

  // The order in use since the last build (automatic resolved by the box's shape).
  CellOrder order() const { return order_; }
  int nx() const { return nx_; }
  int ny() const { return ny_; }
  int nz() const { return nz_; }
  std::size_t cell_count() const { return static_cast<std::size_t>(nx_) * ny_ * nz_; }
  // Particles of the cell with rank r: cell_particles()[cell_start()[r] .. cell_start()[r+1]), or
  // simply the slots cell_start()[r] .. cell_start()[r+1] when slots_in_cell_order() (the list is
  // then not kept: it would be the identity).
  const std::vector<std::uint32_t>& cell_start() const { return cell_start_; }
  const std::vector<ParticleIndex>& cell_particles() const { return cell_particles_; }
  std::size_t bytes() const;

 private:
  void rank_cells();

  CellOrder requested_, order_;
  int nx_ = 0, ny_ = 1, nz_ = 0;
  int strip_ = 1;  // column order: rows of y per strip
  double inv_cell_x_ = 0.0, inv_cell_y_ = 0.0, inv_cell_z_ = 0.0, z_min_ = 0.0;
  std::vector<std::uint32_t> rank_of_cell_;  // linear cell index -> Morton rank
  std::vector<std::uint32_t> cell_of_rank_;  // Morton rank -> linear cell index
  bool in_cell_order_ = false;
  std::vector<std::uint32_t> cell_start_;    // per rank, size cells + 1
  std::vector<ParticleIndex> cell_particles_;
  std::vector<std::uint32_t> particle_rank_;  // scratch: rank of each particle's cell
};

}  // namespace dem
