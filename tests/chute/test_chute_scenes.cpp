// The paper's chute scenes (tools/chute/chute_scenes.hpp) and the random close packing their 3D
// base is cut from (scenes/random_close_packing.hpp), checked for the physics they promise:
// the packing is jammed at random close packing (phi 0.63-0.65) with next to no overlap; the base
// has no seam at the periodic boundaries; the 2D row tiles L_x; the loose fill has the requested
// count and no overlap; flowing spheres thrown at the base do not get through it; a seed fixes
// the scene; bad values are refused by name. Units: d = m = g = 1.
#include <doctest/doctest.h>

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <numbers>
#include <string>
#include <vector>

#include "kernel/simulation.hpp"
#include "scenes/random_close_packing.hpp"
#include "tests/support/thread_count.hpp"
#include "tools/chute/chute_scenes.hpp"

using namespace dem;
using dem::test::ScopedThreadCount;

namespace {

// Overlaps left in a just-jammed packing are ~1e-4 d; anything near this would be a defect.
constexpr double k_overlap_tolerance = 2e-3;

// A 3D scene on a small cell (quick: its packing has ~200 spheres).
SceneConfig small_3d(std::size_t flowing, std::uint64_t seed = 1) {
  SceneConfig c;
  c.length_x = 6.0;
  c.length_y = 5.0;
  c.flowing = flowing;
  c.seed = seed;
  return c;
}

SceneConfig paper_2d(std::size_t flowing) {
  SceneConfig c;
  c.dimension = 2;
  c.length_x = 100.0;
  c.length_y = 1.0;
  c.flowing = flowing;
  c.base = BaseKind::row;
  return c;
}

double min_image(double d, double length) { return d - length * std::round(d / length); }

struct PairDistances {
  double closest_bulk = std::numeric_limits<double>::infinity();
  double closest_across_seam = std::numeric_limits<double>::infinity();  // the pair's minimum image crosses a face
};

// Brute force over all pairs; a pair "crosses the seam" when its minimum image is not the plain
// difference in some periodic direction (lengths[a] = 0: not periodic).
template <class Point>
PairDistances pair_distances(const std::vector<Point>& c, const double (&lengths)[3]) {
  PairDistances d;
  for (std::size_t i = 0; i < c.size(); ++i)
    for (std::size_t j = i + 1; j < c.size(); ++j) {
      const double raw[3] = {c[i].x - c[j].x, c[i].y - c[j].y, c[i].z - c[j].z};
      double r_sq = 0.0;
      bool crosses = false;
      for (int a = 0; a < 3; ++a) {
        const double wrapped = lengths[a] > 0.0 ? min_image(raw[a], lengths[a]) : raw[a];
        crosses = crosses || wrapped != raw[a];
        r_sq += wrapped * wrapped;
      }
      double& closest = crosses ? d.closest_across_seam : d.closest_bulk;
      closest = std::min(closest, std::sqrt(r_sq));
    }
  return d;
}

// Touching pairs (r < 1 + gap) whose connecting segment crosses the plane x_axis = cut.
std::size_t contacts_crossing(const std::vector<Vec3>& c, const double (&lengths)[3], int axis, double cut,
                              double gap = 0.02) {
  std::size_t count = 0;
  const auto coord = [](const Vec3& v, int a) { return a == 0 ? v.x : (a == 1 ? v.y : v.z); };
  for (std::size_t i = 0; i < c.size(); ++i)
    for (std::size_t j = i + 1; j < c.size(); ++j) {
      double r_sq = 0.0, along = 0.0;
      for (int a = 0; a < 3; ++a) {
        const double d = min_image(coord(c[j], a) - coord(c[i], a), lengths[a]);
        r_sq += d * d;
        if (a == axis) along = d;
      }
      if (r_sq >= (1.0 + gap) * (1.0 + gap)) continue;
      // Does the segment from x_i to x_i + along pass the plane (or one of its periodic images)?
      const double start = coord(c[i], axis), end = start + along;
      const double lo = std::min(start, end), hi = std::max(start, end);
      const double length = lengths[axis];
      const double image = cut + length * std::ceil((lo - cut) / length);
      if (image < hi) ++count;
    }
  return count;
}

template <int Dim>
std::vector<Vec3> centres_of(const ParticleColumns<Dim>& p, bool frozen) {
  std::vector<Vec3> out;
  for (std::size_t i = 0; i < p.size(); ++i)
    if (static_cast<bool>(p.frozen[i]) == frozen) out.push_back({p.pos_x[i], p.pos_y[i], p.pos_z[i]});
  return out;
}

// Largest overlap between any two particles (brute force, minimum image in x and y).
template <int Dim>
double worst_overlap(const ParticleColumns<Dim>& p, const PeriodicBox& box, bool skip_base_pairs) {
  double worst = -std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < p.size(); ++i)
    for (std::size_t j = i + 1; j < p.size(); ++j) {
      if (skip_base_pairs && p.frozen[i] && p.frozen[j]) continue;
      const Vec3 r = box.separation<Dim>(p.pos_x[i], p.pos_y[i], p.pos_z[i], p.pos_x[j], p.pos_y[j], p.pos_z[j]);
      worst = std::max(worst, p.radius[i] + p.radius[j] - norm(r));
    }
  return worst;
}

// Packing fraction of the mobile particles over the slab their centres span (what
// loose_packing_fraction sets): N v / (A (z_max - z_min)).
template <int Dim>
double centre_slab_fraction(const ParticleColumns<Dim>& p) {
  double low = std::numeric_limits<double>::infinity(), high = -low;
  double volume = 0.0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (p.frozen[i]) continue;
    low = std::min(low, p.pos_z[i]);
    high = std::max(high, p.pos_z[i]);
    volume += Dim == 3 ? std::numbers::pi / 6.0 : std::numbers::pi / 4.0;
  }
  return volume / (Dim == 3 ? 30.0 : 100.0) / (high - low);  // the cells of small_3d and paper_2d
}

// Runs its scope on one OpenMP thread. The settle is a statement about the base's geometry (the
// kernel's thread-count invariance has suites of its own); at 2 threads a 200-particle system
// spends its steps in barriers, which on a loaded 2-core machine cost ~5 ms a step.
struct OneThread : ScopedThreadCount {
  OneThread() : ScopedThreadCount(1) {}
};

// Throws every mobile particle down at the base (v_z = -4 on top of gravity, tilt 0, the 3d-hertz
// law) and returns the lowest mobile centre seen over `steps` steps, sampled every 250.
double lowest_mobile_centre(ChuteScene<3> scene, std::uint64_t steps) {
  SimulationSettings s;
  s.contact = contact_preset("3d-hertz");
  s.body_force = BodyForce::chute(0.0);
  // 1/11 of the stability limit (Hertz contacts of ~17 steps): the paper's 1e-4 is not needed to
  // show containment.
  s.dt = 5e-4;
  for (std::size_t i = 0; i < scene.particles.size(); ++i)
    if (!scene.particles.frozen[i]) scene.particles.vel_z[i] = -4.0;
  const OneThread serial;
  Simulation<3> sim(std::move(scene.particles), scene.box, s);
  double lowest = std::numeric_limits<double>::infinity();
  for (std::uint64_t done = 0; done < steps; done += 250) {
    sim.run(250);
    const ParticleColumns<3>& p = sim.particles();
    for (std::size_t i = 0; i < p.size(); ++i)
      if (!p.frozen[i]) lowest = std::min(lowest, p.pos_z[i]);
  }
  return lowest;
}

struct TempDir {
  std::filesystem::path path;
  TempDir() {
    std::string pattern = (std::filesystem::temp_directory_path() / "dem_chute_scenes.XXXXXX").string();
    REQUIRE(::mkdtemp(pattern.data()) != nullptr);
    path = pattern;
  }
  ~TempDir() { std::filesystem::remove_all(path); }
  std::string write(const std::string& name, const std::string& text) const {
    const std::filesystem::path p = path / name;
    std::ofstream(p) << text;
    return p.string();
  }
};

}  // namespace

TEST_CASE("random close packing: jammed at phi 0.63-0.65 with overlaps below 2e-3 d, periodic in x, y and z") {
  RandomClosePackingSpec spec;
  spec.length_x = 8.0;
  spec.length_y = 6.0;
  spec.count = random_close_packing_count(spec.length_x, spec.length_y, 5.0);
  for (const std::uint64_t seed : {1u, 2u}) {
    spec.seed = seed;
    const RandomClosePacking packing = make_random_close_packing(spec);
    INFO("seed " << seed << ": phi " << packing.packing_fraction << ", L_z " << packing.length_z);
    REQUIRE(packing.centres.size() == spec.count);
    CHECK(packing.packing_fraction >= 0.63);
    CHECK(packing.packing_fraction <= 0.65);
    CHECK(packing.packing_fraction ==
          doctest::Approx(static_cast<double>(spec.count) * std::numbers::pi / 6.0 / (spec.length_x * spec.length_y * packing.length_z)));
    CHECK(packing.energy_per_sphere > 0.0);  // jammed: the relaxed overlaps do not vanish
    for (const Vec3& c : packing.centres) {
      CHECK((c.x >= 0.0 && c.x < spec.length_x && c.y >= 0.0 && c.y < spec.length_y && c.z >= 0.0 &&
             c.z < packing.length_z));
    }
    // Closest pairs, across the faces and inside: no overlap beyond the tolerance either way.
    const double lengths[3] = {spec.length_x, spec.length_y, packing.length_z};
    const PairDistances d = pair_distances(packing.centres, lengths);
    CHECK(d.closest_bulk > 1.0 - k_overlap_tolerance);
    CHECK(d.closest_across_seam > 1.0 - k_overlap_tolerance);
    CHECK(1.0 - std::min(d.closest_bulk, d.closest_across_seam) == doctest::Approx(packing.max_overlap).epsilon(1e-9));
    // No seam: as many contacts cross each periodic face as cross an inner plane (the mean of
    // seven), within the scatter of these counts (~40 each).
    for (int axis = 0; axis < 3; ++axis) {
      const std::size_t at_face = contacts_crossing(packing.centres, lengths, axis, 0.0);
      double inner = 0.0;
      for (int k = 1; k <= 7; ++k) inner += static_cast<double>(contacts_crossing(packing.centres, lengths, axis, k * lengths[axis] / 8.0));
      inner /= 7.0;
      INFO("axis " << axis << ": " << at_face << " contacts cross the face, " << inner << " an inner plane");
      CHECK(static_cast<double>(at_face) > 0.6 * inner);
      CHECK(static_cast<double>(at_face) < 1.6 * inner);
    }
  }
}

TEST_CASE("random close packing: a seed fixes it, another seed changes it") {
  RandomClosePackingSpec spec;
  spec.length_x = 5.0;
  spec.length_y = 5.0;
  spec.count = random_close_packing_count(5.0, 5.0, 4.0);
  spec.seed = 7;
  const RandomClosePacking a = make_random_close_packing(spec), b = make_random_close_packing(spec);
  spec.seed = 8;
  const RandomClosePacking c = make_random_close_packing(spec);
  REQUIRE(a.centres.size() == b.centres.size());
  bool same = a.length_z == b.length_z;
  for (std::size_t i = 0; i < a.centres.size(); ++i)
    same = same && a.centres[i].x == b.centres[i].x && a.centres[i].y == b.centres[i].y && a.centres[i].z == b.centres[i].z;
  CHECK(same);
  CHECK(a.centres.front().x != c.centres.front().x);
}

TEST_CASE("3D scene: rcp-slice base, frozen, lowest centre at z = 0, periodic, without holes") {
  SceneConfig config = small_3d(0);
  config.length_x = 9.3;  // the paper's L_y, a seam long enough to count on
  config.length_y = 9.3;
  for (const double thickness : {1.0, 1.5, 2.0}) {
    config.base_thickness = thickness;
    const ChuteScene<3> scene = make_chute_scene<3>(config);
    const ParticleColumns<3>& p = scene.particles;
    const ChuteSceneReport& r = scene.report;
    INFO("base_thickness " << thickness << ": " << r.base_particles << " spheres, " << r.base_areal_density
                           << " per d^2, hole " << r.base_hole_diameter << " d");
    REQUIRE(r.base_particles == p.size());
    CHECK(r.flowing_particles == 0);
    CHECK(scene.box.length_x == config.length_x);
    CHECK(scene.box.length_y == config.length_y);
    double lowest = std::numeric_limits<double>::infinity(), highest = -lowest;
    for (std::size_t i = 0; i < p.size(); ++i) {
      CHECK(p.frozen[i] == 1);
      CHECK(p.inv_mass[i] == 0.0);
      CHECK(p.radius[i] == 0.5);
      CHECK(p.id[i].value == i);
      lowest = std::min(lowest, p.pos_z[i]);
      highest = std::max(highest, p.pos_z[i]);
    }
    CHECK(lowest == 0.0);
    CHECK(highest < thickness);
    CHECK(r.base_top == doctest::Approx(highest + 0.5));
    // A slab of an RCP: phi t / (pi / 6) spheres per d^2, to within the packing's scatter.
    const double expected = r.rcp_packing_fraction * thickness / (std::numbers::pi / 6.0);
    CHECK(r.base_areal_density == doctest::Approx(expected).epsilon(0.08));
    CHECK(r.base_areal_density == doctest::Approx(static_cast<double>(p.size()) / (9.3 * 9.3)));
    CHECK(r.base_hole_diameter < 0.9);  // its shadow leaves no gap a flowing sphere could drop through
    // Periodic without a seam: across the x and y faces no pair is closer than in the bulk.
    const double lengths[3] = {config.length_x, config.length_y, 0.0};
    const PairDistances d = pair_distances(centres_of(p, true), lengths);
    CHECK(d.closest_across_seam > 1.0 - k_overlap_tolerance);
    CHECK(d.closest_bulk > 1.0 - k_overlap_tolerance);
  }
}

TEST_CASE("hole measure agrees with a brute-force scan and with the gap of a row") {
  // Two spheres 3 d apart on x in a 6 x 4 box: the widest gap is a strip between them whose
  // centre line is 1.5 d from both (and, across y, from their images 4 d apart, farther away).
  ParticleColumns<3> spheres;
  spheres.freeze(spheres.add(ParticleId{0}, 1.0, 2.0, 0.0, 1.0, 1.0));
  spheres.freeze(spheres.add(ParticleId{1}, 4.0, 2.0, 0.0, 1.0, 1.0));
  const PeriodicBox box(6.0, 4.0);
  // Farthest point from both centres: (2.5, 0) and its images, at distance sqrt(1.5^2 + 2^2).
  const double expected = 2.0 * std::hypot(1.5, 2.0) - 1.0;
  const double measured = base_hole_diameter(spheres, box);
  CHECK(measured <= expected + 1e-12);
  CHECK(measured > expected - 0.04);
  // A 2D row of diameter-2 disks 2.5 apart leaves a 0.5 d gap.
  ParticleColumns<2> row;
  for (int k = 0; k < 4; ++k) row.freeze(row.add(ParticleId{static_cast<std::uint32_t>(k)}, 1.25 + 2.5 * k, 0.0, 0.0, 2.0, 4.0));
  const double gap = base_hole_diameter(row, PeriodicBox(10.0, 1.0));
  CHECK(gap <= 0.5 + 1e-12);
  CHECK(gap > 0.5 - 0.03);
}

TEST_CASE("2D scene: the row of diameter-2 disks tiles L_x exactly") {
  for (const double length_x : {100.0, 101.0, 37.3}) {
    SceneConfig config = paper_2d(0);
    config.length_x = length_x;
    const ChuteScene<2> scene = make_chute_scene<2>(config);
    const ParticleColumns<2>& p = scene.particles;
    const std::size_t n = static_cast<std::size_t>(std::lround(length_x / 2.0));
    INFO("L_x " << length_x << ": " << p.size() << " disks");
    REQUIRE(p.size() == n);
    const double spacing = length_x / static_cast<double>(n);
    for (std::size_t k = 0; k < n; ++k) {
      CHECK(p.frozen[k] == 1);
      CHECK(p.radius[k] == 1.0);
      CHECK(p.pos_z[k] == 0.0);
      CHECK(p.pos_x[k] == doctest::Approx((static_cast<double>(k) + 0.5) * spacing).epsilon(1e-14));
      // Neighbour gaps, the one across the periodic face included, are all the same.
      const double next_x = k + 1 < n ? p.pos_x[k + 1] : p.pos_x[0] + length_x;
      CHECK(next_x - p.pos_x[k] == doctest::Approx(spacing).epsilon(1e-12));
    }
    CHECK(scene.report.base_top == 1.0);
    CHECK(scene.report.base_areal_density == doctest::Approx(static_cast<double>(n) / length_x));
    CHECK(scene.report.base_hole_diameter < spacing - 2.0 + 1e-9);  // the gap between neighbours, if any
    CHECK(scene.box.length_x == length_x);
  }
  // The paper's cell: 50 disks exactly touching.
  const ChuteScene<2> paper = make_chute_scene<2>(paper_2d(0));
  CHECK(paper.particles.size() == 50);
  CHECK(paper.particles.pos_x[1] - paper.particles.pos_x[0] == 2.0);
}

TEST_CASE("loose fill: the requested count, at rest, without overlap, at the requested packing fraction") {
  SUBCASE("2D, the paper's 10 000 disks") {
    const ChuteScene<2> scene = make_chute_scene<2>(paper_2d(10000));
    const ParticleColumns<2>& p = scene.particles;
    const ChuteSceneReport& r = scene.report;
    CHECK(r.base_particles == 50);
    REQUIRE(r.flowing_particles == 10000);
    REQUIRE(p.size() == 10050);
    CHECK(worst_overlap(p, scene.box, true) <= 0.0);
    for (std::size_t i = 0; i < p.size(); ++i) {
      CHECK(p.id[i].value == i);  // base first, then flowing
      CHECK(static_cast<bool>(p.frozen[i]) == (i < 50));
      if (i < 50) continue;
      CHECK(p.radius[i] == 0.5);
      CHECK(p.mass[i] == 1.0);
      CHECK(p.vel_x[i] == 0.0);
      CHECK(p.vel_z[i] == 0.0);
      CHECK(p.pos_y[i] == 0.0);
      CHECK(p.pos_z[i] >= r.base_top + 0.5);
    }
    CHECK(centre_slab_fraction(p) == doctest::Approx(0.3).epsilon(0.01));
    CHECK(r.fill_top == doctest::Approx(r.base_top + 10000 * std::numbers::pi / 4.0 / (0.3 * 100.0) + 1.0).epsilon(1e-3));
  }
  SUBCASE("3D, the paper's 8000 spheres on a small base") {
    SceneConfig config = small_3d(8000);
    config.loose_packing_fraction = 0.35;  // the cap, the hardest insertion
    const ChuteScene<3> scene = make_chute_scene<3>(config);
    const ParticleColumns<3>& p = scene.particles;
    const ChuteSceneReport& r = scene.report;
    REQUIRE(r.flowing_particles == 8000);
    REQUIRE(p.size() == r.base_particles + 8000);
    CHECK(worst_overlap(p, scene.box, true) <= 0.0);
    for (std::size_t i = 0; i < p.size(); ++i) {
      CHECK(p.id[i].value == i);
      CHECK(static_cast<bool>(p.frozen[i]) == (i < r.base_particles));
      if (i < r.base_particles) continue;
      CHECK((p.pos_x[i] >= 0.0 && p.pos_x[i] < 6.0 && p.pos_y[i] >= 0.0 && p.pos_y[i] < 5.0));
      CHECK(p.pos_z[i] >= r.base_top + 0.5);
      CHECK((p.vel_x[i] == 0.0 && p.vel_y[i] == 0.0 && p.vel_z[i] == 0.0));
    }
    CHECK(centre_slab_fraction(p) == doctest::Approx(0.35).epsilon(0.01));
  }
}

TEST_CASE("settle: flowing spheres thrown at the base do not get through it") {
  for (const double thickness : {1.0, 1.5}) {
    SceneConfig config = small_3d(120);  // centres span 6 d: all of it lands by t = 1.3
    config.base_thickness = thickness;
    config.loose_packing_fraction = 0.35;
    const ChuteScene<3> scene = make_chute_scene<3>(config);
    // Here the lowest mobile centre ends up near the highest base centre (0.95 vs 0.92 d for a
    // 1.0 d slice, 1.46 vs 1.38 d for 1.5 d); a 0.7 d slice (hole 1.05 d, refused by the scene)
    // lets spheres through to z = -1.2 d in the same run. Half a diameter below the highest base
    // centre is deep inside the base.
    double highest_base_centre = -std::numeric_limits<double>::infinity();
    for (std::size_t i = 0; i < scene.particles.size(); ++i)
      if (scene.particles.frozen[i]) highest_base_centre = std::max(highest_base_centre, scene.particles.pos_z[i]);
    const double lowest = lowest_mobile_centre(scene, 3000);
    INFO("base_thickness " << thickness << ": highest base centre " << highest_base_centre << ", lowest mobile centre "
                           << lowest);
    CHECK(lowest > highest_base_centre - 0.5);
    CHECK(lowest > 0.0);
  }
}

TEST_CASE("a seed fixes the scene, another seed changes it") {
  const auto same = [](const ParticleColumns<3>& a, const ParticleColumns<3>& b) {
    return a.pos_x == b.pos_x && a.pos_y == b.pos_y && a.pos_z == b.pos_z && a.frozen == b.frozen && a.radius == b.radius;
  };
  const ChuteScene<3> a = make_chute_scene<3>(small_3d(300, 11)), b = make_chute_scene<3>(small_3d(300, 11));
  const ChuteScene<3> c = make_chute_scene<3>(small_3d(300, 12));
  CHECK(same(a.particles, b.particles));
  CHECK(!same(a.particles, c.particles));
  const ChuteScene<2> d = make_chute_scene<2>(paper_2d(500));
  const ChuteScene<2> e = make_chute_scene<2>(paper_2d(500));
  SceneConfig other = paper_2d(500);
  other.seed = 2;
  const ChuteScene<2> f = make_chute_scene<2>(other);
  CHECK(d.particles.pos_x == e.particles.pos_x);
  CHECK(d.particles.pos_z == e.particles.pos_z);
  CHECK(d.particles.pos_x != f.particles.pos_x);
}

TEST_CASE("data-file start: the file's atoms, ids and box, frozen_type frozen") {
  const TempDir dir;
  // A base of four frozen spheres (type 2) under two mobile ones (type 1), in a 4 x 4 box from -2;
  // type 3 is declared but has no atom.
  const std::string path = dir.write("data.small",
                                     "small chute\n\n6 atoms\n3 atom types\n\n-2 2 xlo xhi\n-2 2 ylo yhi\n0 10 zlo zhi\n\n"
                                     "Atoms # sphere\n\n"
                                     "10 2 1 1 -1.5 -1.5 0.5\n11 2 1 1 0.5 -1.5 0.5\n12 2 1 1 -1.5 0.5 0.5\n"
                                     "13 2 1 1 0.5 0.5 0.5\n20 1 1 1 -0.5 -0.5 3\n21 1 1 1 0.5 0.5 5\n");
  SceneConfig config;
  config.start = StartKind::data_file;
  config.data_file = path;
  const ChuteScene<3> scene = make_chute_scene<3>(config);
  const ChuteSceneReport& r = scene.report;
  CHECK(r.base_particles == 4);
  CHECK(r.flowing_particles == 2);
  CHECK(r.base_top == 1.0);
  CHECK(r.fill_top == 5.5);
  CHECK(r.base_areal_density == doctest::Approx(4.0 / 16.0));
  CHECK(scene.box.length_x == 4.0);
  REQUIRE(r.warnings.size() == 1);  // the config's 18.6 x 9.3 is not the file's box
  CHECK(r.warnings[0].find("4 x 4") != std::string::npos);
  std::vector<std::uint32_t> ids;
  for (std::size_t i = 0; i < scene.particles.size(); ++i) {
    ids.push_back(scene.particles.id[i].value);
    CHECK(static_cast<bool>(scene.particles.frozen[i]) == (scene.particles.id[i].value < 20));
  }
  std::sort(ids.begin(), ids.end());
  CHECK(ids == std::vector<std::uint32_t>{10, 11, 12, 13, 20, 21});

  config.frozen_type = 3;
  CHECK_THROWS_WITH_AS(make_chute_scene<3>(config), doctest::Contains("frozen_type = 3"), std::invalid_argument);
  config.dimension = 2;
  CHECK_THROWS_WITH_AS(make_chute_scene<2>(config), doctest::Contains("data-file is 3D only"), std::invalid_argument);
}

TEST_CASE("bad values are refused by name") {
  const auto refused = [](auto make, const SceneConfig& c, const char* name) {
    CHECK_THROWS_WITH_AS(make(c), doctest::Contains(name), std::invalid_argument);
  };
  const auto make_3d = [](const SceneConfig& c) { return make_chute_scene<3>(c); };
  const auto make_2d = [](const SceneConfig& c) { return make_chute_scene<2>(c); };
  SceneConfig c = small_3d(10);
  c.base_thickness = 0.0;
  refused(make_3d, c, "base_thickness must be > 0, got 0");
  c.base_thickness = -1.0;
  refused(make_3d, c, "base_thickness must be > 0, got -1");
  c.base_thickness = 0.3;  // a sparse slice: a sphere falls straight through
  refused(make_3d, c, "base_thickness = 0.3 leaves a hole");
  c = small_3d(10);
  c.length_x = 3.0;
  refused(make_3d, c, "length_x = 3 is too small");
  c = small_3d(10);
  c.length_y = 2.5;
  refused(make_3d, c, "length_y = 2.5 is too small");
  c = small_3d(10);
  c.loose_packing_fraction = 0.4;
  refused(make_3d, c, "loose_packing_fraction = 0.4");
  c.loose_packing_fraction = 0.0;
  refused(make_3d, c, "loose_packing_fraction = 0");
  c = small_3d(10);
  c.base = BaseKind::row;
  refused(make_3d, c, "base = row");
  c = small_3d(10);
  refused(make_2d, c, "dimension = 3");

  SceneConfig d = paper_2d(10);
  d.base_diameter = 0.0;
  refused(make_2d, d, "base_diameter must be > 0, got 0");
  d = paper_2d(10);
  d.length_x = 4.0;
  refused(make_2d, d, "length_x = 4 is too small for a row base of base_diameter = 2");
  d = paper_2d(10);
  d.loose_packing_fraction = 0.55;
  refused(make_2d, d, "loose_packing_fraction = 0.55");
  d = paper_2d(10);
  d.base = BaseKind::rcp_slice;
  refused(make_2d, d, "base = rcp-slice");

  RandomClosePackingSpec spec;
  spec.length_x = 3.5;
  spec.length_y = 5.0;
  spec.count = 500;
  CHECK_THROWS_WITH_AS(make_random_close_packing(spec), doctest::Contains("length_x = 3.5"), std::invalid_argument);
  spec.length_x = 5.0;
  spec.count = 10;
  CHECK_THROWS_WITH_AS(make_random_close_packing(spec), doctest::Contains("count = 10 is too few"), std::invalid_argument);
}
