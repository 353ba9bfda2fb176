// The quick-start main job: a small 3D chute (paper cell, 3d-hertz, 24 degrees) from a loose
// start, run for a fixed number of steps on all cores, with a readable summary.
//   chute_demo [steps] [flowing particles]
#include <algorithm>
#include <chrono>
#include <vector>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <string>

#include "kernel/energy.hpp"
#include "kernel/simulation.hpp"
#include "kernel/thread_range.hpp"
#include "tools/chute_scene.hpp"

namespace {

long parse_positive(const char* text, const char* what) {
  char* end = nullptr;
  const long v = std::strtol(text, &end, 10);
  if (end == text || *end != '\0' || v <= 0) {
    std::fprintf(stderr, "chute_demo: %s must be a positive integer, got '%s'\n", what, text);
    std::exit(2);
  }
  return v;
}

// A quick look at the flow (the chute driver's profiles do this properly, with error bars):
// bulk packing fraction between 4 d above the base and 6 d below the surface, surface velocity
// (mobile particles in the top 2 d), and the mass flux per unit width.
void print_flow_summary(const dem::Simulation<3>& sim, const dem::ChuteSceneSpec& spec) {
  const auto& p = sim.particles();
  std::vector<double> heights;
  double base = 0.0, flux = 0.0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (p.frozen[i]) {
      base = std::max(base, p.pos_z[i]);
    } else {
      heights.push_back(p.pos_z[i]);
      flux += p.mass[i] * p.vel_x[i];
    }
  }
  std::sort(heights.begin(), heights.end());
  const double surface = heights[heights.size() * 99 / 100];
  const double bulk_low = base + 4.0, bulk_high = surface - 6.0;
  std::size_t in_bulk = 0;
  double surface_vx = 0.0;
  std::size_t at_surface = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (p.frozen[i]) continue;
    in_bulk += p.pos_z[i] >= bulk_low && p.pos_z[i] < bulk_high;
    if (p.pos_z[i] >= surface - 2.0) {
      surface_vx += p.vel_x[i];
      ++at_surface;
    }
  }
  const double area = spec.length_x * spec.length_y;
  const double phi = bulk_high > bulk_low ? static_cast<double>(in_bulk) * (3.14159265358979 / 6.0) /
                                                (area * (bulk_high - bulk_low))
                                          : 0.0;
  std::printf("summary at t = %.1f t_0: surface at z = %.1f d (base top %.2f d), bulk packing fraction %.3f, "
              "surface v_x = %.3f sqrt(g d), mass flux %.3f m/(d t_0) per unit width\n",
              sim.time(), surface, base, phi, at_surface ? surface_vx / static_cast<double>(at_surface) : 0.0,
              flux / spec.length_y / spec.length_x);
}

}  // namespace

int main(int argc, char** argv) try {
  using namespace dem;
  if (argc > 3) {
    std::fprintf(stderr, "usage: chute_demo [steps] [flowing particles]\n");
    return 2;
  }
  const long steps = argc > 1 ? parse_positive(argv[1], "steps") : 200000;
  ChuteSceneSpec spec;
  if (argc > 2) spec.flowing = static_cast<std::size_t>(parse_positive(argv[2], "flowing particles"));
  SimulationSettings s;
  s.contact = contact_preset("3d-hertz");
  s.body_force = BodyForce::chute(24.0);
  s.dt = 1e-4;
  Simulation<3> sim(make_chute_scene<3>(spec), PeriodicBox(spec.length_x, spec.length_y), s);
  std::printf("3D chute: %zu particles (%zu flowing), box %.1f x %.1f d, tilt 24 deg, %s, dt %.0e, %d threads\n",
              sim.particles().size(), spec.flowing, spec.length_x, spec.length_y, s.contact.describe().c_str(), s.dt,
              max_threads());
  std::printf("%10s %10s %14s %14s %10s\n", "step", "time", "KE/N", "<v_x>", "contacts");
  const long report_every = steps / 10 > 0 ? steps / 10 : 1;
  const auto start = std::chrono::steady_clock::now();
  for (long done = 0; done < steps;) {
    const long chunk = std::min(report_every, steps - done);
    sim.run(static_cast<std::uint64_t>(chunk));
    done += chunk;
    const auto& p = sim.particles();
    double vx = 0.0;
    for (std::size_t i = 0; i < p.size(); ++i)
      if (!p.frozen[i]) vx += p.vel_x[i];
    const std::size_t touching = sim.contacts().touching_count();
    const double flowing = static_cast<double>(spec.flowing);
    std::printf("%10ld %10.2f %14.6g %14.6g %10zu\n", done, sim.time(), kinetic_energy(p).total() / flowing, vx / flowing,
                touching);
  }
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  print_flow_summary(sim, spec);
  const double n = static_cast<double>(sim.particles().size()), steps_done = static_cast<double>(steps);
  std::printf("done: %ld steps in %.2f s = %.0f steps/s, %.3g M atom-steps/s, %zu neighbour builds, %.0f bytes/particle\n",
              steps, seconds, steps_done / seconds, steps_done * n / seconds / 1e6, sim.neighbors().builds(),
              static_cast<double>(sim.bytes()) / n);
  return 0;
} catch (const std::exception& e) {
  std::fprintf(stderr, "chute_demo: %s\n", e.what());
  return 1;
}
