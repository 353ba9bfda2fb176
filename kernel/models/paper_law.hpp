// The contact law of Ertas, Grest, Halsey, Levine, Silbert, "Gravity-driven Dense Granular Flows"
// (Cundall-Strack with an elastic tangential displacement kept for the whole contact), Eqs. 1-6:
//
//   delta = d - |r12|                                              (1)
//   v_n   = (v12 . r^12) r^12                                       (2)
//   v_t   = v12 - v_n - (w1 + w2) x r12 / 2                         (3)
//   du_t/dt = v_t - (u_t . v12) r12 / |r12|^2,  u_t = 0 at contact  (4)
//   F_n = k_n f(delta/d) (delta r^12 - tau_n v_n)                    (5)
//   F_t = k_s f(delta/d) (-u_t - tau_s v_t),  |F_t| <= mu |F_n|      (6)
//
// with f = 1 (damped linear spring) or sqrt (Hertz). Units are the paper's: d = m = g = 1.
// For unequal radii d becomes R_i + R_j and r12/2 becomes the lever R_i r12 / (R_i + R_j) (and
// R_j r12 / (R_i + R_j) for j); both reduce to the paper's text for identical particles.
//
// Time discretisation of (4): u_t advances by dt times the rate evaluated with the mid-step
// velocities and end-of-step positions the velocity-Verlet force call sees; the O(dt^2) normal
// component that a finite step leaves is then removed, so u_t stays in the tangent plane as the
// continuous equation guarantees. The Coulomb cap truncates u_t so that the capped force is
// exactly reproduced: u_t = -F_t / (k_s f) - tau_s v_t.
//
// Compile-time traits: Friction = false (mu = 0) removes the tangential force, the history and the
// torque; TangentialDamping = false (tau_s = 0, Table I) removes the tangential dashpot.
#pragma once

#include <cmath>

#include "contact_kinematics.hpp"

namespace dem {

template <ForceShape Shape, bool Friction, bool TangentialDamping>
struct PaperLaw {
  static constexpr bool k_has_history = Friction;
  static constexpr bool k_makes_torque = Friction;
  static constexpr ForceShape k_shape = Shape;

  double k_n = 0.0, k_s = 0.0, tau_n = 0.0, tau_s = 0.0, mu = 0.0;

  // flops: ~60 for the normal part, ~90 more with friction; no memory traffic of its own.
  template <bool UpdateHistory>
  void evaluate(const ContactKinematics& c, Vec3& u_t, double dt, ContactResult& out) const {
    const double dist = std::sqrt(c.dist_sq);
    const double inv_dist = 1.0 / dist;
    const double contact_diameter = c.radius_i + c.radius_j;
    const double delta = contact_diameter - dist;                       // (1)
    const Vec3 n = c.r12 * inv_dist;
    const Vec3 v_n = dot(c.v12, n) * n;                                  // (2)
    double f = 1.0;
    if constexpr (Shape == ForceShape::hertz) f = std::sqrt(delta / contact_diameter);
    const Vec3 force_n = (k_n * f) * (delta * n - tau_n * v_n);          // (5)
    out.force_i = force_n;
    if constexpr (Friction) {
      const double lever_i = c.radius_i / contact_diameter;
      const double lever_j = c.radius_j / contact_diameter;
      const Vec3 spin = lever_i * c.omega_i + lever_j * c.omega_j;
      const Vec3 v_t = c.v12 - v_n - cross(spin, c.r12);                 // (3)
      Vec3 u = u_t;
      if constexpr (UpdateHistory) {
        u += dt * (v_t - (dot(u, c.v12) * inv_dist * inv_dist) * c.r12);  // (4)
        u -= dot(u, n) * n;
      }
      const double k_s_f = k_s * f;
      Vec3 force_t = -k_s_f * u;                                         // (6)
      if constexpr (TangentialDamping) force_t -= (k_s_f * tau_s) * v_t;
      const double limit_sq = mu * mu * dot(force_n, force_n);
      const double force_t_sq = dot(force_t, force_t);
      if (force_t_sq > limit_sq) {
        force_t *= std::sqrt(limit_sq / force_t_sq);
        if constexpr (UpdateHistory) {
          u = (-1.0 / k_s_f) * force_t;
          if constexpr (TangentialDamping) u -= tau_s * v_t;
        }
      }
      if constexpr (UpdateHistory) u_t = u;
      out.force_i += force_t;
      const Vec3 r_cross_f = cross(c.r12, force_t);
      out.torque_i = -lever_i * r_cross_f;
      out.torque_j = -lever_j * r_cross_f;
    }
  }

  // Elastic energy stored in the normal spring (used by energy-conservation checks).
  double normal_energy(double delta, double radius_i, double radius_j) const {
    if constexpr (Shape == ForceShape::hertz) return 0.4 * k_n * delta * delta * std::sqrt(delta / (radius_i + radius_j));
    return 0.5 * k_n * delta * delta;
  }
};

}  // namespace dem
