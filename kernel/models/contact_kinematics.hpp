// What a contact law sees of one touching pair, and what it gives back.
//
// Convention (the paper's): particle 1 = slot i, particle 2 = slot j, r12 = r_i - r_j points from
// j to i; force is the force on i, and j receives its negative (Newton's third law). Torques are
// given for both, since they differ when radii differ.
#pragma once

#include "soa/vec3.hpp"

namespace dem {

struct ContactKinematics {
  Vec3 r12;          // r_i - r_j (minimum image)
  double dist_sq;    // |r12|^2, already known to be below (R_i + R_j)^2
  double radius_i, radius_j;
  double inv_mass_i, inv_mass_j;  // 0 for frozen particles
  Vec3 v12;          // v_i - v_j
  Vec3 omega_i, omega_j;
};

struct ContactResult {
  Vec3 force_i;
  Vec3 torque_i;
  Vec3 torque_j;
};

enum class ForceShape { linear, hertz };

}  // namespace dem
