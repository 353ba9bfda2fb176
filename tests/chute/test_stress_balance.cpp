// Momentum balance on short chute runs, 3D and 2D: the measured stress carries the weight of the
// material above, sigma_zz(z) = cos(theta) W(z) and sigma_xz(z) = sin(theta) W(z) - dP/dt, with
// W(z) the mass above height z per unit area (per unit length in 2D) and P(z) its x momentum,
// both measured from the profiles of the same run. Both sides are formed block by block, so the
// comparison's error is the standard error of their difference over blocks, and that error must
// itself be below a stated bound first. (The 3D flow is a few layers deep on 6 d x 6 d and close
// to steady after 20 t_0; what acceleration remains is the dP/dt term.)
#include <doctest/doctest.h>

#include <atomic>
#include <cmath>
#include <numbers>

#include "tests/support/scratch_directory.hpp"
#include "tools/chute/chute_run.hpp"

using namespace dem;

namespace {

struct Difference {
  double mean, error;
};

// mean and standard error over blocks of a(b) - b(b)
Difference difference(const std::vector<double>& a, const std::vector<double>& b) {
  const std::size_t n = a.size();
  double mean = 0.0;
  for (std::size_t k = 0; k < n; ++k) mean += (a[k] - b[k]) / static_cast<double>(n);
  double squares = 0.0;
  for (std::size_t k = 0; k < n; ++k) squares += (a[k] - b[k] - mean) * (a[k] - b[k] - mean);
  return {mean, std::sqrt(squares / static_cast<double>(n * (n - 1)))};
}

// A balance is a test only if it can resolve an imbalance: before the comparison, the standard
// error of each difference must be small enough that 4 of them stay below 10 % of the load for
// sigma_zz, 20 % for sigma_xz, and 15 % of tan(theta) for the bulk stress ratio. That resolves a
// stress off by a constant factor (a wrong normalisation, a double count) everywhere in the
// layer and the missing kinetic part near the surface (docs/tests.md); a run too short or too
// noisy to say that fails here instead of passing on its large error.
constexpr double k_resolve_zz = 0.10, k_resolve_xz = 0.20, k_resolve_ratio = 0.15;

struct BalanceScene {
  std::vector<std::string> sets;
  double tilt;
  double particle_volume;  // of one particle of mass 1: pi/6 (sphere), pi/4 (disk)
};

template <int Dim>
void check_stress_balance(const BalanceScene& scene) {
  dem::test::ScratchDirectory dir("stress-balance-" + std::to_string(Dim));
  std::vector<std::string> sets = scene.sets;
  sets.insert(sets.end(), {"run.tilt=" + std::to_string(scene.tilt), "output.checkpoint_every=0",
                           "output.directory=\"" + dir.path().string() + "\""});
  const ChuteConfig config = parse_chute_config("", "test", sets);
  auto run = ChuteRun<Dim>::start(config);
  const std::atomic<bool> no_stop{false};
  const RunSummary summary = run->run(no_stop);
  REQUIRE(run->averages().complete());
  const Profiles profiles = run->averages().result();
  const std::size_t blocks = profiles.blocks, slices = profiles.z.size();
  const double width = profiles.z[1] - profiles.z[0], theta = scene.tilt * std::numbers::pi / 180.0;
  const ProfileColumn &phi = profiles.column("phi"), &zz = profiles.column("sigma_zz"), &xz = profiles.column("sigma_xz");
  const ProfileColumn& zz_kinetic = profiles.column("sigma_zz_kinetic");
  // W(z) at each slice centre, per block: the mass of the slices above plus half of its own
  // (density = phi / particle volume for m = 1; the profile is linear across a slice to O(width^2)).
  // above(per_slice): per block and slice centre, the sum of per_slice(b, s) over the slices above
  // plus half of its own.
  auto above = [&](auto per_slice) {
    std::vector<std::vector<double>> out(blocks, std::vector<double>(slices, 0.0));
    for (std::size_t b = 0; b < blocks; ++b) {
      double sum = 0.0;
      for (std::size_t s = slices; s-- > 0;) {
        const double own = per_slice(b, s);
        out[b][s] = sum + 0.5 * own;
        sum += own;
      }
    }
    return out;
  };
  auto mass = [&](std::size_t b, std::size_t s) { return phi.per_block[b][s] / scene.particle_volume * width; };
  const std::vector<std::vector<double>> weight = above(mass);
  // The material above z may still speed up or slow down: its x momentum per unit area P(z)
  // changes at dP/dt = sin(theta) W - sigma_xz (z carries no mean flow). dP/dt per block from the
  // blocks' mean momenta, by central differences (one-sided at the first and last block).
  const ProfileColumn& vx = profiles.column("v_x");
  const std::vector<std::vector<double>> momentum = above([&](std::size_t b, std::size_t s) {
    return mass(b, s) > 0.0 ? mass(b, s) * vx.per_block[b][s] : 0.0;  // v_x is undefined where no mass is
  });
  // A block's duration as the averager cuts it: whole samples, sample_every steps apart.
  const std::uint64_t samples_per_block = config.run.average_steps / config.measure.sample_every / blocks;
  const double block_time = static_cast<double>(samples_per_block * config.measure.sample_every) * config.run.dt;
  auto momentum_rate = [&](std::size_t b, std::size_t s) {
    const std::size_t lo = b == 0 ? 0 : b - 1, hi = b + 1 == blocks ? b : b + 1;
    return (momentum[hi][s] - momentum[lo][s]) / (static_cast<double>(hi - lo) * block_time);
  };
  std::size_t checked = 0;
  double worst_zz = 0.0, worst_xz = 0.0, largest_error_zz = 0.0, largest_error_xz = 0.0, kinetic_share = 0.0;
  for (std::size_t s = 0; s < slices; ++s) {
    // The flowing layer, clear of the base's first layer and of the last slice of the surface.
    if (profiles.z[s] < summary.base_top + 1.0 || profiles.z[s] > summary.surface_height - 1.0) continue;
    std::vector<double> stress_zz(blocks), stress_xz(blocks), load_z(blocks), load_x(blocks);
    for (std::size_t b = 0; b < blocks; ++b) {
      stress_zz[b] = zz.per_block[b][s];
      stress_xz[b] = xz.per_block[b][s];
      load_z[b] = std::cos(theta) * weight[b][s];
      load_x[b] = std::sin(theta) * weight[b][s] - momentum_rate(b, s);
    }
    const Difference dz = difference(stress_zz, load_z), dx = difference(stress_xz, load_x);
    const double scale = std::cos(theta) * weight[0][s], scale_x = std::tan(theta) * scale;
    MESSAGE("z " << profiles.z[s] << ": sigma_zz - cos W = " << dz.mean << " +- " << dz.error << ", sigma_xz - (sin W - dP/dt) = "
                 << dx.mean << " +- " << dx.error << " (cos W = " << scale << ", kinetic sigma_zz "
                 << zz_kinetic.mean[s] << ")");
    REQUIRE(4.0 * dz.error <= k_resolve_zz * scale);
    REQUIRE(4.0 * dx.error <= k_resolve_xz * scale_x);
    CHECK(std::abs(dz.mean) <= 4.0 * dz.error);
    CHECK(std::abs(dx.mean) <= 4.0 * dx.error);
    worst_zz = std::max(worst_zz, std::abs(dz.mean) / scale);
    worst_xz = std::max(worst_xz, std::abs(dx.mean) / scale_x);
    largest_error_zz = std::max(largest_error_zz, dz.error / scale);
    largest_error_xz = std::max(largest_error_xz, dx.error / scale_x);
    kinetic_share = std::max(kinetic_share, zz_kinetic.mean[s] / zz.mean[s]);
    ++checked;
  }
  MESSAGE("dim " << Dim << ": " << checked << " slices; largest relative imbalance: sigma_zz " << worst_zz
                 << ", sigma_xz " << worst_xz << "; largest relative standard error: sigma_zz " << largest_error_zz
                 << ", sigma_xz " << largest_error_xz << "; largest kinetic share of sigma_zz " << kinetic_share);
  CHECK(checked >= 12);
  // In the bulk, the stress ratio is the tangent of the tilt (block by block, for its error).
  std::vector<double> ratio(blocks), tangent(blocks, std::tan(theta));
  for (std::size_t b = 0; b < blocks; ++b) {
    double sum_xz = 0.0, sum_zz = 0.0;
    for (std::size_t s = 0; s < slices; ++s)
      if (profiles.z[s] >= summary.base_top + 2.0 && profiles.z[s] <= summary.surface_height - 3.0) {
        sum_xz += xz.per_block[b][s];
        sum_zz += zz.per_block[b][s];
      }
    ratio[b] = sum_xz / sum_zz;
  }
  const Difference r = difference(ratio, tangent);
  MESSAGE("dim " << Dim << ": bulk sigma_xz / sigma_zz - tan(theta) = " << r.mean << " +- " << r.error
                 << " (tan(theta) = " << std::tan(theta) << ")");
  REQUIRE(4.0 * r.error <= k_resolve_ratio * std::tan(theta));
  CHECK(std::abs(r.mean) <= 4.0 * r.error);
}

}  // namespace

TEST_CASE("on a short 3D chute run the stress carries the weight above: sigma_zz = cos W, sigma_xz = sin W - dP/dt") {
  // Averaged over 400 000 steps (of 600 000): over 200 000 the sigma_zz error of the upper slices
  // sat at the resolution bound (5.3 % of the load against 5 %), passing or failing with the
  // last bit of the trajectory.
  check_stress_balance<3>({{"scene.length_x=6", "scene.length_y=6", "scene.flowing=400",
                            "scene.loose_packing_fraction=0.35", "run.steps=600000", "run.average_steps=400000"},
                           24.0,
                           std::numbers::pi / 6.0});
}

TEST_CASE("on a short 2D chute run the stress per unit length carries the weight above") {
  // Disks of mass 1 on a row base, 2d-linear law (Table I), about 10 layers. Averaged over
  // 200 000 steps (of 400 000), this scene's sigma_xz standard error was 5.1 % of the load in
  // the upper slices, and the resolution check above failed; over 400 000 (of 600 000) the
  // slice above the base sat at the bound (sigma_xz error 5.4 % of the load against 5 %, with
  // one trajectory's last bits), so the average is 600 000 steps.
  check_stress_balance<2>({{"scene.dimension=2", "scene.length_x=40", "scene.flowing=400",
                            "scene.loose_packing_fraction=0.5", "run.steps=800000", "run.average_steps=600000"},
                           22.0,
                           std::numbers::pi / 4.0});
}
