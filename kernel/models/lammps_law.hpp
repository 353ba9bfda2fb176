// The LAMMPS parametrisation of the same Cundall-Strack law (pair styles gran/hooke/history and
// gran/hertz/history, as documented by LAMMPS), so a scene can be compared with LAMMPS force for
// force. Differences from PaperLaw, all of them LAMMPS's definitions:
//   - damping is m_eff * gamma_n * v_n with m_eff = m_i m_j / (m_i + m_j); with a frozen partner,
//     m_eff is the mobile particle's mass (inv_mass = 0 for frozen particles gives exactly that);
//   - the Hertz factor is sqrt(delta R_i R_j / (R_i + R_j)) instead of sqrt(delta / d);
//   - the spin term uses (R_i w_i + R_j w_j) x r^12 instead of (w_i + w_j) x r12 / 2;
//   - history: the shear displacement accumulates v_t dt, then its normal part is removed; the
//     tangential force -(k_t s + m_eff gamma_t v_t) [times the Hertz factor] is capped at
//     mu |F_n| with |F_n| including damping; when capped, the displacement is rescaled so that it
//     reproduces the capped force (or the force is zeroed if the displacement was zero);
//   - torques are -R_i (r^12 x F_t) and -R_j (r^12 x F_t).
#pragma once

#include <cmath>

#include "contact_kinematics.hpp"

namespace dem {

template <ForceShape Shape, bool Friction, bool TangentialDamping>
struct LammpsLaw {
  static constexpr bool k_has_history = Friction;
  static constexpr bool k_makes_torque = Friction;
  static constexpr ForceShape k_shape = Shape;

  double k_n = 0.0, k_t = 0.0, gamma_n = 0.0, gamma_t = 0.0, mu = 0.0;

  template <bool UpdateHistory>
  void evaluate(const ContactKinematics& c, Vec3& shear, double dt, ContactResult& out) const {
    const double dist = std::sqrt(c.dist_sq);
    const double inv_dist = 1.0 / dist;
    const double inv_dist_sq = inv_dist * inv_dist;
    const double radius_sum = c.radius_i + c.radius_j;
    const double v12_dot_r = dot(c.v12, c.r12);
    const Vec3 v_n = (v12_dot_r * inv_dist_sq) * c.r12;
    const double m_eff = 1.0 / (c.inv_mass_i + c.inv_mass_j);
    double normal_scalar = k_n * (radius_sum - dist) * inv_dist - m_eff * gamma_n * v12_dot_r * inv_dist_sq;
    double hertz = 1.0;
    if constexpr (Shape == ForceShape::hertz) {
      hertz = std::sqrt((radius_sum - dist) * c.radius_i * c.radius_j / radius_sum);
      normal_scalar *= hertz;
    }
    out.force_i = normal_scalar * c.r12;
    if constexpr (Friction) {
      const Vec3 spin = inv_dist * (c.radius_i * c.omega_i + c.radius_j * c.omega_j);
      const Vec3 v_t = c.v12 - v_n - cross(spin, c.r12);
      Vec3 s = shear;
      if constexpr (UpdateHistory) s += dt * v_t;
      const bool had_displacement = dot(s, s) != 0.0;  // before the projection, as LAMMPS tests it
      if constexpr (UpdateHistory) s -= (dot(s, c.r12) * inv_dist_sq) * c.r12;
      const double damp_t = TangentialDamping ? m_eff * gamma_t : 0.0;
      Vec3 force_t = -hertz * (k_t * s + damp_t * v_t);
      const double limit = mu * std::fabs(normal_scalar * dist);
      const double force_t_sq = dot(force_t, force_t);
      if (force_t_sq > limit * limit) {  // squares: no square root unless the contact slides
        if (had_displacement) {
          const double ratio = limit / std::sqrt(force_t_sq);
          if constexpr (UpdateHistory) {
            const Vec3 damp_part = (damp_t / k_t) * v_t;
            s = ratio * (s + damp_part) - damp_part;
          }
          force_t *= ratio;
        } else {
          force_t = Vec3{};
        }
      }
      if constexpr (UpdateHistory) shear = s;
      out.force_i += force_t;
      const Vec3 n_cross_f = inv_dist * cross(c.r12, force_t);
      out.torque_i = -c.radius_i * n_cross_f;
      out.torque_j = -c.radius_j * n_cross_f;
    }
  }

  double normal_energy(double delta, double radius_i, double radius_j) const {
    if constexpr (Shape == ForceShape::hertz)
      return 0.4 * k_n * delta * delta * std::sqrt(delta * radius_i * radius_j / (radius_i + radius_j));
    return 0.5 * k_n * delta * delta;
  }
};

}  // namespace dem
