// The packing fraction of the layer next to the frozen base and of the bulk, in one state: the
// lift-off signal of the steady-state detector (docs/chute.md). Each mobile particle counts with
// the part of its volume (area in 2D) inside a layer, as in the slice profiles (fraction_between).
//   base layer  [base top, base top + 2 d): the layer that dilates when the flow lifts off;
//   bulk        [base top + 4 d, pile top - 6 d): clear of the base's layering and of the loose
//               surface layer (5-8 d thick, the paper): the summary's margins, measured from the
//               pile top rather than the summary's surface height; at least 2 d thick, else not
//               measured (a thinner pile ends only by the speed bound).
// The pile top is the top of the mobile particles but the highest 1 %, so that the few thrown
// clear of a fast flow do not drag the bulk into the dilute surface; tools/chute_analysis.py's
// layer_packing (the study's base_layer.csv) takes the highest particle, which differs from this
// only when particles fly well above the surface. Units: d = 1; packing fractions are pure numbers.
#pragma once

#include <algorithm>
#include <cstddef>
#include <limits>
#include <vector>

#include "soa/particle_columns.hpp"
#include "tools/chute/particle_volume.hpp"
#include "tools/chute/slice_profiles.hpp"

namespace dem {

struct LayerPacking {
  double base = std::numeric_limits<double>::quiet_NaN();  // NaN: not measured
  double bulk = std::numeric_limits<double>::quiet_NaN();  // NaN: a pile too thin for a bulk
};

inline constexpr double k_base_layer_width = 2.0;  // d
inline constexpr double k_bulk_above_base = 4.0, k_bulk_below_top = 6.0;  // d
inline constexpr double k_min_bulk_thickness = 2.0;  // d: a thinner bulk's mean is mostly noise

// The highest point of the frozen base: max over its particles of z + r (lowest() without a base).
template <int Dim>
double frozen_base_top(const ParticleColumns<Dim>& p) {
  double top = std::numeric_limits<double>::lowest();
  for (std::size_t i = 0; i < p.size(); ++i)
    if (p.frozen[i]) top = std::max(top, p.pos_z[i] + p.radius[i]);
  return top;
}

// `area`: the base's area (3D) or length (2D), as in the slice layout.
template <int Dim>
LayerPacking layer_packing(const ParticleColumns<Dim>& p, double area) {
  const std::size_t n = p.size();
  const double base_top = frozen_base_top(p);
  std::vector<double> tops;
  tops.reserve(n);
  for (std::size_t i = 0; i < n; ++i)
    if (!p.frozen[i]) tops.push_back(p.pos_z[i] + p.radius[i]);
  LayerPacking out;
  if (tops.empty() || base_top == std::numeric_limits<double>::lowest()) return out;
  const auto high = tops.begin() + static_cast<std::ptrdiff_t>((tops.size() - 1) * 99 / 100);
  std::nth_element(tops.begin(), high, tops.end());
  const double pile_top = *high;
  const double base_lo = base_top, base_hi = base_top + k_base_layer_width;
  const double bulk_lo = base_top + k_bulk_above_base, bulk_hi = pile_top - k_bulk_below_top;
  const bool has_bulk = bulk_hi - bulk_lo >= k_min_bulk_thickness;
  double base_volume = 0.0, bulk_volume = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    if (p.frozen[i]) continue;
    const double r = p.radius[i], z = p.pos_z[i];
    const double full = particle_volume<Dim>(r);
    base_volume += full * fraction_between<Dim>(z, r, base_lo, base_hi);
    if (has_bulk) bulk_volume += full * fraction_between<Dim>(z, r, bulk_lo, bulk_hi);
  }
  out.base = base_volume / (area * k_base_layer_width);
  if (has_bulk) out.bulk = bulk_volume / (area * (bulk_hi - bulk_lo));
  return out;
}

}  // namespace dem
