#include "neighbor_list.hpp"

#include <algorithm>
#include <stdexcept>
#include <string>

#include "kernel/thread_range.hpp"

namespace dem {

template <int Dim>
NeighborList<Dim>::NeighborList(NeighborSettings settings) : settings_(settings) {
  if (!(settings_.skin > 0.0)) throw std::invalid_argument("neighbor skin must be > 0, got " + std::to_string(settings_.skin));
  if (settings_.reorder_every < 0)
    throw std::invalid_argument("reorder_every must be >= 0, got " + std::to_string(settings_.reorder_every));
}

template <int Dim>
void NeighborList<Dim>::rebuild(ParticleColumns<Dim>& p, const PeriodicBox& box, ContactTable& table) {
  const std::vector<CarriedHistory> carried = carry_history(table, p);
  const bool reorder = settings_.reorder_every > 0 && builds_ % settings_.reorder_every == 0;
  double max_radius = 0.0;
  for (double r : p.radius) max_radius = std::max(max_radius, r);
  const double cutoff = 2.0 * max_radius + settings_.skin;
  uses_grid_ = grid_.build(p, box, cutoff);
  if (reorder && uses_grid_) {
    p.apply_permutation(grid_.cell_particles());
    grid_.build(p, box, cutoff);
    ++reorders_;
  }
  if (reorder || slot_of_id_.size() < p.size()) {
    std::uint32_t max_id = 0;
    for (ParticleId id : p.id) max_id = std::max(max_id, id.value);
    slot_of_id_.assign(static_cast<std::size_t>(max_id) + 1, 0);
    for (std::size_t s = 0; s < p.size(); ++s) slot_of_id_[p.id[s].value] = static_cast<ParticleIndex>(s);
  }
  find_pairs(p, box, table);
  lost_history_ += restore_history(table, slot_of_id_, carried);
  ref_x_ = p.pos_x;
  ref_y_ = p.pos_y;
  ref_z_ = p.pos_z;
  ++builds_;
}

template <int Dim>
void NeighborList<Dim>::find_pairs(const ParticleColumns<Dim>& p, const PeriodicBox& box, ContactTable& table) {
  const std::size_t n = p.size();
  // A pair is listed when closer than R_i + R_j + skin; j > i lists it once.
  auto consider = [&](ParticleIndex i, ParticleIndex j, std::vector<ParticleIndex>& out) {
    if (j <= i || (p.frozen[i] && p.frozen[j])) return;
    const Vec3 r = box.separation<Dim>(p.pos_x[i], p.pos_y[i], p.pos_z[i], p.pos_x[j], p.pos_y[j], p.pos_z[j]);
    const double reach = p.radius[i] + p.radius[j] + settings_.skin;
    if (dot(r, r) < reach * reach) out.push_back(j);
  };
  if (uses_grid_) {
    const auto& start = grid_.cell_start();
    const auto& members = grid_.cell_particles();
    emit_rows(p, box, table, [&](ParticleIndex i, std::vector<ParticleIndex>& out) {
      const CellCoord c = grid_.cell_of(p.pos_x[i], p.pos_y[i], p.pos_z[i]);
      for (int dz = -1; dz <= 1; ++dz) {
        const int z = c.z + dz;
        if (z < 0 || z >= grid_.nz()) continue;
        for (int dy = (Dim == 3 ? -1 : 0); dy <= (Dim == 3 ? 1 : 0); ++dy) {
          const int y = (c.y + dy + grid_.ny()) % grid_.ny();
          for (int dx = -1; dx <= 1; ++dx) {
            const int x = (c.x + dx + grid_.nx()) % grid_.nx();
            const std::uint32_t r = grid_.rank_of({x, y, z});
            for (std::uint32_t s = start[r]; s < start[r + 1]; ++s) consider(i, members[s], out);
          }
        }
      }
    });
  } else {
    // Boxes narrower than three cells (few-particle tests): every pair is a candidate.
    emit_rows(p, box, table, [&](ParticleIndex i, std::vector<ParticleIndex>& out) {
      for (std::size_t j = i + 1; j < n; ++j) consider(i, static_cast<ParticleIndex>(j), out);
    });
  }
}

// Each thread finds the partners of a contiguous range of i; rows are then laid out in slot order,
// so the table is the same for any thread count.
template <int Dim>
template <class VisitCandidates>
void NeighborList<Dim>::emit_rows(const ParticleColumns<Dim>& p, const PeriodicBox&, ContactTable& table,
                                  VisitCandidates&& visit) {
  const std::size_t n = p.size();
  table.row_start.assign(n + 1, 0);
  const int threads = max_threads();
  thread_pairs_.resize(threads);
#pragma omp parallel num_threads(threads)
  {
    const int t = thread_id();
    const IndexRange range = split_range(n, threads, t);
    std::vector<ParticleIndex>& out = thread_pairs_[t];
    out.clear();
    for (std::size_t i = range.begin; i < range.end; ++i) {
      const std::size_t before = out.size();
      visit(static_cast<ParticleIndex>(i), out);
      table.row_start[i + 1] = static_cast<std::uint32_t>(out.size() - before);
    }
  }
  for (std::size_t i = 0; i < n; ++i) table.row_start[i + 1] += table.row_start[i];
  const std::size_t pairs = table.row_start[n];
  table.pair_i.resize(pairs);
  table.pair_j.resize(pairs);
  table.shear_x.assign(pairs, 0.0);
  table.shear_y.assign(pairs, 0.0);
  table.shear_z.assign(pairs, 0.0);
#pragma omp parallel num_threads(threads)
  {
    const int t = thread_id();
    const IndexRange range = split_range(n, threads, t);
    std::copy(thread_pairs_[t].begin(), thread_pairs_[t].end(), table.pair_j.begin() + table.row_start[range.begin]);
    for (std::size_t i = range.begin; i < range.end; ++i)
      std::fill(table.pair_i.begin() + table.row_start[i], table.pair_i.begin() + table.row_start[i + 1],
                static_cast<ParticleIndex>(i));
  }
}

template <int Dim>
std::size_t NeighborList<Dim>::bytes() const {
  std::size_t scratch = 0;
  for (const auto& v : thread_pairs_) scratch += v.capacity() * sizeof(ParticleIndex);
  return grid_.bytes() + (ref_x_.capacity() + ref_y_.capacity() + ref_z_.capacity()) * sizeof(double) +
         slot_of_id_.capacity() * sizeof(ParticleIndex) + scratch;
}

template class NeighborList<2>;
template class NeighborList<3>;

}  // namespace dem
