// The chute driver's guards on a state that the kernel's guards (finite values, overlaps) let pass
// but that no chute flow can reach: a mobile particle below the base (it tunnelled through), far
// above anything the layer can reach, or moving faster than 0.1 d per step (contacts would be
// missed: a touch lasts about 20 steps at the safe dt). Checked on the starting state (a data file,
// a checkpoint) and at every sample; a failure names the particle and the value and ends the run
// as a bad state (exit 3). Units: d = m = g = 1.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <optional>
#include <string>

#include "soa/particle_columns.hpp"
#include "tools/chute/particle_volume.hpp"

namespace dem {

struct StateLimits {
  double base_bottom = -INFINITY;  // a mobile particle's centre below this has passed the base
  double ceiling = INFINITY;       // ... above this is beyond any height the layer can reach
  double max_speed = INFINITY;     // 0.1 d per step
};

// The limits of a chute state: the base's lowest point less 1 d; the base top plus ten times the
// depth of the whole mobile mass packed loosely (phi = 0.3) plus 100 d; 0.1 d / dt.
template <int Dim>
StateLimits chute_state_limits(const ParticleColumns<Dim>& p, double base_area, double dt) {
  StateLimits limits;
  double bottom = INFINITY, top = -INFINITY, volume = 0.0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    const double r = p.radius[i];
    if (p.frozen[i]) {
      bottom = std::min(bottom, p.pos_z[i] - r);
      top = std::max(top, p.pos_z[i] + r);
    } else {
      volume += particle_volume<Dim>(r);
    }
  }
  if (std::isfinite(bottom)) {
    limits.base_bottom = bottom - 1.0;
    limits.ceiling = top + 10.0 * volume / (0.3 * base_area) + 100.0;
  }
  limits.max_speed = 0.1 / dt;
  return limits;
}

// The first mobile particle outside the limits, described; none when all are inside.
template <int Dim>
std::optional<std::string> find_impossible_particle(const ParticleColumns<Dim>& p, const StateLimits& limits) {
  char text[256];
  const double max_speed_sq = limits.max_speed * limits.max_speed;
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (p.frozen[i]) continue;
    const double z = p.pos_z[i];
    const double speed_sq = p.vel_x[i] * p.vel_x[i] + p.vel_y[i] * p.vel_y[i] + p.vel_z[i] * p.vel_z[i];
    if (z < limits.base_bottom)
      std::snprintf(text, sizeof text, "particle id %u at z = %.6g d is below the base (its bottom is at z = %.6g d): it has passed through it",
                    p.id[i].value, z, limits.base_bottom + 1.0);
    else if (z > limits.ceiling)
      std::snprintf(text, sizeof text, "particle id %u at z = %.6g d is above any height the layer can reach (%.6g d)",
                    p.id[i].value, z, limits.ceiling);
    else if (speed_sq > max_speed_sq)
      std::snprintf(text, sizeof text, "particle id %u moves at %.6g sqrt(g d), above %.6g (0.1 d per step): its contacts would be missed",
                    p.id[i].value, std::sqrt(speed_sq), limits.max_speed);
    else if (std::isnan(z) || std::isnan(speed_sq))
      std::snprintf(text, sizeof text, "particle id %u has a non-finite position or velocity", p.id[i].value);
    else
      continue;
    return std::string(text);
  }
  return std::nullopt;
}

}  // namespace dem
