// A replica of a flowing state (scene.perturb, with start = "checkpoint"): every mobile particle's
// velocity gets a Gaussian kick of rms `rms` per axis of its motion (x and z for disks), drawn
// from scene.seed in id order (Box-Muller on the generator's bits, so the same kicks with every
// standard library), less the kicks' mass-weighted mean, so that the momentum is kept.
// The flow is chaotic: a kick far below its velocity fluctuations sets the run's trajectory apart
// from the source's within a few t_0, so runs kicked with different seeds sample the source's
// steady state independently, for the cost of a decorrelation instead of a loose start's
// relaxation (the study's run-to-run scatter against its block errors).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <numbers>
#include <random>
#include <vector>

#include "scenes/unit_interval.hpp"
#include "soa/particle_columns.hpp"

namespace dem {

// Independent standard normal deviates from a generator's raw bits (Box-Muller, two per draw).
class NormalDeviates {
 public:
  explicit NormalDeviates(std::uint64_t seed) : rng_(seed) {}
  double operator()() {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    const double u = 1.0 - unit_interval(rng_), v = unit_interval(rng_);  // u in (0, 1]: log(u) finite
    const double r = std::sqrt(-2.0 * std::log(u)), angle = 2.0 * std::numbers::pi * v;
    spare_ = r * std::sin(angle);
    has_spare_ = true;
    return r * std::cos(angle);
  }

 private:
  std::mt19937_64 rng_;
  double spare_ = 0.0;
  bool has_spare_ = false;
};

template <int Dim>
void kick_velocities(ParticleColumns<Dim>& p, double rms, std::uint64_t seed) {
  if (!(rms > 0.0)) return;
  std::vector<std::size_t> mobile;  // in id order: the kicks do not depend on the slot order
  for (std::size_t s = 0; s < p.size(); ++s)
    if (!p.frozen[s]) mobile.push_back(s);
  std::sort(mobile.begin(), mobile.end(), [&](std::size_t a, std::size_t b) { return p.id[a].value < p.id[b].value; });
  if (mobile.empty()) return;
  NormalDeviates normal(seed ^ 0x6a09e667f3bcc909ULL);  // a stream apart from the scene builder's
  std::vector<Vec3> kick(mobile.size());
  Vec3 momentum{};
  double mass = 0.0;
  for (std::size_t k = 0; k < mobile.size(); ++k) {
    kick[k].x = rms * normal();
    kick[k].y = Dim == 3 ? rms * normal() : 0.0;
    kick[k].z = rms * normal();
    momentum += p.mass[mobile[k]] * kick[k];
    mass += p.mass[mobile[k]];
  }
  const Vec3 mean = (1.0 / mass) * momentum;
  for (std::size_t k = 0; k < mobile.size(); ++k) {
    const std::size_t s = mobile[k];
    p.vel_x[s] += kick[k].x - mean.x;
    if constexpr (Dim == 3) p.vel_y[s] += kick[k].y - mean.y;
    p.vel_z[s] += kick[k].z - mean.z;
  }
}

}  // namespace dem
