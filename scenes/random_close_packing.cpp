// The jamming protocol of random_close_packing.hpp: a harmonic soft-sphere packing with its own
// Verlet pair list and a FIRE minimiser (Bitzek et al., PRL 97, 170201 (2006), with the
// half-step back-off of FIRE 2.0, Guenole et al., Comput. Mater. Sci. 175, 109584 (2020)).
// Scene generation, not the hot kernel: serial, simple, a few seconds at most for a chute base.
#include "scenes/random_close_packing.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>
#include <stdexcept>
#include <string>

#include "kernel/primitives/exact_text.hpp"
#include "kernel/primitives/periodic_box.hpp"
#include "scenes/unit_interval.hpp"

namespace dem {

namespace {

constexpr double k_sphere_volume = std::numbers::pi / 6.0;  // diameter 1
constexpr double k_start_fraction = 0.55;                   // random centres are quenched from here
constexpr double k_first_step = 0.01;                       // relative change of phi per step
constexpr double k_last_step = 1e-3;                        // resolution of the jamming point
constexpr double k_skin = 0.2;                              // pair list reaches 1 + skin
constexpr double k_min_length = 4.0;                        // >= 3 cells of 1 + skin
// A relaxed energy per sphere below this counts as zero (mean overlap ~ 1e-7 d): unjammed.
constexpr double k_zero_energy = 1e-14;
// A state with energy left whose largest net force is this small next to the mean contact force,
// and whose contact network (rattlers removed) is at least isostatic, is jammed: with purely
// repulsive contacts in a periodic box only a spanning rigid network holds overlaps in balance.
// The isostatic test matters: near phi_J an unjammed state can look balanced to 1e-2 for
// thousands of steps while its energy creeps to zero. A stricter balance alone (1e-3) cost
// 2-4 times the minimiser steps for the same phi_J within its sample-to-sample spread.
constexpr double k_balance = 1e-2;
constexpr std::size_t k_max_minimiser_steps = 200000;
constexpr int k_max_protocol_steps = 400;

double wrapped(double x, double length) {
  if (x >= length) x -= length;
  if (x < 0.0) x += length;
  return x >= length ? 0.0 : x;  // -tiny + L rounds to L
}

// Harmonic soft spheres of diameter 1 in a periodic box, with a half pair list (i < j) of every
// pair closer than 1 + skin, valid until some sphere has moved skin / 2.
class SoftSpheres {
 public:
  SoftSpheres(std::vector<Vec3> centres, double lx, double ly, double lz)
      : centres_(std::move(centres)), length_{lx, ly, lz}, moved_(centres_.size()) {
    rebuild_pairs();
  }

  std::size_t size() const { return centres_.size(); }
  const std::vector<Vec3>& centres() const { return centres_; }
  double length_z() const { return length_[2]; }

  // Affine strain along z by `factor` (the only way the packing fraction changes).
  void scale_z(double factor) {
    length_[2] *= factor;
    for (Vec3& c : centres_) c.z = wrapped(c.z * factor, length_[2]);
    rebuild_pairs();
  }

  void move(std::size_t i, const Vec3& step) {
    Vec3& c = centres_[i];
    c.x = wrapped(c.x + step.x, length_[0]);
    c.y = wrapped(c.y + step.y, length_[1]);
    c.z = wrapped(c.z + step.z, length_[2]);
    moved_[i] += step;
    max_moved_sq_ = std::max(max_moved_sq_, dot(moved_[i], moved_[i]));
  }

  // Forces -dU/dx into `force` (overwritten); returns U, and the touching pair count in `contacts`.
  // Reads two centres and writes two forces per listed pair: ~100 bytes and ~30 flops.
  double forces(std::vector<Vec3>& force, std::size_t& contacts) {
    if (4.0 * max_moved_sq_ > k_skin * k_skin) rebuild_pairs();
    std::fill(force.begin(), force.end(), Vec3{});
    double energy = 0.0;
    contacts = 0;
    for (std::size_t c = 0; c < pair_i_.size(); ++c) {
      const std::uint32_t i = pair_i_[c], j = pair_j_[c];
      const Vec3 r = separation(centres_[i], centres_[j]);
      const double r_sq = dot(r, r);
      if (r_sq >= 1.0 || r_sq == 0.0) continue;  // coincident centres: no direction; they part next step
      const double distance = std::sqrt(r_sq);
      const double overlap = 1.0 - distance;
      const Vec3 f = (overlap / distance) * r;  // |f| = overlap: unit stiffness
      force[i] += f;
      force[j] -= f;
      energy += 0.5 * overlap * overlap;
      ++contacts;
    }
    return energy;
  }

  // True when the touching pairs, rattlers (fewer than 4 contacts) stripped off one by one, are at
  // least isostatic: N_c >= 3 (N' - 1) + 1 for the N' spheres left in a fixed periodic box.
  bool isostatic() const {
    std::vector<int> degree(size(), 0);
    std::vector<std::uint32_t> touch_i, touch_j;
    for (std::size_t c = 0; c < pair_i_.size(); ++c) {
      const Vec3 r = separation(centres_[pair_i_[c]], centres_[pair_j_[c]]);
      if (dot(r, r) >= 1.0) continue;
      touch_i.push_back(pair_i_[c]);
      touch_j.push_back(pair_j_[c]);
      ++degree[pair_i_[c]];
      ++degree[pair_j_[c]];
    }
    std::vector<std::uint8_t> rattler(size(), 0), counted(touch_i.size(), 1);
    std::size_t contacts = touch_i.size(), kept = size();
    for (bool stripped = true; stripped;) {
      stripped = false;
      for (std::size_t i = 0; i < size(); ++i)
        if (!rattler[i] && degree[i] < 4) {
          rattler[i] = 1;
          --kept;
          stripped = true;
        }
      for (std::size_t c = 0; c < touch_i.size(); ++c)
        if (counted[c] && (rattler[touch_i[c]] || rattler[touch_j[c]])) {
          counted[c] = 0;
          --degree[touch_i[c]];
          --degree[touch_j[c]];
          --contacts;
        }
    }
    return kept > 0 && contacts >= 3 * (kept - 1) + 1;
  }

  double max_overlap() const {
    double worst = 0.0;
    for (std::size_t c = 0; c < pair_i_.size(); ++c) {
      const Vec3 r = separation(centres_[pair_i_[c]], centres_[pair_j_[c]]);
      worst = std::max(worst, 1.0 - std::sqrt(dot(r, r)));
    }
    return worst;
  }

 private:
  Vec3 separation(const Vec3& a, const Vec3& b) const {
    return {PeriodicBox::min_image(a.x - b.x, length_[0]), PeriodicBox::min_image(a.y - b.y, length_[1]),
            PeriodicBox::min_image(a.z - b.z, length_[2])};
  }

  // Cell list by count, prefix sum and fill; each sphere looks at the 27 cells around its own
  // (every box side holds at least three cells, so no cell is visited twice).
  void rebuild_pairs() {
    const double reach = 1.0 + k_skin;
    int cells[3];
    for (int a = 0; a < 3; ++a) cells[a] = static_cast<int>(length_[a] / reach);
    const auto cell_index = [&](const Vec3& c) {
      const double x[3] = {c.x, c.y, c.z};
      int k = 0;
      for (int a = 0; a < 3; ++a) k = k * cells[a] + std::min(cells[a] - 1, static_cast<int>(x[a] / length_[a] * cells[a]));
      return k;
    };
    const std::size_t cell_count = static_cast<std::size_t>(cells[0]) * cells[1] * cells[2];
    std::vector<std::uint32_t> start(cell_count + 1, 0), members(size());
    std::vector<int> cell_of(size());
    for (std::size_t i = 0; i < size(); ++i) ++start[(cell_of[i] = cell_index(centres_[i])) + 1];
    for (std::size_t k = 0; k < cell_count; ++k) start[k + 1] += start[k];
    std::vector<std::uint32_t> fill(start.begin(), start.end() - 1);
    for (std::size_t i = 0; i < size(); ++i) members[fill[cell_of[i]]++] = static_cast<std::uint32_t>(i);

    pair_i_.clear();
    pair_j_.clear();
    for (std::size_t i = 0; i < size(); ++i) {
      const int k = cell_of[i];
      const int home[3] = {k / (cells[1] * cells[2]), (k / cells[2]) % cells[1], k % cells[2]};
      for (int dx = -1; dx <= 1; ++dx)
        for (int dy = -1; dy <= 1; ++dy)
          for (int dz = -1; dz <= 1; ++dz) {
            const int nx = (home[0] + dx + cells[0]) % cells[0], ny = (home[1] + dy + cells[1]) % cells[1],
                      nz = (home[2] + dz + cells[2]) % cells[2];
            const int n = (nx * cells[1] + ny) * cells[2] + nz;
            for (std::uint32_t s = start[n]; s < start[n + 1]; ++s) {
              const std::uint32_t j = members[s];
              if (j <= i) continue;
              const Vec3 r = separation(centres_[i], centres_[j]);
              if (dot(r, r) < reach * reach) {
                pair_i_.push_back(static_cast<std::uint32_t>(i));
                pair_j_.push_back(j);
              }
            }
          }
    }
    std::fill(moved_.begin(), moved_.end(), Vec3{});
    max_moved_sq_ = 0.0;
  }

  std::vector<Vec3> centres_;
  double length_[3];
  std::vector<std::uint32_t> pair_i_, pair_j_;
  std::vector<Vec3> moved_;  // displacement since the last pair list build
  double max_moved_sq_ = 0.0;
};

struct Relaxed {
  bool jammed = false;
  double energy = 0.0;
  std::size_t steps = 0;
};

// FIRE: damped dynamics (unit masses) whose velocity is turned towards the force, with a time
// step that grows while the power F.v stays positive; on an uphill step it backs off half a step,
// stops, and shrinks the time step. Stops at zero energy (unjammed) or at force balance with
// energy left on an isostatic network (jammed). dt_max = 0.5 sits just under the stability limit
// of the stiffest mode (omega^2 <= 2 z_max with unit springs and masses); 0.2 took about twice
// the steps.
Relaxed relax(SoftSpheres& spheres) {
  constexpr double dt_start = 0.05, dt_max = 0.5, dt_min = 1e-3;
  constexpr double grow = 1.1, shrink = 0.5, alpha_start = 0.1, alpha_decay = 0.99;
  constexpr int delay = 5;
  const std::size_t n = spheres.size();
  std::vector<Vec3> force(n), velocity(n);
  double dt = dt_start, alpha = alpha_start;
  int uphill_free = 0;
  std::size_t contacts = 0;
  double energy = spheres.forces(force, contacts);
  for (std::size_t step = 0;; ++step) {
    double max_force_sq = 0.0, force_sq = 0.0, power = 0.0;
    for (std::size_t i = 0; i < n; ++i) {
      max_force_sq = std::max(max_force_sq, dot(force[i], force[i]));
      force_sq += dot(force[i], force[i]);
      power += dot(force[i], velocity[i]);
    }
    if (energy < k_zero_energy * static_cast<double>(n)) return {false, energy, step};
    const double mean_contact_force = std::sqrt(2.0 * energy / static_cast<double>(std::max<std::size_t>(contacts, 1)));
    const bool balanced = max_force_sq < k_balance * k_balance * mean_contact_force * mean_contact_force;
    if ((balanced || step == k_max_minimiser_steps) && spheres.isostatic()) return {true, energy, step};
    if (step == k_max_minimiser_steps) return {false, energy, step};

    if (power > 0.0) {
      if (++uphill_free > delay) {
        dt = std::min(dt * grow, dt_max);
        alpha *= alpha_decay;
      }
    } else {
      uphill_free = 0;
      for (std::size_t i = 0; i < n; ++i) {
        spheres.move(i, -0.5 * dt * velocity[i]);
        velocity[i] = Vec3{};
      }
      dt = std::max(dt * shrink, dt_min);
      alpha = alpha_start;
    }
    // Semi-implicit Euler with FIRE's mixing, v <- (1 - alpha) v + alpha |v| F / |F|, after the kick.
    double velocity_sq = 0.0;
    for (std::size_t i = 0; i < n; ++i) {
      velocity[i] += dt * force[i];
      velocity_sq += dot(velocity[i], velocity[i]);
    }
    const double mix = force_sq > 0.0 ? alpha * std::sqrt(velocity_sq / force_sq) : 0.0;
    for (std::size_t i = 0; i < n; ++i) {
      velocity[i] = (1.0 - alpha) * velocity[i] + mix * force[i];
      spheres.move(i, dt * velocity[i]);
    }
    energy = spheres.forces(force, contacts);
  }
}

// The protocol stays below phi ~ 0.66, so this many spheres keep L_z >= 4 d throughout.
std::size_t fewest_spheres(double length_x, double length_y) {
  return static_cast<std::size_t>(std::ceil(0.66 * length_x * length_y * k_min_length / k_sphere_volume));
}

}  // namespace

std::size_t random_close_packing_count(double length_x, double length_y, double height) {
  const double wanted = std::round(0.64 * length_x * length_y * height / k_sphere_volume);
  return std::max(fewest_spheres(length_x, length_y), static_cast<std::size_t>(std::max(wanted, 0.0)));
}

RandomClosePacking make_random_close_packing(const RandomClosePackingSpec& spec) {
  if (!(spec.length_x >= k_min_length))
    throw std::invalid_argument("random close packing: length_x = " + exact_text(spec.length_x) +
                                " is below the 4 d the packing's cell list needs");
  if (!(spec.length_y >= k_min_length))
    throw std::invalid_argument("random close packing: length_y = " + exact_text(spec.length_y) +
                                " is below the 4 d the packing's cell list needs");
  const double area = spec.length_x * spec.length_y;
  const double volume = static_cast<double>(spec.count) * k_sphere_volume;
  const std::size_t fewest = fewest_spheres(spec.length_x, spec.length_y);
  if (spec.count < fewest)
    throw std::invalid_argument("random close packing: count = " + std::to_string(spec.count) +
                                " is too few for a packing 4 d tall on " + exact_text(spec.length_x) + " x " +
                                exact_text(spec.length_y) + " (need >= " + std::to_string(fewest) + ")");

  std::mt19937_64 rng(spec.seed);
  const double start_height = volume / (k_start_fraction * area);
  std::vector<Vec3> centres(spec.count);
  for (Vec3& c : centres) {
    c.x = unit_interval(rng) * spec.length_x;
    c.y = unit_interval(rng) * spec.length_y;
    c.z = unit_interval(rng) * start_height;
  }
  SoftSpheres spheres(std::move(centres), spec.length_x, spec.length_y, start_height);

  std::size_t steps = 0;
  Relaxed state = relax(spheres);
  steps += state.steps;
  double step = k_first_step;
  for (int protocol = 0; !(state.jammed && step < k_last_step); ++protocol) {
    if (protocol == k_max_protocol_steps)
      throw std::runtime_error("random close packing: the jamming protocol did not converge (seed " +
                               std::to_string(spec.seed) + ")");
    const bool was_jammed = state.jammed;
    spheres.scale_z(was_jammed ? 1.0 + step : 1.0 / (1.0 + step));
    state = relax(spheres);
    steps += state.steps;
    if (state.jammed != was_jammed) step *= 0.5;
  }

  RandomClosePacking packing;
  packing.centres = spheres.centres();
  packing.length_x = spec.length_x;
  packing.length_y = spec.length_y;
  packing.length_z = spheres.length_z();
  packing.packing_fraction = volume / (area * packing.length_z);
  packing.max_overlap = spheres.max_overlap();
  packing.energy_per_sphere = state.energy / static_cast<double>(spec.count);
  packing.minimiser_steps = steps;
  return packing;
}

}  // namespace dem
