// Pass 1 of the force loop: which listed pairs of a block touch now.
//
// For each pair: minimum-image separation and the test |r12| < R_i + R_j. The touching ones are
// appended (slot in block, r12, |r12|^2) without a branch; a pair that does not touch now loses
// its history handle (so if it touches again it starts from u_t = 0). On AVX-512 machines eight
// pairs go at once (touch_scan_lanes8.hpp), on AVX2 machines four (touch_scan_lanes4.hpp), in 3D
// and 2D, the last group of a block with idle lanes; elsewhere the scalar loop here does the same
// operations in the same order.
//
// Per pair: reads pair_i, pair_j (8 B), positions (48 B, and radii unless all are equal; mostly
// cached after the reorder along the cell order), reads and writes the history handle (8 B).
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "kernel/pair_loop_columns.hpp"
#include "kernel/primitives/periodic_box.hpp"
#include "kernel/touch_scan_lanes4.hpp"
#include "kernel/touch_scan_lanes8.hpp"
#include "kernel/touching_block.hpp"

namespace dem {

template <int Dim, bool ResetHistory, bool Prefetch>
inline void scan_touching_scalar(const PairLoopColumns& in, const PeriodicBox& box,
                                 std::vector<std::uint32_t>& free_handles, std::size_t begin, std::size_t end,
                                 TouchingBlock& out, LeadingEdgePrefetch* edge) {
  const double uniform_diameter = 2.0 * in.uniform_radius;
  std::size_t count = 0;
  for (std::size_t c = begin; c < end; ++c) {
    const ParticleIndex i = in.pair_i[c], j = in.pair_j[c];
    if constexpr (Prefetch) edge->advance(i, j);
    const double dx = PeriodicBox::min_image(in.pos_x[i] - in.pos_x[j], box.length_x);
    const double dy = Dim == 3 ? PeriodicBox::min_image(in.pos_y[i] - in.pos_y[j], box.length_y) : 0.0;
    const double dz = in.pos_z[i] - in.pos_z[j];
    const double d2 = dx * dx + dy * dy + dz * dz;
    const double reach = uniform_diameter > 0.0 ? uniform_diameter : in.radius[i] + in.radius[j];
    const bool hit = d2 < reach * reach;
    out.slot[count] = static_cast<std::uint32_t>(c - begin);
    out.r_x[count] = dx;
    if constexpr (Dim == 3) out.r_y[count] = dy;
    out.r_z[count] = dz;
    out.dist_sq[count] = d2;
    count += hit;
    if constexpr (ResetHistory) {
      if (!hit) {
        if (in.history[c] < 0xfffffffeu) free_handles.push_back(in.history[c]);
        in.history[c] = 0xffffffffu;  // ContactTable::k_not_touching
      }
    }
  }
  out.count = count;
}

// Scans pairs [begin, end) (end - begin <= k_touch_block) into `out`. ResetHistory: drop the
// history handles of pairs not touching, their pool entries onto free_handles (false for the
// setup force call, which must not change state). Prefetch: drive `edge` (force_stage.hpp).
// Where every particle has the same radius (in.uniform_radius > 0, the paper's monodisperse
// scenes) the contact distance is a constant and the two radius reads per pair are skipped.
template <int Dim, bool ResetHistory, bool Prefetch = false>
inline void scan_touching(const PairLoopColumns& in, const PeriodicBox& box, std::vector<std::uint32_t>& free_handles,
                          std::size_t begin, std::size_t end, TouchingBlock& out, LeadingEdgePrefetch* edge = nullptr) {
#if defined(DEM_SIMD_DOUBLE8)
  return scan_touching_lanes8<Dim, ResetHistory, Prefetch>(in, box, free_handles, begin, end, out, edge);
#elif defined(DEM_SIMD_DOUBLE4)
  return scan_touching_lanes4<Dim, ResetHistory, Prefetch>(in, box, free_handles, begin, end, out, edge);
#endif
  scan_touching_scalar<Dim, ResetHistory, Prefetch>(in, box, free_handles, begin, end, out, edge);
}

}  // namespace dem
