// The two parts of the slice stress (tools/chute/slice_profiles.hpp), each against a state whose
// stress is known without the stress code, in 3D and in 2D (where a slice's "volume" is L_x times
// its width):
//   - kinetic: a gas of given velocities, each particle inside one slice, with a mean flow that
//     differs from slice to slice: sigma_ab = sum m (v_a - <v_a>)(v_b - <v_b>) / V per slice;
//   - contact: columns of spheres (disks) at rest on a frozen base under gravity tilted by theta,
//     rotation locked so that static friction carries the tilt: in a slice between two layers'
//     centres, statics alone gives sigma_zz = cos(theta) M / A and sigma_xz = sin(theta) M / A,
//     M the mass above the slice and A the base area (length in 2D).
// Units: d = m = g = 1.
#include <doctest/doctest.h>

#include <cmath>
#include <numbers>
#include <random>

#include "kernel/simulation.hpp"
#include "tests/support/thread_count.hpp"
#include "tools/chute/slice_profiles.hpp"

using namespace dem;

namespace {

template <int Dim>
double area_of(const PeriodicBox& box) {
  return Dim == 3 ? box.length_x * box.length_y : box.length_x;
}

}  // namespace

TEST_CASE_TEMPLATE("the kinetic stress of a gas with given velocities and a sheared mean flow", T,
                   std::integral_constant<int, 2>, std::integral_constant<int, 3>) {
  // Particles on a lattice of spacing 1.5 (no contacts), slices of width 1.5 centred on the
  // layers, so each particle lies inside one slice. Velocities: a mean flow 0.7 z along x and
  // -0.2 z along z, plus random fluctuations of unit variance scale; the expected stress of a
  // slice is the covariance of its own particles' velocities about their own mean, times their
  // mass, over the slice's volume, summed here directly.
  constexpr int dim = T::value;
  const int n = 5;
  const double a = 1.5;
  std::mt19937_64 rng(5);
  std::normal_distribution<double> noise(0.0, 1.0);
  ParticleColumns<dim> p;
  std::uint32_t id = 0;
  for (int iz = 0; iz < n; ++iz)
    for (int iy = 0; iy < (dim == 3 ? n : 1); ++iy)
      for (int ix = 0; ix < n; ++ix) {
        const double z = (iz + 0.5) * a, mass = 1.0 + 0.25 * ((ix + iy) % 3);
        const ParticleIndex s = p.add(ParticleId{id++}, (ix + 0.5) * a, (iy + 0.5) * a, z, 1.0, mass);
        p.vel_x[s] = 0.7 * z + noise(rng);
        p.vel_z[s] = -0.2 * z + 0.5 * noise(rng);
        if constexpr (dim == 3) p.vel_y[s] = 0.3 * noise(rng);
      }
  const PeriodicBox box(n * a, n * a);
  SliceLayout layout;
  layout.z_min = 0.0;
  layout.width = a;
  layout.count = static_cast<std::size_t>(n);
  layout.area = area_of<dim>(box);
  SliceAverager avg(layout, 2, 1);
  visit_contact_law(contact_preset("3d-hertz"), [&](const auto& law) {
    avg.sample(p, box, ContactTable{}, law);
    avg.sample(p, box, ContactTable{}, law);
  });
  const Profiles profiles = avg.result();
  double worst = 0.0;
  for (int s = 0; s < n; ++s) {
    double mass = 0.0, mx = 0.0, my = 0.0, mz = 0.0;
    for (std::size_t i = 0; i < p.size(); ++i)
      if (std::floor(p.pos_z[i] / a) == s) {
        mass += p.mass[i];
        mx += p.mass[i] * p.vel_x[i];
        my += p.mass[i] * p.vel_y[i];
        mz += p.mass[i] * p.vel_z[i];
      }
    const double ux = mx / mass, uy = my / mass, uz = mz / mass;
    double xx = 0.0, yy = 0.0, zz = 0.0, xz = 0.0;
    for (std::size_t i = 0; i < p.size(); ++i)
      if (std::floor(p.pos_z[i] / a) == s) {
        const double dx = p.vel_x[i] - ux, dy = p.vel_y[i] - uy, dz = p.vel_z[i] - uz;
        xx += p.mass[i] * dx * dx;
        yy += p.mass[i] * dy * dy;
        zz += p.mass[i] * dz * dz;
        xz += p.mass[i] * dx * dz;
      }
    const double volume = layout.area * a;
    const std::size_t k = static_cast<std::size_t>(s);
    // sigma_xz is the shear stress on the material below, the negative of the tensor's xz.
    const double expected[] = {xx / volume, yy / volume, zz / volume, -xz / volume, zz / volume};
    const char* names[] = {"sigma_xx", "sigma_yy", "sigma_zz", "sigma_xz", "sigma_zz_kinetic"};
    for (int c = 0; c < 5; ++c) {
      const double measured = profiles.column(names[c]).mean[k];
      worst = std::max(worst, std::fabs(measured - expected[c]) / (xx / volume));
      CHECK(measured == doctest::Approx(expected[c]).epsilon(1e-12).scale(xx / volume));
    }
  }
  MESSAGE("dim " << dim << ": largest difference from the direct sums " << worst << " of sigma_xx");
}

namespace {

struct ColumnStress {
  double worst_zz = 0.0, worst_xz = 0.0;  // relative to the expected value
  double largest_speed = 0.0;
  double kinetic = 0.0;  // largest |sigma_zz_kinetic| over the slices
  std::size_t checked = 0;
};

// Columns of `layers` unit spheres (disks) on a frozen base sphere each, columns 1.1 d apart (so
// they never touch), settled at tilt theta with rotation locked, then one sample of the stress.
// One thread: 32 000 steps of 63 particles would be dominated by fork-join time.
template <int Dim>
ColumnStress settled_column_stress(double theta_degrees, int layers) {
  const dem::test::ScopedThreadCount one_thread(1);
  const int columns = 3;
  const double spacing = 1.1;
  ParticleColumns<Dim> p;
  std::uint32_t id = 0;
  for (int iy = 0; iy < (Dim == 3 ? columns : 1); ++iy)
    for (int ix = 0; ix < columns; ++ix)
      for (int k = 0; k <= layers; ++k) {
        const ParticleIndex s = p.add(ParticleId{id++}, (ix + 0.5) * spacing, (iy + 0.5) * spacing, 0.5 + k, 1.0, 1.0);
        if (k == 0) p.freeze(s);
        p.inv_inertia[s] = 0.0;  // no rolling: the tangential springs carry the tilt
      }
  SimulationSettings settings;
  settings.contact = contact_preset("3d-linear");
  settings.contact.damping_t = settings.contact.damping_n;
  settings.body_force = BodyForce::chute(theta_degrees);
  const PeriodicBox box(columns * spacing, columns * spacing);
  Simulation<Dim> sim(std::move(p), box, settings);
  // Settle: the plain law plus a background viscous damping at 50 / t_0 (velocities scaled
  // between steps; the contact law is untouched), then the law alone.
  for (int step = 0; step < 30000; ++step) {
    auto& q = sim.particles();
    for (auto* v : {&q.vel_x, &q.vel_y, &q.vel_z}) for (double& x : *v) x *= 1.0 - 50.0 * settings.dt;
    sim.run(1);
  }
  sim.run(2000);
  ColumnStress out;
  const auto& q = sim.particles();
  for (std::size_t i = 0; i < q.size(); ++i)
    out.largest_speed = std::max(out.largest_speed, std::hypot(q.vel_x[i], q.vel_y[i], q.vel_z[i]));
  SliceLayout layout;
  layout.z_min = 0.0;
  layout.width = 0.1;
  layout.count = static_cast<std::size_t>((layers + 2) / layout.width);
  layout.area = area_of<Dim>(box);
  SliceAverager avg(layout, 2, 1);
  visit_contact_law(settings.contact, [&](const auto& law) {
    avg.sample(q, box, sim.contacts(), law);
    avg.sample(q, box, sim.contacts(), law);
  });
  const Profiles profiles = avg.result();
  // Layer heights (the same in every column) and the expected stress between them.
  std::vector<double> centre(static_cast<std::size_t>(layers) + 1, 0.0);
  for (std::size_t i = 0; i < q.size(); ++i) centre[static_cast<std::size_t>(std::lround(q.pos_z[i] - 0.5))] = q.pos_z[i];
  const double theta = theta_degrees * std::numbers::pi / 180.0;
  const double per_column_area = layout.area / (Dim == 3 ? columns * columns : columns);
  for (std::size_t s = 0; s < layout.count; ++s) {
    const double lo = layout.z_min + static_cast<double>(s) * layout.width, hi = lo + layout.width;
    out.kinetic = std::max(out.kinetic, std::fabs(profiles.column("sigma_zz_kinetic").mean[s]));
    for (int k = 0; k < layers; ++k) {
      if (lo < centre[k] || hi > centre[k + 1]) continue;
      const double mass_above = layers - k;  // spheres k + 1 .. layers of one column
      const double zz = std::cos(theta) * mass_above / per_column_area, xz = std::sin(theta) * mass_above / per_column_area;
      out.worst_zz = std::max(out.worst_zz, std::fabs(profiles.column("sigma_zz").mean[s] - zz) / zz);
      out.worst_xz = std::max(out.worst_xz, std::fabs(profiles.column("sigma_xz").mean[s] - xz) / xz);
      ++out.checked;
    }
  }
  return out;
}

}  // namespace

TEST_CASE_TEMPLATE("the contact stress of columns at rest carries the weight above: cos(theta) M / A, sin(theta) M / A", T,
                   std::integral_constant<int, 2>, std::integral_constant<int, 3>) {
  constexpr int dim = T::value;
  const ColumnStress c = settled_column_stress<dim>(20.0, 6);
  MESSAGE("dim " << dim << ": " << c.checked << " slices between layer centres; largest relative error sigma_zz "
                 << c.worst_zz << ", sigma_xz " << c.worst_xz << "; largest speed " << c.largest_speed
                 << ", largest kinetic sigma_zz " << c.kinetic);
  // At rest (the dashpots of what motion is left, 1e-11 sqrt(g d), are 1e-10 of a force).
  REQUIRE(c.largest_speed < 1e-8);
  CHECK(c.checked >= 40);
  CHECK(c.worst_zz < 1e-9);
  CHECK(c.worst_xz < 1e-9);
}
