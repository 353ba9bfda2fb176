// Builds the paper's chute scenes (see chute_scenes.hpp): the base, then the flowing particles,
// then the report measured from what was built.
#include "tools/chute/chute_scenes.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <numbers>
#include <random>
#include <stdexcept>
#include <string>

#include "io/lammps_data.hpp"
#include "io/memory_budget.hpp"
#include "kernel/primitives/exact_text.hpp"
#include "kernel/primitives/periodic_box.hpp"
#include "scenes/random_close_packing.hpp"
#include "scenes/unit_interval.hpp"

namespace dem {

namespace {

// Random sequential insertion jams at 0.38 (3D) and 0.547 (2D); these caps keep it quick.
constexpr double k_max_loose_fraction_3d = 0.35;
constexpr double k_max_loose_fraction_2d = 0.5;
// The slab cut from the packing keeps this much packing above it, so that it never meets its own
// periodic image in z and the packing is a bulk one (correlations die out within ~2 d).
constexpr double k_packing_margin = 2.5;
constexpr double k_hole_sample = 0.025;  // spacing of the hole measure's sample points, in d
constexpr double k_hole_reach = 3.0;     // base particles farther than this from a point are not looked at

[[noreturn]] void refuse(const std::string& what) { throw std::invalid_argument("scene: " + what); }

// 3D rcp_slice base: spheres with centres in [0, base_thickness) of a packing periodic in x and
// y with the chute's lengths, moved down so that the lowest centre is at z = 0. Returns the
// packing's packing fraction.
double add_rcp_slice_base(ParticleColumns<3>& p, const SceneConfig& config) {
  const double thickness = config.base_thickness;
  RandomClosePackingSpec spec;
  spec.length_x = config.length_x;
  spec.length_y = config.length_y;
  spec.count = random_close_packing_count(config.length_x, config.length_y, thickness + k_packing_margin);
  spec.seed = config.seed;
  const RandomClosePacking packing = make_random_close_packing(spec);
  std::vector<Vec3> slab;
  for (const Vec3& c : packing.centres)
    if (c.z < thickness) slab.push_back(c);
  if (slab.empty()) refuse("base_thickness = " + exact_text(thickness) + " cuts no sphere from the packing");
  double lowest = slab.front().z;
  for (const Vec3& c : slab) lowest = std::min(lowest, c.z);
  for (const Vec3& c : slab) {
    const ParticleIndex i = p.add(ParticleId{static_cast<std::uint32_t>(p.size())}, c.x, c.y, c.z - lowest, 1.0, 1.0);
    p.freeze(i);
  }
  return packing.packing_fraction;
}

// 2D row base: n = round(L_x / D) disks of diameter D, centres L_x / n apart at z = 0.
void add_row_base(ParticleColumns<2>& p, const SceneConfig& config) {
  const double diameter = config.base_diameter;
  const long count = std::lround(config.length_x / diameter);
  const double spacing = config.length_x / static_cast<double>(count);
  for (long k = 0; k < count; ++k) {
    const double x = (static_cast<double>(k) + 0.5) * spacing;
    p.freeze(p.add(ParticleId{static_cast<std::uint32_t>(p.size())}, x, 0.0, 0.0, diameter, diameter * diameter));
  }
}

// Random sequential insertion of `flowing` unit particles, centres uniform in x (and y) and in
// z over [floor_z + 1/2, floor_z + 1/2 + H], H = N v / (phi A): phi counts the slab the centres
// may take. (Counting the particles' whole extent, H + 1, instead was rejected: insertion against
// a wall stalls well below the bulk limit, so a thin fill at 0.35 could not be placed.) A grid
// of cells at least 1 d wide holds the placed centres; a try looks at the 3 x 3 (x 3) cells
// around its own.
template <int Dim>
void add_loose_fill(ParticleColumns<Dim>& p, const SceneConfig& config, double floor_z) {
  const std::size_t n = config.flowing;
  if (n == 0) return;
  const double lx = config.length_x, ly = Dim == 3 ? config.length_y : 1.0;
  const double area = Dim == 3 ? lx * ly : lx;
  const double per_particle = Dim == 3 ? std::numbers::pi / 6.0 : std::numbers::pi / 4.0;
  const double z_low = floor_z + 0.5;
  const double z_span = static_cast<double>(n) * per_particle / (config.loose_packing_fraction * area);

  const int nx = std::max(1, static_cast<int>(lx)), ny = Dim == 3 ? std::max(1, static_cast<int>(ly)) : 1;
  const int nz = std::max(1, static_cast<int>(z_span));
  const auto cell_of = [&](const Vec3& c) {
    const int kx = std::min(nx - 1, static_cast<int>(c.x / lx * nx));
    const int ky = Dim == 3 ? std::min(ny - 1, static_cast<int>(c.y / ly * ny)) : 0;
    const int kz = std::clamp(static_cast<int>((c.z - z_low) / z_span * nz), 0, nz - 1);
    return std::array<int, 3>{kx, ky, kz};
  };
  std::vector<std::int32_t> head(static_cast<std::size_t>(nx) * ny * nz, -1), next;
  std::vector<Vec3> placed;
  placed.reserve(n);
  next.reserve(n);

  std::mt19937_64 rng(config.seed ^ 0x9e3779b97f4a7c15ULL);  // a stream apart from the base's
  const std::uint64_t max_tries = 10000 * static_cast<std::uint64_t>(n) + 1000000;
  std::uint64_t tries = 0;
  while (placed.size() < n) {
    if (++tries > max_tries)
      refuse("could place only " + std::to_string(placed.size()) + " of flowing = " + std::to_string(n) +
             " particles at loose_packing_fraction = " + exact_text(config.loose_packing_fraction));
    Vec3 c{unit_interval(rng) * lx, 0.0, 0.0};
    if constexpr (Dim == 3) c.y = unit_interval(rng) * ly;
    c.z = z_low + unit_interval(rng) * z_span;
    const std::array<int, 3> home = cell_of(c);
    bool free = true;
    for (int dx = -1; dx <= 1 && free; ++dx)
      for (int dy = Dim == 3 ? -1 : 0; dy <= (Dim == 3 ? 1 : 0) && free; ++dy)
        for (int dz = -1; dz <= 1 && free; ++dz) {
          const int kz = home[2] + dz;
          if (kz < 0 || kz >= nz) continue;
          const int kx = (home[0] + dx + nx) % nx, ky = (home[1] + dy + ny) % ny;
          for (std::int32_t j = head[(static_cast<std::size_t>(kx) * ny + ky) * nz + kz]; j >= 0 && free; j = next[j]) {
            const Vec3& q = placed[static_cast<std::size_t>(j)];
            const double rx = PeriodicBox::min_image(c.x - q.x, lx);
            const double ry = Dim == 3 ? PeriodicBox::min_image(c.y - q.y, ly) : 0.0, rz = c.z - q.z;
            free = rx * rx + ry * ry + rz * rz >= 1.0;
          }
        }
    if (!free) continue;
    const std::size_t k = (static_cast<std::size_t>(home[0]) * ny + home[1]) * nz + home[2];
    next.push_back(head[k]);
    head[k] = static_cast<std::int32_t>(placed.size());
    placed.push_back(c);
  }
  for (const Vec3& c : placed) p.add(ParticleId{static_cast<std::uint32_t>(p.size())}, c.x, c.y, c.z, 1.0, 1.0);
}

// Counts, heights and holes, measured from the particles as built.
template <int Dim>
ChuteSceneReport measure(const ParticleColumns<Dim>& p, const PeriodicBox& box) {
  ChuteSceneReport r;
  r.base_top = -std::numeric_limits<double>::infinity();
  double fill_top = -std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < p.size(); ++i) {
    const double top = p.pos_z[i] + p.radius[i];
    if (p.frozen[i]) {
      ++r.base_particles;
      r.base_top = std::max(r.base_top, top);
    } else {
      ++r.flowing_particles;
      fill_top = std::max(fill_top, top);
    }
  }
  r.fill_top = r.flowing_particles > 0 ? fill_top : r.base_top;
  const double area = Dim == 3 ? box.length_x * box.length_y : box.length_x;
  r.base_areal_density = static_cast<double>(r.base_particles) / area;
  r.base_hole_diameter = base_hole_diameter(p, box);
  return r;
}

void check_hole(const ChuteSceneReport& r, const std::string& base_value) {
  if (r.base_hole_diameter < 1.0) return;
  char diameter[32];  // measured on a grid of 0.025 d: three digits say all it knows
  std::snprintf(diameter, sizeof diameter, "%.3g", r.base_hole_diameter);
  refuse(base_value + " leaves a hole in the base through which a particle of diameter " + diameter +
         " d falls straight down; flowing particles (1 d) would fall through");
}

ChuteScene<3> data_file_scene(const SceneConfig& config) {
  LammpsData data = read_lammps_data(config.data_file, config.frozen_type);
  if (data.frozen == 0)
    refuse("frozen_type = " + std::to_string(config.frozen_type) + " matches no atom of data_file '" +
           config.data_file + "': the chute would have no base");
  ChuteScene<3> scene{std::move(data.particles), data.box, {}};
  scene.report = measure(scene.particles, scene.box);
  if (data.frozen_with_velocity > 0)
    scene.report.warnings.push_back(std::to_string(data.frozen_with_velocity) + " frozen atoms of '" +
                                    config.data_file + "' have non-zero velocities; they are set to rest");
  if (data.box.length_x != config.length_x || data.box.length_y != config.length_y)
    scene.report.warnings.push_back("the box of '" + config.data_file + "' (" + exact_text(data.box.length_x) + " x " +
                                    exact_text(data.box.length_y) + ") is used, not length_x x length_y (" +
                                    exact_text(config.length_x) + " x " + exact_text(config.length_y) + ")");
  return scene;
}

template <int Dim>
void validate(const SceneConfig& c) {
  if (c.dimension != Dim) refuse("dimension = " + std::to_string(c.dimension) + " in a " + std::to_string(Dim) + "D scene");
  if (c.start == StartKind::data_file) {
    if (Dim == 2) refuse("start = data-file is 3D only (LAMMPS 2D runs lie in x-y, ours in x-z)");
    return;
  }
  if (!(std::isfinite(c.length_x) && c.length_x > 0.0)) refuse("length_x must be > 0, got " + exact_text(c.length_x));
  if (Dim == 3 && !(std::isfinite(c.length_y) && c.length_y > 0.0))
    refuse("length_y must be > 0, got " + exact_text(c.length_y));
  if (Dim == 3) {
    if (c.base != BaseKind::rcp_slice) refuse("base = row is a 2D base; 3D uses rcp-slice");
    if (!(std::isfinite(c.base_thickness) && c.base_thickness > 0.0))
      refuse("base_thickness must be > 0, got " + exact_text(c.base_thickness));
    if (c.length_x < 4.0) refuse("length_x = " + exact_text(c.length_x) + " is too small for an rcp-slice base (needs >= 4 d)");
    if (c.length_y < 4.0) refuse("length_y = " + exact_text(c.length_y) + " is too small for an rcp-slice base (needs >= 4 d)");
  } else {
    if (c.base != BaseKind::row) refuse("base = rcp-slice is a 3D base; 2D uses row");
    if (!(std::isfinite(c.base_diameter) && c.base_diameter > 0.0))
      refuse("base_diameter must be > 0, got " + exact_text(c.base_diameter));
    if (c.length_x < 3.0 || std::lround(c.length_x / c.base_diameter) < 3)
      refuse("length_x = " + exact_text(c.length_x) + " is too small for a row base of base_diameter = " +
             exact_text(c.base_diameter) + " (needs >= 3 d and >= 3 disks)");
  }
  const double cap = Dim == 3 ? k_max_loose_fraction_3d : k_max_loose_fraction_2d;
  if (!(c.loose_packing_fraction > 0.0 && c.loose_packing_fraction <= cap))
    refuse("loose_packing_fraction = " + exact_text(c.loose_packing_fraction) + " is outside (0, " + exact_text(cap) +
           "]: random insertion stalls near " + (Dim == 3 ? "0.38" : "0.55") + " in " + std::to_string(Dim) + "D");
  if (c.flowing > std::numeric_limits<std::uint32_t>::max() / 2)
    refuse("flowing = " + std::to_string(c.flowing) + " is more particles than 32-bit ids can number");
}

}  // namespace

template <int Dim>
ChuteScene<Dim> make_chute_scene(const SceneConfig& config) {
  validate<Dim>(config);
  if constexpr (Dim == 3) {
    if (config.start == StartKind::data_file) return data_file_scene(config);
  }
  ChuteScene<Dim> scene;
  scene.box = PeriodicBox(config.length_x, Dim == 3 ? config.length_y : 1.0);
  double packing_fraction = 0.0;
  if constexpr (Dim == 3)
    packing_fraction = add_rcp_slice_base(scene.particles, config);
  else
    add_row_base(scene.particles, config);
  const ChuteSceneReport base = measure(scene.particles, scene.box);
  check_hole(base, Dim == 3 ? "base_thickness = " + exact_text(config.base_thickness)
                            : "base_diameter = " + exact_text(config.base_diameter) + " on length_x = " + exact_text(config.length_x));
  add_loose_fill(scene.particles, config, base.base_top);
  scene.report = measure(scene.particles, scene.box);
  scene.report.rcp_packing_fraction = packing_fraction;
  return scene;
}

template <int Dim>
double base_hole_diameter(const ParticleColumns<Dim>& p, const PeriodicBox& box) {
  const double lx = box.length_x, ly = Dim == 3 ? box.length_y : 1.0;
  // Projected base centres binned in cells about 1 d wide (x, and y in 3D).
  const int nx = std::max(1, static_cast<int>(lx)), ny = Dim == 3 ? std::max(1, static_cast<int>(ly)) : 1;
  std::vector<std::vector<ParticleIndex>> cells(static_cast<std::size_t>(nx) * ny);
  double widest = 0.0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (!p.frozen[i]) continue;
    const int kx = std::min(nx - 1, static_cast<int>(p.pos_x[i] / lx * nx));
    const int ky = Dim == 3 ? std::min(ny - 1, static_cast<int>(p.pos_y[i] / ly * ny)) : 0;
    cells[static_cast<std::size_t>(kx) * ny + ky].push_back(static_cast<ParticleIndex>(i));
    widest = std::max(widest, 2.0 * p.radius[i]);
  }
  // Base particles beyond the cells looked at are > k_hole_reach away: their term exceeds this.
  const double beyond = 2.0 * k_hole_reach - widest;
  const int reach_x = static_cast<int>(std::ceil(k_hole_reach * nx / lx));
  const int reach_y = Dim == 3 ? static_cast<int>(std::ceil(k_hole_reach * ny / ly)) : 0;
  const int samples_x = static_cast<int>(std::ceil(lx / k_hole_sample));
  const int samples_y = Dim == 3 ? static_cast<int>(std::ceil(ly / k_hole_sample)) : 1;
  double hole = -std::numeric_limits<double>::infinity();
  for (int sx = 0; sx < samples_x; ++sx)
    for (int sy = 0; sy < samples_y; ++sy) {
      const double x = (sx + 0.5) * lx / samples_x, y = Dim == 3 ? (sy + 0.5) * ly / samples_y : 0.0;
      const int kx = std::min(nx - 1, static_cast<int>(x / lx * nx)), ky = std::min(ny - 1, static_cast<int>(y / ly * ny));
      double passing = beyond;  // the largest diameter that passes every base particle seen so far
      for (int dx = -reach_x; dx <= reach_x; ++dx)
        for (int dy = -reach_y; dy <= reach_y; ++dy) {
          const int cx = ((kx + dx) % nx + nx) % nx, cy = ((ky + dy) % ny + ny) % ny;
          for (const ParticleIndex j : cells[static_cast<std::size_t>(cx) * ny + cy]) {
            const double rx = PeriodicBox::min_image(x - p.pos_x[j], lx), ry = Dim == 3 ? PeriodicBox::min_image(y - p.pos_y[j], ly) : 0.0;
            passing = std::min(passing, 2.0 * std::sqrt(rx * rx + ry * ry) - 2.0 * p.radius[j]);
          }
        }
      hole = std::max(hole, passing);
    }
  return hole;
}

void check_scene_memory(const SceneConfig& s) {
  if (s.start != StartKind::loose) return;
  const double base = s.dimension == 3 ? s.length_x * s.length_y * s.base_thickness * 0.64 / (M_PI / 6.0)
                                       : s.length_x / s.base_diameter;
  check_memory_for(static_cast<double>(s.flowing) + base, k_simulation_bytes_per_particle,
                   "scene.flowing = " + std::to_string(s.flowing));
}

template ChuteScene<2> make_chute_scene<2>(const SceneConfig&);
template ChuteScene<3> make_chute_scene<3>(const SceneConfig&);
template double base_hole_diameter<2>(const ParticleColumns<2>&, const PeriodicBox&);
template double base_hole_diameter<3>(const ParticleColumns<3>&, const PeriodicBox&);

}  // namespace dem
