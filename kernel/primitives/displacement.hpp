// How far a particle has moved since the last neighbour build, in the lab frame or in the frame
// of the mean flow (flow_profile.hpp): what the rebuild test reads. The integrators' drifts
// return it per slot; the neighbour list owns the reference positions.
#pragma once

#include <cstddef>

#include "kernel/primitives/flow_profile.hpp"
#include "soa/column.hpp"

namespace dem {

// Positions at the last neighbour build, and the flow frame the displacement is measured in
// (inactive: the lab frame).
struct DisplacementReference {
  const Column<double>& x;
  const Column<double>& y;
  const Column<double>& z;
  FlowFrame flow{};
};

// Squared displacement of slot i at (x, y, z) from its reference (rx, ry, rz), in the flow
// frame if InFlowFrame (kernel/primitives/flow_profile.hpp); x*x + z*z first, then y*y. In 2D y and ry are
// not used (the y columns hold zeros; their loads are dead and dropped).
template <int Dim, bool InFlowFrame>
inline double displacement_sq(const FlowFrame& flow, std::size_t i, double x, double y, double z, double rx, double ry,
                              double rz) {
  double dx = x - rx, dy = Dim == 3 ? y - ry : 0.0;
  const double dz = z - rz;
  if constexpr (InFlowFrame) flow.remove_carry(i, dx, dy);
  const double xz = dx * dx + dz * dz;
  return Dim == 3 ? xz + dy * dy : xz;
}

}  // namespace dem
