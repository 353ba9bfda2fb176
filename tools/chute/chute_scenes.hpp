// The paper's chute scenes (Ertas, Grest, Halsey, Levine, Silbert, "Gravity-driven dense granular
// flows"): a frozen rough base and the flowing particles above it, in a cell periodic in x (and y
// in 3D) and open in z. Reduced units, d = m = g = 1: flowing particles have diameter 1, mass 1.
//
// Bases (SceneConfig::base):
//   rcp_slice (3D): the spheres whose centres lie in a slab of height base_thickness cut from a
//     random close packing (scenes/random_close_packing.hpp) made with the chute's own L_x and L_y, so
//     the base is periodic in x and y without a seam. Shifted so that its lowest centre is at
//     z = 0. Diameter 1, mass 1, frozen.
//   row (2D): n = round(L_x / base_diameter) frozen disks of diameter base_diameter (the paper:
//     2 d) at x = (k + 1/2) L_x / n, z = 0: a row that tiles L_x exactly. When L_x is not a
//     multiple of base_diameter, neighbours overlap or part by |L_x / n - base_diameter|, at most
//     base_diameter / (2 n). Mass base_diameter^2 (the flowing disks' areal density; frozen, so
//     it enters no force).
// Starts (SceneConfig::start):
//   loose: `flowing` particles placed by random sequential insertion, without overlap and at
//     rest, centres uniform over a slab of height H = flowing v / (loose_packing_fraction A)
//     starting 1/2 above the base top (v the particle's volume or area, A the cell's area or
//     length). The fill then spans H + 1 d: the paper's 8000 spheres at 0.3 fill 80.7 + 1 d, a
//     packing fraction of 0.296. Insertion stalls near its jamming limit (0.38 in 3D, 0.55 in
//     2D), so the fraction is capped at 0.35 (3D) and 0.5 (2D).
//   data_file (3D only): a LAMMPS data file (io/lammps_data.hpp), atoms of frozen_type frozen.
//     The file's box, ids (LAMMPS atom ids, so dumps compare by id) and order are kept; `flowing`,
//     `base` and the config's lengths are not used (a mismatch of lengths is reported).
// Generated scenes number ids base first, then flowing, consecutively from 0. Everything is
// deterministic for SceneConfig::seed (on one platform and compiler).
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "kernel/primitives/periodic_box.hpp"
#include "soa/particle_columns.hpp"
#include "tools/chute/chute_config.hpp"

namespace dem {

struct ChuteSceneReport {
  std::size_t base_particles = 0;
  std::size_t flowing_particles = 0;
  double base_areal_density = 0.0;  // base particles per d^2 (3D) or per d (2D)
  double base_top = 0.0;            // highest point of the base: max over base particles of z + r
  // Diameter of the largest sphere (disk) that could fall straight down through a gap in the
  // base, to within 0.04 d: <= 0 when the base's shadow covers the plane. rcp_slice and row
  // scenes are refused when it reaches 1.
  double base_hole_diameter = 0.0;
  double fill_top = 0.0;            // highest point of the flowing particles (base_top if none)
  double rcp_packing_fraction = 0.0;  // rcp_slice: the packing the base was cut from; else 0
  std::vector<std::string> warnings;  // things a driver should print (data_file start)
};

template <int Dim>
struct ChuteScene {
  ParticleColumns<Dim> particles;
  PeriodicBox box;
  ChuteSceneReport report;
};

// Builds the scene `config` describes (config.dimension must be Dim). Throws
// std::invalid_argument naming the bad value: a dimension or base kind that does not fit Dim, a
// box too small for the base, base_thickness or base_diameter <= 0, a base with holes a flowing
// particle falls through, a loose_packing_fraction out of (0, cap], more particles than ids.
// A malformed data file throws std::runtime_error from the reader.
template <int Dim>
ChuteScene<Dim> make_chute_scene(const SceneConfig& config);

// Refuses (std::invalid_argument, from io/memory_budget.hpp) a loose scene whose simulation would
// not fit the memory available, before anything is built: its flowing particles and its base
// (3D: a slab cut from a packing at phi ~ 0.64; 2D: a row of touching disks). Other starts are
// checked where their particles are read (the data-file reader) or were already held.
void check_scene_memory(const SceneConfig& config);

// The hole measure of ChuteSceneReport over the frozen particles of `particles`: the largest, over
// points p of the base plane (line in 2D) sampled every 0.025 d, of min over frozen j of
// 2 |p - c_j| - d_j, the projected distance taken by minimum image. A particle of diameter a at
// p falls past base particle j exactly when a <= 2 |p - c_j| - d_j.
template <int Dim>
double base_hole_diameter(const ParticleColumns<Dim>& particles, const PeriodicBox& box);

extern template ChuteScene<2> make_chute_scene<2>(const SceneConfig&);
extern template ChuteScene<3> make_chute_scene<3>(const SceneConfig&);
extern template double base_hole_diameter<2>(const ParticleColumns<2>&, const PeriodicBox&);
extern template double base_hole_diameter<3>(const ParticleColumns<3>&, const PeriodicBox&);

}  // namespace dem
