#include "neighbor_list.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "kernel/primitives/wrap_into_box.hpp"
#include "kernel/simd_double8.hpp"
#include "kernel/primitives/thread_range.hpp"

namespace dem {

template <int Dim>
NeighborList<Dim>::NeighborList(NeighborSettings settings) : settings_(settings), grid_(settings.cell_order) {
  if (!(settings_.skin > 0.0)) throw std::invalid_argument("neighbor skin must be > 0, got " + std::to_string(settings_.skin));
  if (settings_.reorder_every < 0)
    throw std::invalid_argument("reorder_every must be >= 0, got " + std::to_string(settings_.reorder_every));
  if (!(settings_.flow_bin_width > 0.0))
    throw std::invalid_argument("flow_bin_width must be > 0, got " + std::to_string(settings_.flow_bin_width));
}

template <int Dim>
void NeighborList<Dim>::rebuild_with(ParticleColumns<Dim>& p, const PeriodicBox& box, ContactTable& table,
                                     const std::vector<CarriedHistory>& carried, bool force_reorder) {
  const std::size_t n = p.size();
  wrap_into_box(p, box);
  const bool reorder =
      force_reorder || (settings_.reorder_every > 0 && builds_ % settings_.reorder_every == 0);
  double max_radius = 0.0, min_radius = p.radius.empty() ? 0.0 : p.radius[0];
  for (double r : p.radius) {
    max_radius = std::max(max_radius, r);
    min_radius = std::min(min_radius, r);
  }
  // Exactly equal radii: then R_i + R_j is the same double for every pair.
  table.uniform_diameter = max_radius == min_radius ? max_radius + min_radius : 0.0;
  const double cutoff = 2.0 * max_radius + settings_.skin;
  uses_grid_ = grid_.build(p, box, cutoff);
  if (reorder && uses_grid_ && !grid_.slots_in_cell_order()) {
    // The reference positions are rewritten at the end of this build: their buffer is free to
    // lend as the permutation's scratch (no column of memory kept for it).
    p.apply_permutation(grid_.cell_particles(), ref_z_);
    grid_.adopt_cell_order();
    ++reorders_;
  }
  if (reorder || slot_of_id_.size() < p.size()) {
    std::uint32_t max_id = 0;
    for (ParticleId id : p.id) max_id = std::max(max_id, id.value);
    slot_of_id_.assign(static_cast<std::size_t>(max_id) + 1, 0);
    for (std::size_t s = 0; s < p.size(); ++s) slot_of_id_[p.id[s].value] = static_cast<ParticleIndex>(s);
  }
  find_pairs(p, box, table);
  lost_history_ += restore_history(table, slot_of_id_, carried, max_threads());
  ref_x_.resize(n);
  ref_y_.resize(n);
  ref_z_.resize(n);
#pragma omp parallel for schedule(static)
  for (std::size_t i = 0; i < n; ++i) {
    ref_x_[i] = p.pos_x[i];
    ref_y_[i] = p.pos_y[i];
    ref_z_[i] = p.pos_z[i];
  }
  reach_max_ = 2.0 * max_radius;
  if (settings_.flow_frame) flow_.measure(p, settings_.flow_bin_width * 2.0 * max_radius);
  in_flow_frame_ = settings_.flow_frame && flow_.outlasts_lab_frame(reach_max_, settings_.skin);
  if (in_flow_frame_) {
    carry_x_.resize(n);
    carry_y_.resize(n);
    carry_rounding_ = flow_.fill_carries(ref_z_.data(), n, carry_x_.data(), carry_y_.data());
  } else {
    Column<float>().swap(carry_x_);
    Column<float>().swap(carry_y_);
    carry_rounding_ = 0.0;
  }
  ++builds_;
}

namespace {

// Appends to out the slots j in [first, end) within R_i + R_j + skin of the point (x, y, z) (the
// image-shifted i), except frozen-frozen pairs; returns how many. Branch-free: about half the
// candidates are kept, which a branch would mispredict. Eight at a time with AVX-512, from
// contiguous (unit-stride) slots; out must have room for end - first + 8 entries.
template <int Dim>
inline std::size_t keep_close(const ParticleColumns<Dim>& p, std::uint32_t first, std::uint32_t end, double x,
                              double y, double z, double reach_i, std::uint8_t frozen_i, ParticleIndex* out) {
  std::size_t kept = 0;
  std::uint32_t j = first;
#ifdef DEM_SIMD_DOUBLE8
  if constexpr (Dim == 3) {
    const __m512d vx = _mm512_set1_pd(x), vy = _mm512_set1_pd(y), vz = _mm512_set1_pd(z);
    const __m512d vr = _mm512_set1_pd(reach_i), margin = _mm512_set1_pd(1.0 + 1e-12);
    const __m256i lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    for (; j < end; j += 8) {
      const __mmask8 live = static_cast<__mmask8>(end - j >= 8 ? 0xffu : (1u << (end - j)) - 1u);
      const __m512d dx = _mm512_sub_pd(vx, _mm512_maskz_loadu_pd(live, p.pos_x.data() + j));
      const __m512d dy = _mm512_sub_pd(vy, _mm512_maskz_loadu_pd(live, p.pos_y.data() + j));
      const __m512d dz = _mm512_sub_pd(vz, _mm512_maskz_loadu_pd(live, p.pos_z.data() + j));
      const __m512d reach = _mm512_add_pd(vr, _mm512_maskz_loadu_pd(live, p.radius.data() + j));
      const __m512d d2 = _mm512_add_pd(_mm512_add_pd(_mm512_mul_pd(dx, dx), _mm512_mul_pd(dy, dy)), _mm512_mul_pd(dz, dz));
      __mmask8 hit = _mm512_mask_cmp_pd_mask(live, d2, _mm512_mul_pd(_mm512_mul_pd(reach, reach), margin), _CMP_LT_OQ);
      if (frozen_i) {
        const __m128i f = _mm_maskz_loadu_epi8(live, p.frozen.data() + j);
        hit = static_cast<__mmask8>(hit & ~_mm_test_epi8_mask(f, f));
      }
      _mm256_mask_compressstoreu_epi32(out + kept, hit, _mm256_add_epi32(lane, _mm256_set1_epi32(static_cast<int>(j))));
      kept += static_cast<std::size_t>(__builtin_popcount(hit));
    }
    return kept;
  }
#endif
  for (; j < end; ++j) {
    const double dx = x - p.pos_x[j], dy = Dim == 3 ? y - p.pos_y[j] : 0.0, dz = z - p.pos_z[j];
    const double reach = reach_i + p.radius[j];
    out[kept] = j;
    kept += (dx * dx + dy * dy + dz * dz < reach * reach * (1.0 + 1e-12)) & !(frozen_i && p.frozen[j]);
  }
  return kept;
}

}  // namespace

namespace {

// A pair is listed when closer than R_i + R_j + skin, and never for two frozen particles.
template <int Dim>
void consider_pair(const ParticleColumns<Dim>& p, const PeriodicBox& box, double skin, ParticleIndex i, ParticleIndex j,
                   std::vector<ParticleIndex>& out) {
  if (p.frozen[i] && p.frozen[j]) return;
  const Vec3 r = box.separation<Dim>(p.pos_x[i], p.pos_y[i], p.pos_z[i], p.pos_x[j], p.pos_y[j], p.pos_z[j]);
  const double reach = p.radius[i] + p.radius[j] + skin;
  if (dot(r, r) < reach * reach) out.push_back(j);
}

// The image shift of a neighbour cell index just outside [0, count) along a periodic axis.
double image_shift(int index, int count, double length) {
  return index < 0 ? -length : (index >= count ? length : 0.0);
}

}  // namespace

// Column order: the 3 x 3 columns around `column`, in (dx, dy) order, with their periodic image
// shifts (the wrap costs integer divisions, so once per column, not per cell). A neighbour
// column before this one holds only j < i.
template <int Dim>
int NeighborList<Dim>::neighbour_columns(std::uint32_t column, const PeriodicBox& box, NeighbourColumn* out) const {
  const std::uint32_t nz = static_cast<std::uint32_t>(grid_.nz());
  int count = 0;
  int cx = 0, cy = 0;
  grid_.column_coord(column, cx, cy);
  for (int dx = -1; dx <= 1; ++dx) {
    const int x = cx + dx;
    const int wrapped_x = x < 0 ? x + grid_.nx() : (x >= grid_.nx() ? x - grid_.nx() : x);
    const double shift_x = image_shift(x, grid_.nx(), box.length_x);
    for (int dy = (Dim == 3 ? -1 : 0); dy <= (Dim == 3 ? 1 : 0); ++dy) {
      const int y = cy + dy;
      const int wrapped_y = y < 0 ? y + grid_.ny() : (y >= grid_.ny() ? y - grid_.ny() : y);
      const double shift_y = Dim == 3 ? image_shift(y, grid_.ny(), box.length_y) : 0.0;
      const std::uint32_t other = grid_.column_rank(wrapped_x, wrapped_y);
      out[count++] = {other * nz, shift_x, shift_y,
                      other < column    ? NeighbourColumn::earlier
                      : other == column ? NeighbourColumn::own
                                        : NeighbourColumn::later};
    }
  }
  return count;
}

template <int Dim>
void NeighborList<Dim>::find_pairs(const ParticleColumns<Dim>& p, const PeriodicBox& box, ContactTable& table) {
  if (!uses_grid_)
    find_all_pairs(p, box, table);
  else if (grid_.slots_in_cell_order())
    find_pairs_in_cell_order(p, box, table);
  else
    find_pairs_by_lookup(p, box, table);
}

// Boxes narrower than three cells (few-particle tests): every pair is a candidate.
template <int Dim>
void NeighborList<Dim>::find_all_pairs(const ParticleColumns<Dim>& p, const PeriodicBox& box, ContactTable& table) {
  const std::size_t n = p.size();
  const int threads = max_threads();
  std::vector<IndexRange> ranges(threads);
  for (int t = 0; t < threads; ++t) ranges[t] = split_range(n, threads, t);
  emit_rows(n, ranges, table, [&](int t, std::vector<ParticleIndex>& out, std::uint32_t* counts) {
    for (std::size_t i = ranges[t].begin; i < ranges[t].end; ++i) {
      const std::size_t before = out.size();
      for (std::size_t j = i + 1; j < n; ++j)
        consider_pair(p, box, settings_.skin, static_cast<ParticleIndex>(i), static_cast<ParticleIndex>(j), out);
      counts[i] = static_cast<std::uint32_t>(out.size() - before);
    }
  });
}

// Fast path (slots sorted by cell, as after every reorder): walk cell by cell, so the neighbour
// cells are found once per cell, and a pair (i < j) is only sought in cells of equal or higher
// rank, since j > i means j's cell does not come before i's along the curve.
template <int Dim>
void NeighborList<Dim>::find_pairs_in_cell_order(const ParticleColumns<Dim>& p, const PeriodicBox& box,
                                                 ContactTable& table) {
  const std::size_t n = p.size();
  const int threads = max_threads();
  const auto& start = grid_.cell_start();
  const std::uint32_t cells = static_cast<std::uint32_t>(grid_.cell_count());
  std::vector<std::uint32_t> first_cell(threads + 1, cells);
  for (int t = 0; t < threads; ++t) {
    const std::size_t b = split_range(n, threads, t).begin;
    first_cell[t] = static_cast<std::uint32_t>(std::lower_bound(start.begin(), start.end() - 1, b) - start.begin());
  }
  std::vector<IndexRange> ranges(threads);
  for (int t = 0; t < threads; ++t) ranges[t] = {start[first_cell[t]], start[first_cell[t + 1]]};
  emit_rows(n, ranges, table, [&](int t, std::vector<ParticleIndex>& out, std::uint32_t* counts) {
    rows_of_cells(p, box, first_cell[t], first_cell[t + 1], out, counts);
  });
}

// Per cell: the slot ranges of the cell itself and of its forward neighbours (slots are sorted by
// cell, so each neighbour cell is one contiguous range), with the periodic image shift of each.
// Each i then tests every range with no minimum-image branch. In column order it also keeps the
// neighbour columns of the column last seen: found once per column, not once per cell.
template <int Dim>
struct NeighborList<Dim>::ForwardRanges {
  struct SlotRange {
    std::uint32_t begin, end;
    double shift_x, shift_y;
  };
  SlotRange range[27];
  int count = 0;
  std::size_t candidates = 0;  // slots in the ranges after the own cell's
  NeighbourColumn columns[9];
  int column_count = 0;
  std::uint32_t current_column;

  explicit ForwardRanges(std::uint32_t no_column) : current_column(no_column) {}
  // The own cell's slots [b, e) first: j from i + 1.
  void start_cell(std::uint32_t b, std::uint32_t e) {
    count = 0;
    candidates = 0;
    range[count++] = {b, e, 0.0, 0.0};
  }
  // Adds the slots [b, e) with the given image shift; a range that continues the last one (not the
  // own cell) merges with it: fewer, fuller vector passes.
  void add(std::uint32_t b, std::uint32_t e, double shift_x, double shift_y) {
    candidates += e - b;
    SlotRange& last = range[count - 1];
    if (count > 1 && last.end == b && last.shift_x == shift_x && last.shift_y == shift_y)
      last.end = e;
    else
      range[count++] = {b, e, shift_x, shift_y};
  }
};

// The rows of the particles in cells [first, end) (slots in cell order), into out and counts.
template <int Dim>
void NeighborList<Dim>::rows_of_cells(const ParticleColumns<Dim>& p, const PeriodicBox& box, std::uint32_t first_cell,
                                      std::uint32_t end_cell, std::vector<ParticleIndex>& out,
                                      std::uint32_t* counts) const {
  const auto& start = grid_.cell_start();
  ForwardRanges near(static_cast<std::uint32_t>(grid_.cell_count()));  // no column seen yet
  const bool column_order = grid_.order() == CellOrder::columns;
  std::size_t used = 0;
  for (std::uint32_t r = first_cell; r < end_cell; ++r) {
    if (start[r] == start[r + 1]) continue;
    near.start_cell(start[r], start[r + 1]);
    if (column_order)
      forward_ranges_by_column(r, box, near);
    else
      forward_ranges_by_rank(r, box, near);
    rows_of_cell(p, r, near, out, used, counts);
  }
  out.resize(used);
}

// Column order: cells z-1..z+1 of a later column are one slot range; of the own column only z+1
// is later.
template <int Dim>
void NeighborList<Dim>::forward_ranges_by_column(std::uint32_t r, const PeriodicBox& box, ForwardRanges& near) const {
  const auto& start = grid_.cell_start();
  const std::uint32_t nz = static_cast<std::uint32_t>(grid_.nz());
  const std::uint32_t column = r / nz, z = r - column * nz;
  if (column != near.current_column) {
    near.current_column = column;
    near.column_count = neighbour_columns(column, box, near.columns);
  }
  for (int k = 0; k < near.column_count; ++k) {
    const NeighbourColumn& nc = near.columns[k];
    if (nc.kind == NeighbourColumn::earlier) continue;
    const std::uint32_t z_lo = nc.kind == NeighbourColumn::own ? z + 1 : (z == 0 ? 0 : z - 1);
    const std::uint32_t z_hi = std::min(z + 1, nz - 1);
    if (z_lo > z_hi) continue;
    const std::uint32_t b = start[nc.first_rank + z_lo], e = start[nc.first_rank + z_hi + 1];
    if (b != e) near.add(b, e, nc.shift_x, nc.shift_y);
  }
}

// Morton and layer order: the 27 cells around, each looked up by rank.
template <int Dim>
void NeighborList<Dim>::forward_ranges_by_rank(std::uint32_t r, const PeriodicBox& box, ForwardRanges& near) const {
  const auto& start = grid_.cell_start();
  const CellCoord c = grid_.coord_of_rank(r);
  for (int dx = -1; dx <= 1; ++dx) {
    const int x = c.x + dx;
    const double shift_x = image_shift(x, grid_.nx(), box.length_x);
    for (int dy = (Dim == 3 ? -1 : 0); dy <= (Dim == 3 ? 1 : 0); ++dy) {
      const int y = c.y + dy;
      const double shift_y = Dim == 3 ? image_shift(y, grid_.ny(), box.length_y) : 0.0;
      for (int dz = -1; dz <= 1; ++dz) {
        const int z = c.z + dz;
        if (z < 0 || z >= grid_.nz()) continue;
        const std::uint32_t q = grid_.rank_of({(x + grid_.nx()) % grid_.nx(), (y + grid_.ny()) % grid_.ny(), z});
        if (q <= r || start[q] == start[q + 1]) continue;  // earlier cells hold only j < i
        near.add(start[q], start[q + 1], shift_x, shift_y);
      }
    }
  }
}

// The rows of cell r's particles, from slot `used` of out on (grown when short; `used` advanced).
template <int Dim>
void NeighborList<Dim>::rows_of_cell(const ParticleColumns<Dim>& p, std::uint32_t r, const ForwardRanges& near,
                                     std::vector<ParticleIndex>& out, std::size_t& used,
                                     std::uint32_t* counts) const {
  const auto& start = grid_.cell_start();
  const std::size_t candidates = near.candidates + (start[r + 1] - start[r]);
  const std::uint32_t own_count = start[r + 1] - start[r];
  if (out.size() < used + own_count * candidates + 8) out.resize(2 * (used + own_count * candidates + 8));
  for (std::uint32_t i = start[r]; i < start[r + 1]; ++i) {
    const std::size_t before = used;
    const double xi = p.pos_x[i], yi = p.pos_y[i], zi = p.pos_z[i], ri = p.radius[i] + settings_.skin;
    const std::uint8_t frozen_i = p.frozen[i];
    for (int k = 0; k < near.count; ++k) {
      const std::uint32_t first = k == 0 ? i + 1 : near.range[k].begin;
      // The relative margin 1e-12 keeps rounding of the image shift from dropping a pair at
      // the very edge of the skin.
      used += keep_close<Dim>(p, first, near.range[k].end, xi - near.range[k].shift_x, yi - near.range[k].shift_y,
                              zi, ri, frozen_i, out.data() + used);
    }
    counts[i] = static_cast<std::uint32_t>(used - before);
  }
}

// General path (slots not in cell order): each particle looks up its own neighbourhood.
template <int Dim>
void NeighborList<Dim>::find_pairs_by_lookup(const ParticleColumns<Dim>& p, const PeriodicBox& box,
                                             ContactTable& table) {
  const std::size_t n = p.size();
  const int threads = max_threads();
  const auto& start = grid_.cell_start();
  const auto& members = grid_.cell_particles();
  // Ranks of the (up to 27) cells around cell c, each periodic image once.
  auto neighbour_ranks = [&](const CellCoord& c, std::uint32_t* out) {
    int count = 0;
    for (int dz = -1; dz <= 1; ++dz) {
      const int z = c.z + dz;
      if (z < 0 || z >= grid_.nz()) continue;
      for (int dy = (Dim == 3 ? -1 : 0); dy <= (Dim == 3 ? 1 : 0); ++dy) {
        const int y = (c.y + dy + grid_.ny()) % grid_.ny();
        for (int dx = -1; dx <= 1; ++dx) out[count++] = grid_.rank_of({(c.x + dx + grid_.nx()) % grid_.nx(), y, z});
      }
    }
    return count;
  };
  std::vector<IndexRange> ranges(threads);
  for (int t = 0; t < threads; ++t) ranges[t] = split_range(n, threads, t);
  emit_rows(n, ranges, table, [&](int t, std::vector<ParticleIndex>& out, std::uint32_t* counts) {
    std::uint32_t near[27];
    for (std::size_t i = ranges[t].begin; i < ranges[t].end; ++i) {
      const std::size_t before = out.size();
      const int count = neighbour_ranks(grid_.cell_of(p.pos_x[i], p.pos_y[i], p.pos_z[i]), near);
      for (int k = 0; k < count; ++k)
        for (std::uint32_t s = start[near[k]]; s < start[near[k] + 1]; ++s)
          if (members[s] > i) consider_pair(p, box, settings_.skin, static_cast<ParticleIndex>(i), members[s], out);
      counts[i] = static_cast<std::uint32_t>(out.size() - before);
    }
  });
}

// Each thread finds the partners of its contiguous range of i; the rows are then laid out in slot
// order, so the table is the same for any thread count.
template <int Dim>
template <class EmitRange>
void NeighborList<Dim>::emit_rows(std::size_t n, const std::vector<IndexRange>& ranges, ContactTable& table,
                                  EmitRange&& emit) {
  const int threads = static_cast<int>(ranges.size());
  table.row_start.assign(n + 1, 0);
  thread_pairs_.resize(threads);
#pragma omp parallel num_threads(threads)
  {
    const int t = thread_id();
    thread_pairs_[t].clear();
    emit(t, thread_pairs_[t], table.row_start.data() + 1);
  }
  for (std::size_t i = 0; i < n; ++i) table.row_start[i + 1] += table.row_start[i];
  const std::size_t pairs = table.row_start[n];
  table.pair_i.resize(pairs);
  table.pair_j.resize(pairs);
  table.history.assign(pairs, ContactTable::k_not_touching);
  // The pair count varies from build to build; do not keep capacity from a larger one.
  for (auto* column : {&table.pair_i, &table.pair_j, &table.history})
    if (column->capacity() > pairs + pairs / 16) column->shrink_to_fit();
#pragma omp parallel num_threads(threads)
  {
    const IndexRange range = ranges[thread_id()];
    std::copy(thread_pairs_[thread_id()].begin(), thread_pairs_[thread_id()].end(),
              table.pair_j.begin() + table.row_start[range.begin]);
    for (std::size_t i = range.begin; i < range.end; ++i)
      std::fill(table.pair_i.begin() + table.row_start[i], table.pair_i.begin() + table.row_start[i + 1],
                static_cast<ParticleIndex>(i));
    // Scratch is released, not kept for the next build: it would double the table's memory.
    std::vector<ParticleIndex>().swap(thread_pairs_[thread_id()]);
  }
}

template <int Dim>
std::size_t NeighborList<Dim>::bytes() const {
  std::size_t scratch = 0;
  for (const auto& v : thread_pairs_) scratch += v.capacity() * sizeof(ParticleIndex);
  return grid_.bytes() + flow_.bytes() + (ref_x_.capacity() + ref_y_.capacity() + ref_z_.capacity()) * sizeof(double) +
         (carry_x_.capacity() + carry_y_.capacity()) * sizeof(float) +
         slot_of_id_.capacity() * sizeof(ParticleIndex) + scratch;
}

template class NeighborList<2>;
template class NeighborList<3>;

}  // namespace dem
