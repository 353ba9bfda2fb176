// Momentum balance on a short chute run: the measured stress carries the weight of the material
// above, sigma_zz(z) = cos(theta) W(z) and sigma_xz(z) = sin(theta) W(z), with W(z) the mass above
// height z per unit area, itself measured from the packing-fraction profile of the same run. Both
// sides are formed block by block, so the comparison's error is the standard error of their
// difference over blocks. (The flow is a few layers deep on 6 d x 6 d and close to steady after
// 20 t_0; what acceleration remains shows in sigma_xz and is bounded by the check: at half this
// length one realisation still accelerated by more than 4 standard errors.)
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

}  // namespace

TEST_CASE("on a short chute run the stress carries the weight above: sigma_zz = cos W, sigma_xz = sin W") {
  dem::test::ScratchDirectory dir("stress-balance");
  const double tilt = 24.0;
  const ChuteConfig config = parse_chute_config(
      "", "test",
      {"scene.length_x=6", "scene.length_y=6", "scene.flowing=400", "scene.loose_packing_fraction=0.35",
       "run.tilt=" + std::to_string(tilt), "run.steps=400000", "run.average_steps=200000", "output.checkpoint_every=0",
       "output.directory=\"" + dir.path().string() + "\""});
  auto run = ChuteRun<3>::start(config);
  const std::atomic<bool> no_stop{false};
  const RunSummary summary = run->run(no_stop);
  REQUIRE(run->averages().complete());
  const Profiles profiles = run->averages().result();
  const std::size_t blocks = profiles.blocks, slices = profiles.z.size();
  const double width = profiles.z[1] - profiles.z[0], theta = tilt * std::numbers::pi / 180.0;
  const ProfileColumn &phi = profiles.column("phi"), &zz = profiles.column("sigma_zz"), &xz = profiles.column("sigma_xz");
  // W(z) at each slice centre, per block: the mass of the slices above plus half of its own
  // (density = phi / (pi d^3 / 6) for m = 1; the profile is linear across a slice to O(width^2)).
  std::vector<std::vector<double>> weight(blocks, std::vector<double>(slices, 0.0));
  for (std::size_t b = 0; b < blocks; ++b) {
    double above = 0.0;
    for (std::size_t s = slices; s-- > 0;) {
      const double mass = phi.per_block[b][s] / (std::numbers::pi / 6.0) * width;
      weight[b][s] = above + 0.5 * mass;
      above += mass;
    }
  }
  std::size_t checked = 0;
  double worst_zz = 0.0, worst_xz = 0.0;
  for (std::size_t s = 0; s < slices; ++s) {
    // The flowing layer, clear of the base's first layer and of the last slice of the surface.
    if (profiles.z[s] < summary.base_top + 1.0 || profiles.z[s] > summary.surface_height - 1.0) continue;
    std::vector<double> stress_zz(blocks), stress_xz(blocks), load_z(blocks), load_x(blocks);
    for (std::size_t b = 0; b < blocks; ++b) {
      stress_zz[b] = zz.per_block[b][s];
      stress_xz[b] = xz.per_block[b][s];
      load_z[b] = std::cos(theta) * weight[b][s];
      load_x[b] = std::sin(theta) * weight[b][s];
    }
    const Difference dz = difference(stress_zz, load_z), dx = difference(stress_xz, load_x);
    const double scale = std::cos(theta) * weight[0][s];
    MESSAGE("z " << profiles.z[s] << ": sigma_zz - cos W = " << dz.mean << " +- " << dz.error << ", sigma_xz - sin W = "
                 << dx.mean << " +- " << dx.error << " (cos W = " << scale << ")");
    CHECK(std::abs(dz.mean) <= 4.0 * dz.error);
    CHECK(std::abs(dx.mean) <= 4.0 * dx.error);
    worst_zz = std::max(worst_zz, std::abs(dz.mean) / scale);
    worst_xz = std::max(worst_xz, std::abs(dx.mean) / (std::tan(theta) * scale));
    ++checked;
  }
  MESSAGE(checked << " slices; largest relative imbalance: sigma_zz " << worst_zz << ", sigma_xz " << worst_xz);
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
  MESSAGE("bulk sigma_xz / sigma_zz - tan(theta) = " << r.mean << " +- " << r.error << " (tan(theta) = " << std::tan(theta) << ")");
  CHECK(std::abs(r.mean) <= 4.0 * r.error);
}
