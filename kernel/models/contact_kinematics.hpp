// What a contact law sees of one touching pair, and what it gives back.
//
// Convention (the paper's): particle 1 = slot i, particle 2 = slot j, r12 = r_i - r_j points from
// j to i; force is the force on i, and j receives its negative (Newton's third law). Torques are
// given for both, since they differ when radii differ.
#pragma once

#include "soa/vec3.hpp"

namespace dem {

// R is double, or Double8 / Double4 for eight or four contacts at once (kernel/simd_double8.hpp,
// kernel/simd_double4.hpp).
template <class R>
struct ContactKinematicsT {
  Vec3T<R> r12;      // r_i - r_j (minimum image)
  R dist_sq;         // |r12|^2, already known to be below (R_i + R_j)^2
  R radius_i, radius_j;
  R inv_mass_i, inv_mass_j;  // 0 for frozen particles
  Vec3T<R> v12;      // v_i - v_j
  Vec3T<R> omega_i, omega_j;
};

template <class R>
struct ContactResultT {
  Vec3T<R> force_i;
  Vec3T<R> torque_i;
  Vec3T<R> torque_j;
};

using ContactKinematics = ContactKinematicsT<double>;
using ContactResult = ContactResultT<double>;

enum class ForceShape { linear, hertz };

}  // namespace dem
