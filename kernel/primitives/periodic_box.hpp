// The simulation cell: periodic in x (and y in 3D), open in z (rough base below, free surface above).
#pragma once

#include <stdexcept>
#include <string>

#include "kernel/primitives/exact_text.hpp"
#include "soa/vec3.hpp"

namespace dem {

struct PeriodicBox {
  double length_x = 0.0;
  double length_y = 0.0;  // unused in 2D

  PeriodicBox() = default;
  PeriodicBox(double lx, double ly) : length_x(lx), length_y(ly) {
    if (!(lx > 0.0)) throw std::invalid_argument("box length_x must be > 0, got " + exact_text(lx));
    if (!(ly > 0.0)) throw std::invalid_argument("box length_y must be > 0, got " + exact_text(ly));
  }

  // Minimum image of one component. Positions are kept in [0, L), so |d| < L and one
  // conditional shift suffices (cheaper than a rounding call in the pair loop).
  static double min_image(double d, double length) {
    if (d > 0.5 * length) return d - length;
    if (d < -0.5 * length) return d + length;
    return d;
  }

  template <int Dim>
  Vec3 separation(double xi, double yi, double zi, double xj, double yj, double zj) const {
    Vec3 r{min_image(xi - xj, length_x), 0.0, zi - zj};
    if constexpr (Dim == 3) r.y = min_image(yi - yj, length_y);
    return r;
  }

  // Brings a coordinate back into [0, L) and counts the crossing.
  static void wrap(double& x, int& image, double length) {
    if (x >= length) {
      x -= length;
      ++image;
    } else if (x < 0.0) {
      x += length;
      --image;
      if (x >= length) x = 0.0;  // -tiny + L rounds to L
    }
  }
};

}  // namespace dem
