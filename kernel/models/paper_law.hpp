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
// The law is written over a number type R (double, or eight or four contacts in a Double8 or
// Double4).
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

  // Written once for R = double, Double8 and Double4; the Coulomb cap is a lane-wise select.
  // flops: ~60 for the normal part, ~90 more with friction; no memory traffic of its own.
  // Always inlined: called out of line (GCC's choice for the Double8 form), the kinematics and
  // results pass through the stack, 20 vectors each way.
  template <bool UpdateHistory, class R>
  [[gnu::always_inline]] inline void evaluate(const ContactKinematicsT<R>& c, Vec3T<R>& u_t, double dt,
                                              ContactResultT<R>& out) const {
    using std::sqrt;
    const R dist = sqrt(c.dist_sq);
    const R inv_dist = R(1.0) / dist;
    const R contact_diameter = c.radius_i + c.radius_j;
    const R delta = contact_diameter - dist;                             // (1)
    const Vec3T<R> n = c.r12 * inv_dist;
    const Vec3T<R> v_n = dot(c.v12, n) * n;                              // (2)
    R f = R(1.0);
    if constexpr (Shape == ForceShape::hertz) f = sqrt(delta / contact_diameter);
    const Vec3T<R> force_n = (R(k_n) * f) * (delta * n - R(tau_n) * v_n);  // (5)
    out.force_i = force_n;
    if constexpr (Friction) {
      const R lever_i = c.radius_i / contact_diameter;
      const R lever_j = c.radius_j / contact_diameter;
      const Vec3T<R> spin = lever_i * c.omega_i + lever_j * c.omega_j;
      const Vec3T<R> v_t = c.v12 - v_n - cross(spin, c.r12);             // (3)
      Vec3T<R> u = u_t;
      if constexpr (UpdateHistory) {
        u += R(dt) * (v_t - (dot(u, c.v12) * inv_dist * inv_dist) * c.r12);  // (4)
        u -= dot(u, n) * n;
      }
      const R k_s_f = R(k_s) * f;
      Vec3T<R> force_t = -k_s_f * u;                                     // (6)
      if constexpr (TangentialDamping) force_t -= (k_s_f * R(tau_s)) * v_t;
      const R limit_sq = R(mu * mu) * dot(force_n, force_n);
      const R force_t_sq = dot(force_t, force_t);
      const auto capped = force_t_sq > limit_sq;
      force_t = select(capped, sqrt(limit_sq / force_t_sq) * force_t, force_t);
      if constexpr (UpdateHistory) {
        Vec3T<R> truncated = (R(-1.0) / k_s_f) * force_t;
        if constexpr (TangentialDamping) truncated -= R(tau_s) * v_t;
        u_t = select(capped, truncated, u);
      }
      out.force_i += force_t;
      const Vec3T<R> r_cross_f = cross(c.r12, force_t);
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
