// A deeper layer from a flowing one (scene.stack, with start = "checkpoint"): the state's mobile
// particles placed `copies` times, each copy above the one below it. A deep layer started loose
// spends most of its relaxation compacting and then dilating into flow (the paper's 2D cell at
// 22 degrees: 5e7 steps); stacked copies of a steady flow start dense and moving.
//
// Copy k (0 = the original, on the base) is the original shifted up by k (H + gap), where H is
// the mobile layer's extent (from its lowest particle's bottom, in 3D below the base's top, in
// the rough base's hollows, to its highest one's top) and gap = 0.5 d: each copy's lowest point
// lies exactly gap above the highest point of the one below, so no copy touches another. Copy k
// moves downslope faster by k u_top, where u_top is the mean x velocity of the highest 5 % of the
// mobile particles: each copy's bottom starts at the speed of the surface it lands on. Spins are
// copied. Contact history among a copy's mobile particles is copied with it (u_t as it was); the
// copies' contacts with the base are not, and contacts between copies begin afresh. Copy k's ids
// are the original's plus k (max id + 1).
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <string>
#include <unordered_set>
#include <utility>
#include <vector>

#include "io/memory_budget.hpp"
#include "kernel/contact_table.hpp"
#include "kernel/primitives/periodic_box.hpp"
#include "soa/particle_columns.hpp"
#include "tools/chute/checkpoint.hpp"
#include "tools/chute/chute_config.hpp"
#include "tools/chute/velocity_kick.hpp"

namespace dem {

inline constexpr double k_stack_gap = 0.5;               // d, between a copy's lowest bottom and the top below
inline constexpr double k_stack_surface_fraction = 0.05;  // of the mobile particles: u_top's sample

// The mean x velocity of the highest k_stack_surface_fraction of the mobile particles (by centre).
template <int Dim>
double surface_velocity_x(const ParticleColumns<Dim>& p) {
  std::vector<std::size_t> mobile;
  for (std::size_t i = 0; i < p.size(); ++i)
    if (!p.frozen[i]) mobile.push_back(i);
  if (mobile.empty()) return 0.0;
  const double share = k_stack_surface_fraction * static_cast<double>(mobile.size());
  const std::size_t top = std::max<std::size_t>(1, static_cast<std::size_t>(share));
  std::nth_element(mobile.begin(), mobile.begin() + static_cast<std::ptrdiff_t>(top - 1), mobile.end(),
                   [&](std::size_t a, std::size_t b) { return p.pos_z[a] > p.pos_z[b]; });
  double sum = 0.0;
  for (std::size_t k = 0; k < top; ++k) sum += p.vel_x[mobile[k]];
  return sum / static_cast<double>(top);
}

template <int Dim>
void stack_layer(ParticleColumns<Dim>& p, std::vector<CarriedHistory>& history, int copies) {
  if (copies < 1) throw std::invalid_argument("scene.stack must be at least 1, got " + std::to_string(copies));
  if (copies == 1) return;
  const std::size_t n = p.size();
  double top = std::numeric_limits<double>::lowest(), bottom = std::numeric_limits<double>::max();
  std::uint64_t max_id = 0;
  bool has_base = false;
  std::unordered_set<std::uint64_t> mobile_ids;
  for (std::size_t i = 0; i < n; ++i) {
    max_id = std::max<std::uint64_t>(max_id, p.id[i].value);
    has_base = has_base || p.frozen[i];
    if (p.frozen[i]) continue;
    top = std::max(top, p.pos_z[i] + p.radius[i]);
    bottom = std::min(bottom, p.pos_z[i] - p.radius[i]);
    mobile_ids.insert(p.id[i].value);
  }
  if (!has_base) throw std::invalid_argument("scene.stack: the checkpoint has no frozen base to stack on");
  if (mobile_ids.empty()) throw std::invalid_argument("scene.stack: the checkpoint has no mobile particles");
  // Refused before any copy is made, as a loose scene the machine cannot hold is (io/memory_budget.hpp).
  check_memory_for(static_cast<double>(n) + static_cast<double>(mobile_ids.size()) * (copies - 1),
                   k_simulation_bytes_per_particle, "scene.stack = " + std::to_string(copies));
  const std::uint64_t id_step = max_id + 1;
  constexpr double k_max_id = std::numeric_limits<decltype(ParticleId::value)>::max();
  if (static_cast<double>(id_step) * copies > k_max_id)
    throw std::invalid_argument("scene.stack: " + std::to_string(copies) + " copies would run out of particle ids");
  const double rise = top - bottom + k_stack_gap;
  const double u_top = surface_velocity_x(p);
  const std::size_t original_history = history.size();
  for (int k = 1; k < copies; ++k) {
    for (std::size_t i = 0; i < n; ++i) {
      if (p.frozen[i]) continue;
      p.for_each_column([&](auto& column) {
        const auto value = column[i];  // a copy: the push may move the column
        column.push_back(value);
      });
      const std::size_t c = p.size() - 1;
      p.id[c].value = static_cast<decltype(ParticleId::value)>(p.id[i].value + k * id_step);
      p.pos_z[c] += k * rise;
      p.vel_x[c] += k * u_top;
    }
    for (std::size_t h = 0; h < original_history; ++h) {
      const CarriedHistory& e = history[h];
      if (!mobile_ids.count(e.first.value) || !mobile_ids.count(e.second.value)) continue;
      CarriedHistory copy = e;
      copy.first.value = static_cast<decltype(ParticleId::value)>(e.first.value + k * id_step);
      copy.second.value = static_cast<decltype(ParticleId::value)>(e.second.value + k * id_step);
      history.push_back(copy);
    }
  }
}

// The state a start = "checkpoint" run (and its export) begins from: the checkpoint's particles,
// box and contact history, its mobile layer stacked scene.stack times and its velocities kicked by
// scene.perturb (velocity_kick.hpp). The rest of the
// checkpoint (step, Gear columns, driver state) belongs to the run it came from and is dropped.
template <int Dim>
struct StartingState {
  ParticleColumns<Dim> particles;
  PeriodicBox box;
  std::vector<CarriedHistory> history;
  std::uint64_t source_step = 0;
};

template <int Dim>
StartingState<Dim> read_starting_state(const SceneConfig& scene) {
  CheckpointContents<Dim> saved = read_checkpoint<Dim>(scene.checkpoint);
  StartingState<Dim> start{std::move(saved.particles), saved.box, std::move(saved.resumed.history),
                           saved.resumed.step};
  stack_layer(start.particles, start.history, scene.stack);
  kick_velocities(start.particles, scene.perturb, scene.seed);
  return start;
}

}  // namespace dem
