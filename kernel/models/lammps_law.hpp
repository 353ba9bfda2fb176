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

  // Written once for R = double, Double8 and Double4; the Coulomb cap is a lane-wise select. Always
  // inlined, as PaperLaw::evaluate (there: why).
  template <bool UpdateHistory, class R>
  [[gnu::always_inline]] inline void evaluate(const ContactKinematicsT<R>& c, Vec3T<R>& shear, double dt,
                                              ContactResultT<R>& out) const {
    using std::fabs;
    using std::sqrt;
    const R dist = sqrt(c.dist_sq);
    const R inv_dist = R(1.0) / dist;
    const R inv_dist_sq = inv_dist * inv_dist;
    const R radius_sum = c.radius_i + c.radius_j;
    const R v12_dot_r = dot(c.v12, c.r12);
    const Vec3T<R> v_n = (v12_dot_r * inv_dist_sq) * c.r12;
    const R m_eff = R(1.0) / (c.inv_mass_i + c.inv_mass_j);
    R normal_scalar = R(k_n) * (radius_sum - dist) * inv_dist - m_eff * R(gamma_n) * v12_dot_r * inv_dist_sq;
    R hertz = R(1.0);
    if constexpr (Shape == ForceShape::hertz) {
      hertz = sqrt((radius_sum - dist) * c.radius_i * c.radius_j / radius_sum);
      normal_scalar = normal_scalar * hertz;
    }
    out.force_i = normal_scalar * c.r12;
    if constexpr (Friction) {
      const Vec3T<R> spin = inv_dist * (c.radius_i * c.omega_i + c.radius_j * c.omega_j);
      const Vec3T<R> v_t = c.v12 - v_n - cross(spin, c.r12);
      Vec3T<R> s = shear;
      if constexpr (UpdateHistory) s += R(dt) * v_t;
      const auto had_displacement = dot(s, s) != R(0.0);  // before the projection, as LAMMPS tests it
      if constexpr (UpdateHistory) s -= (dot(s, c.r12) * inv_dist_sq) * c.r12;
      const R damp_t = TangentialDamping ? m_eff * R(gamma_t) : R(0.0);
      Vec3T<R> force_t = -hertz * (R(k_t) * s + damp_t * v_t);
      const R limit = R(mu) * fabs(normal_scalar * dist);
      const R force_t_sq = dot(force_t, force_t);
      const auto capped = force_t_sq > limit * limit;
      const R ratio = select(capped, limit / sqrt(force_t_sq), R(1.0));
      if constexpr (UpdateHistory) {
        const Vec3T<R> damp_part = (damp_t / R(k_t)) * v_t;
        s = select(capped & had_displacement, ratio * (s + damp_part) - damp_part, s);
      }
      force_t = select(capped, select(had_displacement, ratio * force_t, Vec3T<R>{}), force_t);
      if constexpr (UpdateHistory) shear = s;
      out.force_i += force_t;
      const Vec3T<R> n_cross_f = inv_dist * cross(c.r12, force_t);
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
