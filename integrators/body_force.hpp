// Gravity tilted by the chute angle: F_body = m g (-z cos(theta) + x sin(theta)) (the paper's
// Eq. 7), so the free surface stays normal to z and the flow runs along +x.
#pragma once

#include <cmath>
#include <numbers>
#include <stdexcept>
#include <string>

namespace dem {

struct BodyForce {
  double g_x = 0.0, g_y = 0.0, g_z = 0.0;  // acceleration

  static BodyForce none() { return {}; }

  // theta in degrees, in [0, 90); g > 0 (1 in the paper's units).
  static BodyForce chute(double theta_degrees, double g = 1.0) {
    if (!(theta_degrees >= 0.0 && theta_degrees < 90.0))
      throw std::invalid_argument("chute tilt theta must be in [0, 90) degrees, got " + std::to_string(theta_degrees));
    if (!(g > 0.0 && std::isfinite(g))) throw std::invalid_argument("gravity g must be finite and > 0, got " + std::to_string(g));
    const double theta = theta_degrees * std::numbers::pi / 180.0;
    return {g * std::sin(theta), 0.0, -g * std::cos(theta)};
  }
};

}  // namespace dem
