// A periodic random close packing of identical frictionless spheres of diameter 1 (units of d),
// the material the paper's 3D chute base is cut from ("a cross-section of a random close packing
// of identical spheres").
//
// Method (the jamming protocol of O'Hern, Silbert, Liu and Nagel, PRE 68, 011306 (2003)): spheres
// repel by the harmonic overlap energy U = sum over touching pairs of (1 - r)^2 / 2. Start from
// uniformly random centres (overlaps and all) at packing fraction 0.55 and minimise U (FIRE). Then
// step the packing fraction up or down, minimising after each step: up while the minimum has
// U = 0 (unjammed), down while it has U > 0 (jammed), halving the step at each reversal, until the
// step is below 1e-3 of the packing fraction, and end on a jammed state. Monodisperse spheres
// jam there at phi = 0.635 +- 0.002 (0.631-0.639 over 16 seeds of ~900 spheres).
//
// The lateral lengths are fixed (the base must tile the chute's periodic cell without a seam), so
// the packing fraction is stepped by shrinking or stretching z alone, an affine strain of a few
// per cent on an isotropic packing. A diameter-growth protocol was rejected: it ends at a diameter
// fixed by the jamming point, and scaling that back to d = 1 would change L_x and L_y.
//
// Deterministic for a seed: the generator is std::mt19937_64 (fully specified by the standard)
// and doubles come from its bits directly, not from a library distribution (whose algorithm
// differs between standard libraries); the minimiser is serial and sums in a fixed order. Bitwise
// equality across compilers or instruction sets (FMA contraction) is not promised.
//
// Cost: ~30k minimiser steps of ~30 ns per sphere; about 1 s for the paper's 18.6 x 9.3 d cell
// (873 spheres, 4.1 d tall).
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "soa/vec3.hpp"

namespace dem {

struct RandomClosePackingSpec {
  std::size_t count = 0;                   // spheres, diameter 1
  double length_x = 0.0, length_y = 0.0;   // periodic and fixed; each at least 4 d
  std::uint64_t seed = 1;
};

struct RandomClosePacking {
  std::vector<Vec3> centres;               // in [0, L_x) x [0, L_y) x [0, L_z)
  double length_x = 0.0, length_y = 0.0;
  double length_z = 0.0;                   // the jammed height: count pi/6 / (phi L_x L_y)
  double packing_fraction = 0.0;           // count (pi / 6) / (L_x L_y L_z)
  double max_overlap = 0.0;                // largest 1 - r over pairs (in d): tiny, as the packing is just jammed
  double energy_per_sphere = 0.0;          // relaxed U / count: > 0, the sign of jamming
  std::size_t minimiser_steps = 0;         // FIRE steps in all, for reports
};

// The packing fraction is an outcome, so with L_x and L_y fixed the jammed height L_z is one too
// (random_close_packing_count sizes a request). Throws std::invalid_argument naming the value for
// a length below 4 d, or a count too small for a packing 4 d tall (the cell list needs three
// cells of 1.2 d across every periodic direction).
RandomClosePacking make_random_close_packing(const RandomClosePackingSpec& spec);

// The sphere count for a packing about `height` tall on length_x x length_y (at phi = 0.64),
// raised if need be to the fewest make_random_close_packing accepts.
std::size_t random_close_packing_count(double length_x, double length_y, double height);

}  // namespace dem
