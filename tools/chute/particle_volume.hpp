// The volume of a sphere (Dim 3) or the area of a disk (Dim 2): what the profiles, the layer
// packing and the state guards count a particle as.
#pragma once

#include <numbers>

namespace dem {

template <int Dim>
constexpr double particle_volume(double r) {
  return Dim == 3 ? 4.0 / 3.0 * std::numbers::pi * r * r * r : std::numbers::pi * r * r;
}

}  // namespace dem
