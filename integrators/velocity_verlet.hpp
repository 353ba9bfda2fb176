// Velocity Verlet for translation and rotation (the kick-drift-kick form of LAMMPS's nve/sphere):
//   first half:  v += dt/2 F/m,  w += dt/2 T/I,  x += dt v   (then wrap x, y into the box)
//   forces at the new positions with the mid-step velocities
//   second half: v += dt/2 F/m,  w += dt/2 T/I
// Frozen particles have inv_mass = inv_inertia = 0 and zero velocity: they are updated by nothing,
// without a branch. Spheres need no orientation for a central-force law, so none is integrated.
//
// The kernels work on a range of slots so the step can run them inside the force stage's parallel
// region, each thread on the slots whose forces it has just reduced (no race: slots are disjoint).
// Between two steps of a run, `between_steps` does the second half of one step, the first half of
// the next and resets the forces to the body force in one sweep: the same operations in the same
// order per particle as separate passes, so the same bits, with one pass over the columns.
// Per particle it reads F, T, 1/m, 1/I, m and x_ref (104 B) and rewrites v, w, x, the image
// counters and F, T (200 B).
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "kernel/primitives/body_force.hpp"
#include "kernel/primitives/displacement.hpp"
#include "kernel/primitives/thread_range.hpp"
#include "soa/particle_columns.hpp"

namespace dem {

template <int Dim>
inline void half_kick(ParticleColumns<Dim>& p, std::size_t i, double half_dt) {
  const double a = half_dt * p.inv_mass[i];
  const double b = half_dt * p.inv_inertia[i];
  p.vel_x[i] += a * p.force_x[i];
  p.vel_z[i] += a * p.force_z[i];
  p.omega_y[i] += b * p.torque_y[i];
  if constexpr (Dim == 3) {
    p.vel_y[i] += a * p.force_y[i];
    p.omega_x[i] += b * p.torque_x[i];
    p.omega_z[i] += b * p.torque_z[i];
  }
}

// Drift; returns the squared displacement from the last neighbour build (in ref's frame).
// Positions are wrapped back into the box only at neighbour builds (as LAMMPS does): between
// builds a particle is a fraction of d outside (skin/2 in the lab frame; in the flow frame the
// flow's carry too, about 0.3 d on data.chute), which the minimum-image convention of the pair
// loop absorbs (it holds for separations up to 1.5 box lengths), and the displacement needs no
// periodic correction.
template <int Dim>
inline double drift(ParticleColumns<Dim>& p, std::size_t i, double dt, const DisplacementReference& ref) {
  p.pos_x[i] += dt * p.vel_x[i];
  p.pos_z[i] += dt * p.vel_z[i];
  if constexpr (Dim == 3) p.pos_y[i] += dt * p.vel_y[i];
  if (ref.flow.active())
    return displacement_sq<Dim, true>(ref.flow, i, p.pos_x[i], p.pos_y[i], p.pos_z[i], ref.x[i], ref.y[i], ref.z[i]);
  return displacement_sq<Dim, false>(ref.flow, i, p.pos_x[i], p.pos_y[i], p.pos_z[i], ref.x[i], ref.y[i], ref.z[i]);
}

// First half of a step on all particles (the first step of a run); returns the largest squared
// displacement since the last neighbour build.
template <int Dim>
double velocity_verlet_first_half(ParticleColumns<Dim>& p, double dt, const DisplacementReference& ref) {
  const std::size_t n = p.size();
  double max_disp_sq = 0.0;
#pragma omp parallel for schedule(static) reduction(max : max_disp_sq)
  for (std::size_t i = 0; i < n; ++i) {
    half_kick(p, i, 0.5 * dt);
    max_disp_sq = std::max(max_disp_sq, drift(p, i, dt, ref));
  }
  return max_disp_sq;
}

// Second half of one step, first half of the next, forces reset, on slots [range). Written over
// restrict column pointers with the frozen test as a select on inv_mass, so that it vectorises; the arithmetic
// per particle is that of half_kick and drift.
template <int Dim, bool InFlowFrame>
double velocity_verlet_between_steps_in(ParticleColumns<Dim>& p, IndexRange range, double dt,
                                        const DisplacementReference& ref, const BodyForce& body) {
  const double half_dt = 0.5 * dt;
  double* __restrict x = p.pos_x.data();
  double* __restrict y = p.pos_y.data();
  double* __restrict z = p.pos_z.data();
  double* __restrict vx = p.vel_x.data();
  double* __restrict vy = p.vel_y.data();
  double* __restrict vz = p.vel_z.data();
  double* __restrict wx = p.omega_x.data();
  double* __restrict wy = p.omega_y.data();
  double* __restrict wz = p.omega_z.data();
  double* __restrict fx = p.force_x.data();
  double* __restrict fy = p.force_y.data();
  double* __restrict fz = p.force_z.data();
  double* __restrict tx = p.torque_x.data();
  double* __restrict ty = p.torque_y.data();
  double* __restrict tz = p.torque_z.data();
  const double* __restrict inv_m = p.inv_mass.data();
  const double* __restrict inv_i = p.inv_inertia.data();
  const double* __restrict mass = p.mass.data();
  const double* __restrict rx = ref.x.data();
  const double* __restrict ry = ref.y.data();
  const double* __restrict rz = ref.z.data();
  const FlowFrame flow = ref.flow;
  double max_disp_sq = 0.0;
#pragma omp simd reduction(max : max_disp_sq)
  for (std::size_t i = range.begin; i < range.end; ++i) {
    const double a = half_dt * inv_m[i], b = half_dt * inv_i[i];
    vx[i] += a * fx[i];
    vz[i] += a * fz[i];
    wy[i] += b * ty[i];
    vx[i] += a * fx[i];
    vz[i] += a * fz[i];
    wy[i] += b * ty[i];
    x[i] += dt * vx[i];
    z[i] += dt * vz[i];
    if constexpr (Dim == 3) {
      vy[i] += a * fy[i];
      wx[i] += b * tx[i];
      wz[i] += b * tz[i];
      vy[i] += a * fy[i];
      wx[i] += b * tx[i];
      wz[i] += b * tz[i];
      y[i] += dt * vy[i];
    }
    const double disp_sq = displacement_sq<Dim, InFlowFrame>(flow, i, x[i], y[i], z[i], rx[i], ry[i], rz[i]);
    max_disp_sq = max_disp_sq > disp_sq ? max_disp_sq : disp_sq;
    reset_to_body_force<Dim>(fx, fy, fz, tx, ty, tz, i, inv_m[i], mass[i], body);
  }
  return max_disp_sq;
}

template <int Dim>
double velocity_verlet_between_steps(ParticleColumns<Dim>& p, IndexRange range, double dt,
                                     const DisplacementReference& ref, const BodyForce& body) {
  if (ref.flow.active()) return velocity_verlet_between_steps_in<Dim, true>(p, range, dt, ref, body);
  return velocity_verlet_between_steps_in<Dim, false>(p, range, dt, ref, body);
}

template <int Dim>
void velocity_verlet_second_half(ParticleColumns<Dim>& p, IndexRange range, double dt) {
  for (std::size_t i = range.begin; i < range.end; ++i) half_kick(p, i, 0.5 * dt);
}

}  // namespace dem

namespace dem {

// Velocity Verlet as the step's integrator policy (integrators/integrator.hpp names the interface).
// Stable for omega_0 dt < 2; the dashpot sees the mid-step velocity (damping first order in dt).
// No columns beyond the particles'.
struct VelocityVerlet {
  static constexpr const char* k_name = "velocity Verlet";
  static constexpr const char* k_stability = "omega_0 dt < 2";

  template <class Law>
  static const Law& force_law(const Law& law) { return law; }
  static double dt_limit(double verlet_limit) { return verlet_limit; }

  template <int Dim>
  void start(const ParticleColumns<Dim>&) {}
  bool carries_columns() const { return false; }
  void follow_reorder(const std::vector<ParticleIndex>&) {}
  std::size_t bytes() const { return 0; }

  template <int Dim>
  double begin_run(ParticleColumns<Dim>& p, double dt, const DisplacementReference& ref) {
    return velocity_verlet_first_half(p, dt, ref);
  }
  template <int Dim>
  double between_steps(ParticleColumns<Dim>& p, IndexRange range, double dt, const DisplacementReference& ref,
                       const BodyForce& body) const {
    return velocity_verlet_between_steps(p, range, dt, ref, body);
  }
  template <int Dim>
  void end_run(ParticleColumns<Dim>& p, IndexRange range, double dt, const DisplacementReference&,
               const BodyForce&) const {
    velocity_verlet_second_half(p, range, dt);
  }
};

}  // namespace dem
