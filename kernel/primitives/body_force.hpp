// Gravity tilted by the chute angle: F_body = m g (-z cos(theta) + x sin(theta)) (the paper's
// Eq. 7), so the free surface stays normal to z and the flow runs along +x.
#pragma once

#include <cmath>
#include <cstddef>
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

// The force and torque columns of slot i set to what every step starts from, before the contacts
// add theirs: m g on a mobile particle, nothing on a frozen one. Frozen is told by inv_mass = 0
// (a select on a double, where a test of the frozen byte would keep the sweeps from vectorising).
// The one place a force is reset: the force stage's first evaluation and both integrators'
// fused sweeps call it. Disks (Dim = 2) have only x, z and the spin about y: their other columns
// stay zero and are not written, a fifth of a 2D sweep's traffic.
template <int Dim>
[[gnu::always_inline]] inline void reset_to_body_force(double* __restrict fx, double* __restrict fy,
                                                       double* __restrict fz, double* __restrict tx,
                                                       double* __restrict ty, double* __restrict tz, std::size_t i,
                                                       double inv_mass, double mass, const BodyForce& body) {
  const double m = inv_mass > 0.0 ? mass : 0.0;
  fx[i] = m * body.g_x;
  fz[i] = m * body.g_z;
  ty[i] = 0.0;
  if constexpr (Dim == 3) {
    fy[i] = m * body.g_y;
    tx[i] = 0.0;
    tz[i] = 0.0;
  }
}

}  // namespace dem
