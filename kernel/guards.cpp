#include "kernel/guards.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <utility>
#include <vector>

#include "kernel/primitives/thread_range.hpp"

namespace dem {
namespace {

// What the report can say of the state before the fault: how it was at the last check that
// passed, or, when none has (last_good = 0), only that. The periodic checks run every
// check_every steps; the starting state (step 0, or the step a run resumes from) is checked only
// when the caller asks (Simulation::check_guards before the first step), and a fault found then
// is in the starting state itself.
std::string since_last_check(const char* state, std::uint64_t step, std::uint64_t last_good) {
  if (step == last_good) return " (in the state the run starts from)";
  if (last_good == 0) return " (no periodic check had passed since step 0)";
  return std::string(" (") + state + " at the check of step " + std::to_string(last_good) + ")";
}

}  // namespace

template <int Dim>
void check_finite(const ParticleColumns<Dim>& p, std::uint64_t step, std::uint64_t last_good, bool before_build) {
  // A sum of the state is finite iff every term is (Inf - Inf is NaN): one branch-free pass, and
  // a second, per column, only to name the culprit.
  const std::size_t n = p.size();
  bool all_finite = true;
#pragma omp parallel for schedule(static) reduction(&& : all_finite) if (n >= k_parallel_sweep_min)
  for (std::size_t i = 0; i < n; ++i) {
    const double sum = p.pos_x[i] + p.pos_y[i] + p.pos_z[i] + p.vel_x[i] + p.vel_y[i] + p.vel_z[i] + p.omega_x[i] +
                       p.omega_y[i] + p.omega_z[i];
    all_finite = all_finite && sum - sum == 0.0;
  }
  if (all_finite) return;
  const std::pair<const char*, const Column<double>*> columns[] = {
      {"pos_x", &p.pos_x},     {"pos_y", &p.pos_y},     {"pos_z", &p.pos_z},     {"vel_x", &p.vel_x},
      {"vel_y", &p.vel_y},     {"vel_z", &p.vel_z},     {"omega_x", &p.omega_x}, {"omega_y", &p.omega_y},
      {"omega_z", &p.omega_z}};
  for (std::size_t i = 0; i < n; ++i)
    for (const auto& [name, column] : columns) {
      const double v = (*column)[i];
      if (std::isfinite(v)) continue;
      FaultReport r;
      r.kind = FaultReport::Kind::not_finite;
      r.step = step;
      r.last_good = last_good;
      r.first = r.second = p.id[i];
      r.value = v;
      std::ostringstream msg;
      msg << "non-finite " << name << " = " << v << " of particle id " << p.id[i].value << " at step " << r.step
          << (before_build ? ", before its neighbour build" : "") << since_last_check("all finite", step, last_good);
      throw SimulationFault(r, msg.str());
    }
}

template <int Dim>
LargestOverlap largest_overlap(const ParticleColumns<Dim>& p, const ContactTable& table, const PeriodicBox& box) {
  // Per pair: 2 slots, 2 positions and radii (64 B), one sqrt.
  const int threads = max_threads();
  std::vector<LargestOverlap> per_thread(static_cast<std::size_t>(threads));
#pragma omp parallel num_threads(threads) if (table.size() >= k_parallel_sweep_min)
  {
    const int t = thread_id();
    const IndexRange range = split_range(table.size(), team_size(), t, 1);
    LargestOverlap best;
    for (std::size_t c = range.begin; c < range.end; ++c) {
      const ParticleIndex i = table.pair_i[c], j = table.pair_j[c];
      const Vec3 r = box.template separation<Dim>(p.pos_x[i], p.pos_y[i], p.pos_z[i], p.pos_x[j], p.pos_y[j], p.pos_z[j]);
      const double reach = p.radius[i] + p.radius[j];
      const double depth = reach - std::sqrt(dot(r, r));
      const double fraction = depth / reach;
      if (fraction > best.fraction) best = {fraction, i, j, best.depth};
      best.depth = std::max(best.depth, depth);
    }
    per_thread[t] = best;
  }
  LargestOverlap best;
  for (const LargestOverlap& o : per_thread) {
    if (o.fraction > best.fraction) best = {o.fraction, o.i, o.j, best.depth};
    best.depth = std::max(best.depth, o.depth);
  }
  return best;
}

template <int Dim>
void check_overlap(const ParticleColumns<Dim>& p, const ContactTable& table, const PeriodicBox& box, double limit,
                   std::uint64_t step, std::uint64_t last_good) {
  const LargestOverlap o = largest_overlap(p, table, box);
  if (!(o.fraction > limit)) return;
  FaultReport r;
  r.kind = FaultReport::Kind::overlap;
  r.step = step;
  r.last_good = last_good;
  r.first = p.id[o.i];
  r.second = p.id[o.j];
  r.value = o.fraction;
  std::ostringstream msg;
  msg << "overlap " << o.fraction << " of the contact diameter between particle ids " << r.first.value << " and "
      << r.second.value << " at step " << step << " exceeds the guard's limit " << limit
      << since_last_check("all below it", step, last_good);
  throw SimulationFault(r, msg.str());
}

template LargestOverlap largest_overlap(const ParticleColumns<2>&, const ContactTable&, const PeriodicBox&);
template LargestOverlap largest_overlap(const ParticleColumns<3>&, const ContactTable&, const PeriodicBox&);
template void check_finite(const ParticleColumns<2>&, std::uint64_t, std::uint64_t, bool);
template void check_finite(const ParticleColumns<3>&, std::uint64_t, std::uint64_t, bool);
template void check_overlap(const ParticleColumns<2>&, const ContactTable&, const PeriodicBox&, double, std::uint64_t,
                            std::uint64_t);
template void check_overlap(const ParticleColumns<3>&, const ContactTable&, const PeriodicBox&, double, std::uint64_t,
                            std::uint64_t);

}  // namespace dem
