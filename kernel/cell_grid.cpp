#include "cell_grid.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "soa/morton.hpp"

namespace dem {

template <int Dim>
bool CellGrid<Dim>::build(const ParticleColumns<Dim>& p, const PeriodicBox& box, double cutoff) {
  const std::size_t n = p.size();
  const int nx = static_cast<int>(std::floor(box.length_x / cutoff));
  const int ny = Dim == 3 ? static_cast<int>(std::floor(box.length_y / cutoff)) : 1;
  if (nx < 3 || (Dim == 3 && ny < 3) || n == 0) {
    nx_ = 0;
    return false;
  }
  double z_lo = p.pos_z[0], z_hi = p.pos_z[0];
#pragma omp parallel for schedule(static) reduction(min : z_lo) reduction(max : z_hi)
  for (std::size_t i = 0; i < n; ++i) {
    z_lo = std::min(z_lo, p.pos_z[i]);
    z_hi = std::max(z_hi, p.pos_z[i]);
  }
  // At most ~2 cells per particle in z layers plus margin, whatever the spread in z.
  const double layers_needed = std::floor((z_hi - z_lo) / cutoff) + 1.0;
  const double layer_cap = 2.0 * static_cast<double>(n) / (static_cast<double>(nx) * ny) + 3.0;
  const int nz = static_cast<int>(std::min(layers_needed, layer_cap));
  const CellOrder order = requested_ != CellOrder::automatic ? requested_
                          : nx * ny <= k_layer_cells          ? CellOrder::layers
                                                              : CellOrder::columns;
  const bool reshaped = nx != nx_ || ny != ny_ || nz != nz_ || order != order_;
  order_ = order;
  // Strip width: about k_strip_cells cells across a strip (at least 3 rows, at most all of y), so
  // that three columns' worth of neighbours (x-1..x+1) stay within the L2 cache during the sweep.
  constexpr int k_strip_cells = 768;
  strip_ = std::min(ny, std::max(3, k_strip_cells / std::max(nz, 1)));
  nx_ = nx;
  ny_ = ny;
  nz_ = nz;
  inv_cell_x_ = nx / box.length_x;
  inv_cell_y_ = Dim == 3 ? ny / box.length_y : 0.0;
  inv_cell_z_ = 1.0 / cutoff;
  z_min_ = z_lo;
  if (reshaped) rank_cells();

  // Count, prefix sum, fill. The fill walks particles in slot order: stable and deterministic.
  const std::size_t cells = cell_count();
  particle_rank_.resize(n);
#pragma omp parallel for schedule(static)
  for (std::size_t i = 0; i < n; ++i) particle_rank_[i] = rank_of(cell_of(p.pos_x[i], p.pos_y[i], p.pos_z[i]));
  cell_start_.assign(cells + 1, 0);
  for (std::size_t i = 0; i < n; ++i) ++cell_start_[particle_rank_[i] + 1];
  std::partial_sum(cell_start_.begin(), cell_start_.end(), cell_start_.begin());
  cell_particles_.resize(n);
  std::vector<std::uint32_t> fill(cell_start_.begin(), cell_start_.end() - 1);
  in_cell_order_ = true;
  for (std::size_t i = 0; i < n; ++i) {
    const std::uint32_t s = fill[particle_rank_[i]]++;
    cell_particles_[s] = static_cast<ParticleIndex>(i);
    in_cell_order_ = in_cell_order_ && s == i;
  }
  std::vector<std::uint32_t>().swap(particle_rank_);  // scratch: not worth 4 B per particle between builds
  if (in_cell_order_) std::vector<ParticleIndex>().swap(cell_particles_);
  return true;
}

template <int Dim>
void CellGrid<Dim>::rank_cells() {
  if (order_ != CellOrder::morton) {
    rank_of_cell_.clear();
    cell_of_rank_.clear();
    return;
  }
  const std::size_t cells = static_cast<std::size_t>(nx_) * ny_ * nz_;
  std::vector<std::pair<std::uint64_t, std::uint32_t>> code_and_cell(cells);
  for (int z = 0; z < nz_; ++z)
    for (int y = 0; y < ny_; ++y)
      for (int x = 0; x < nx_; ++x) {
        const std::uint32_t linear = static_cast<std::uint32_t>((z * ny_ + y) * nx_ + x);
        const std::uint64_t code = Dim == 3 ? morton_encode_3(x, y, z) : morton_encode_2(x, z);
        code_and_cell[linear] = {code, linear};
      }
  std::sort(code_and_cell.begin(), code_and_cell.end());
  rank_of_cell_.resize(cells);
  cell_of_rank_.resize(cells);
  for (std::uint32_t r = 0; r < cells; ++r) {
    rank_of_cell_[code_and_cell[r].second] = r;
    cell_of_rank_[r] = code_and_cell[r].second;
  }
}

template <int Dim>
std::size_t CellGrid<Dim>::bytes() const {
  return (rank_of_cell_.capacity() + cell_of_rank_.capacity() + cell_start_.capacity() + particle_rank_.capacity()) * sizeof(std::uint32_t) +
         cell_particles_.capacity() * sizeof(ParticleIndex);
}

template class CellGrid<2>;
template class CellGrid<3>;

}  // namespace dem
