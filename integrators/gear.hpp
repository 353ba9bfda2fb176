// Third-order Gear predictor-corrector (Gear 1971; Allen and Tildesley, "Computer Simulation of
// Liquids", sec. 3.2), the integrator the paper names beside velocity Verlet. Units: the paper's
// reduced units (d = m = g = 1).
//
// Translation keeps four values per axis, r, r', r'', r''' (positions and velocities in the
// particle columns, acceleration and its rate here). A step:
//   predict   the Taylor series to t + dt:  r += dt r' + dt^2/2 r'' + dt^3/6 r''',
//             r' += dt r'' + dt^2/2 r''',  r''_p = r'' + dt r'''
//   evaluate  forces at the predicted positions AND velocities (so the dashpot sees v(t + dt),
//             not velocity Verlet's v(t + dt/2): this is Gear's accuracy advantage on damping)
//   correct   with e = F/m - r''_p, in the scaled form of Gear's coefficients for second-order
//             equations with four values, (c0, c1, c2, c3) = (1/6, 5/6, 1, 1/3):
//             r += c0 dt^2/2 e,  r' += c1 dt/2 e,  r'' = F/m,  r''' += c3 (3/dt) e
// Rotation runs the same scheme on the (unstored) orientation, so the spin w, w' and w'' are
// predicted and corrected exactly like v, r'' and r''' (no angle is kept: a sphere under a
// central-force law needs none). Rejected: the first-order Gear set on w alone (coefficients
// 3/8, 1, 3/4, 1/6): it would integrate v and w by different maps, so a rolling contact
// (v = w R) would slip numerically.
//
// Linear stability on an undamped spring (eigenvalues of the step's 4 x 4 amplification matrix):
// omega_0 dt < sqrt(2), against 2 for velocity Verlet; below it an oscillation's amplitude decays
// by a relative O((omega_0 dt)^6) per step (4e-8 at omega_0 dt = 0.1; 2d-linear at dt = 1e-4 has
// omega_0 dt = 0.063).
//
// Frozen particles have inv_mass = inv_inertia = 0 and zero velocity, so their acceleration,
// its rate and their velocity stay exactly zero and the predictor moves them by nothing.
//
// The tangential displacement u_t (paper Eq. 4) is advanced inside the contact law by dt times
// its rate at the velocities the force call sees. Under Gear those are the predicted v(t + dt),
// which would make u_t a backward-Euler sum, first order in dt (velocity Verlet's mid-step
// velocities make it a midpoint sum). GearHistoryLaw below makes it second order:
// the stored history runs half a step ahead, s = u_t + dt/2 du_t/dt, and each step advances it by
// two half steps of the law's own update, taking the force after the first: u_t(t + dt) is the
// trapezoid sum of the rate at t and t + dt. The Coulomb cap applies to both half steps.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <utility>
#include <vector>

#include "kernel/primitives/body_force.hpp"
#include "kernel/models/contact_kinematics.hpp"
#include "kernel/primitives/displacement.hpp"
#include "kernel/primitives/thread_range.hpp"
#include "soa/particle_columns.hpp"

namespace dem {

// omega_0 dt below which the Gear step is linearly stable on an undamped spring (see above).
inline constexpr double k_gear3_stability_bound = 1.4142135623730951;

// The derivative columns Gear keeps beside the particle columns, slot for slot: translational
// acceleration and its rate, angular acceleration and its rate. In 2D only x, z (translation)
// and y (rotation) are used; the other columns exist so that a name means the same in both.
// A checkpoint of a Gear run must store these (and carry them through a reorder, as the
// Simulation does).
struct GearColumns {
  Column<double> acc_x, acc_y, acc_z;
  Column<double> jerk_x, jerk_y, jerk_z;
  Column<double> ang_acc_x, ang_acc_y, ang_acc_z;
  Column<double> ang_jerk_x, ang_jerk_y, ang_jerk_z;

  std::size_t size() const { return acc_x.size(); }
  bool empty() const { return acc_x.empty(); }

  template <class F>
  void for_each_column(F&& f) {
    f(acc_x); f(acc_y); f(acc_z);
    f(jerk_x); f(jerk_y); f(jerk_z);
    f(ang_acc_x); f(ang_acc_y); f(ang_acc_z);
    f(ang_jerk_x); f(ang_jerk_y); f(ang_jerk_z);
  }
  template <class F>
  void for_each_column(F&& f) const {
    const_cast<GearColumns*>(this)->for_each_column([&](const auto& column) { f(column); });
  }

  // Starts Gear from the forces in the columns: r'' = F/m, w' = T/I, rates zero.
  template <int Dim>
  void start_from(const ParticleColumns<Dim>& p) {
    const std::size_t n = p.size();
    for_each_column([&](Column<double>& column) { column.assign(n, 0.0); });
    for (std::size_t i = 0; i < n; ++i) {
      acc_x[i] = p.force_x[i] * p.inv_mass[i];
      acc_y[i] = p.force_y[i] * p.inv_mass[i];
      acc_z[i] = p.force_z[i] * p.inv_mass[i];
      ang_acc_x[i] = p.torque_x[i] * p.inv_inertia[i];
      ang_acc_y[i] = p.torque_y[i] * p.inv_inertia[i];
      ang_acc_z[i] = p.torque_z[i] * p.inv_inertia[i];
    }
  }

  // Follows a reorder of the particle columns: the entry of old slot o moves to new_slot[o].
  void scatter(const std::vector<ParticleIndex>& new_slot) {
    for_each_column([&](Column<double>& column) {
      Column<double> moved(column.size());
#pragma omp parallel for schedule(static) if (column.size() >= k_parallel_sweep_min)
      for (std::size_t o = 0; o < column.size(); ++o) moved[new_slot[o]] = column[o];
      column.swap(moved);
    });
  }

  std::size_t bytes() const {
    std::size_t total = 0;
    for_each_column([&](const Column<double>& column) { total += column.capacity() * sizeof(double); });
    return total;
  }
};

// Step-size factors of the predictor (Taylor) and of the corrector (Gear's c_k in unscaled form).
struct GearFactors {
  static constexpr double k_c0 = 1.0 / 6.0, k_c1 = 5.0 / 6.0;  // c2 = 1, c3 = 1/3: see gear_correct
  double h1, h2, h3;            // dt, dt^2/2, dt^3/6
  double fix_r, fix_v, inv_dt;  // c0 dt^2/2, c1 dt/2, 1/dt
  explicit GearFactors(double dt)
      : h1(dt), h2(0.5 * dt * dt), h3(dt * dt * dt / 6.0), fix_r(k_c0 * 0.5 * dt * dt), fix_v(k_c1 * 0.5 * dt),
        inv_dt(1.0 / dt) {}
};

// Between steps the derivative columns hold r'' and r''' as last corrected; the predicted
// r'' + dt r''' is formed again where the corrector needs it, so prediction writes only r and r'.
inline void gear_predict(double& r, double& v, double a, double b, const GearFactors& g) {
  r += g.h1 * v + g.h2 * a + g.h3 * b;
  v += g.h1 * a + g.h2 * b;
}
// One axis corrected with the evaluated acceleration. With c2 = 1 and c3 = 1/3 the corrected rate
// b + 3 c3 e / dt is exactly the backward difference of the accelerations, (F/m - r''_old) / dt,
// which is how it is computed: the same in exact arithmetic, and exactly zero in free flight.
// (b + e / dt leaves b times a rounding residual each step, a geometric tail through the
// subnormal numbers, each of which costs about a hundred cycles: Gear on a 16 000-sphere gas
// slowed by half within 2 000 steps.)
inline void gear_correct(double& r, double& v, double& a, double& b, double evaluated, const GearFactors& g) {
  const double e = evaluated - (a + g.h1 * b);
  r += g.fix_r * e;
  v += g.fix_v * e;
  b = (evaluated - a) * g.inv_dt;
  a = evaluated;
}
// One spin axis: the spin and its first two rates, in the same way (the orientation's first
// three derivatives).
inline void gear_predict_spin(double& w, double a, double b, const GearFactors& g) { w += g.h1 * a + g.h2 * b; }
inline void gear_correct_spin(double& w, double& a, double& b, double evaluated, const GearFactors& g) {
  const double e = evaluated - (a + g.h1 * b);
  w += g.fix_v * e;
  b = (evaluated - a) * g.inv_dt;
  a = evaluated;
}

// The Gear sweep over slots [range): Correct (with the forces in the columns), then Predict to the
// next step (returning the largest squared displacement of the predicted positions from the last
// neighbour build), then, when both run (between two steps), reset the forces to the body force.
// Every variant does the same operations per particle in the same order, so a run split into
// pieces gives the same bits as one run. Restrict column pointers and the frozen test as a select
// on inv_mass, so that it vectorises.
// Per particle (3D, both stages): reads F, T, 1/m, 1/I, m, x_ref and the state (9 + 12 columns),
// 264 B; writes the state and F, T, 216 B. Prediction alone writes only x, v and w.
template <int Dim, bool Correct, bool Predict, bool InFlowFrame>
double gear_sweep_in(ParticleColumns<Dim>& p, GearColumns& q, IndexRange range, const GearFactors& g,
                     const DisplacementReference& ref, const BodyForce& body) {
  constexpr bool k_reset = Correct && Predict;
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
  double* __restrict ax = q.acc_x.data();
  double* __restrict ay = q.acc_y.data();
  double* __restrict az = q.acc_z.data();
  double* __restrict bx = q.jerk_x.data();
  double* __restrict by = q.jerk_y.data();
  double* __restrict bz = q.jerk_z.data();
  double* __restrict alx = q.ang_acc_x.data();
  double* __restrict aly = q.ang_acc_y.data();
  double* __restrict alz = q.ang_acc_z.data();
  double* __restrict blx = q.ang_jerk_x.data();
  double* __restrict bly = q.ang_jerk_y.data();
  double* __restrict blz = q.ang_jerk_z.data();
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
    if constexpr (Correct) {
      gear_correct(x[i], vx[i], ax[i], bx[i], fx[i] * inv_m[i], g);
      gear_correct(z[i], vz[i], az[i], bz[i], fz[i] * inv_m[i], g);
      gear_correct_spin(wy[i], aly[i], bly[i], ty[i] * inv_i[i], g);
      if constexpr (Dim == 3) {
        gear_correct(y[i], vy[i], ay[i], by[i], fy[i] * inv_m[i], g);
        gear_correct_spin(wx[i], alx[i], blx[i], tx[i] * inv_i[i], g);
        gear_correct_spin(wz[i], alz[i], blz[i], tz[i] * inv_i[i], g);
      }
    }
    if constexpr (Predict) {
      gear_predict(x[i], vx[i], ax[i], bx[i], g);
      gear_predict(z[i], vz[i], az[i], bz[i], g);
      gear_predict_spin(wy[i], aly[i], bly[i], g);
      if constexpr (Dim == 3) {
        gear_predict(y[i], vy[i], ay[i], by[i], g);
        gear_predict_spin(wx[i], alx[i], blx[i], g);
        gear_predict_spin(wz[i], alz[i], blz[i], g);
      }
      const double disp_sq = displacement_sq<Dim, InFlowFrame>(flow, i, x[i], y[i], z[i], rx[i], ry[i], rz[i]);
      max_disp_sq = max_disp_sq > disp_sq ? max_disp_sq : disp_sq;
    }
    if constexpr (k_reset) reset_to_body_force<Dim>(fx, fy, fz, tx, ty, tz, i, inv_m[i], mass[i], body);
  }
  return max_disp_sq;
}

template <int Dim, bool Correct, bool Predict>
double gear_sweep(ParticleColumns<Dim>& p, GearColumns& q, IndexRange range, const GearFactors& g,
                  const DisplacementReference& ref, const BodyForce& body) {
  if (Predict && ref.flow.active()) return gear_sweep_in<Dim, Correct, Predict, true>(p, q, range, g, ref, body);
  return gear_sweep_in<Dim, Correct, Predict, false>(p, q, range, g, ref, body);
}

// Prediction of all particles (the first step of a run); the forces are reset by the force call.
template <int Dim>
double gear_predict_all(ParticleColumns<Dim>& p, GearColumns& q, double dt, const DisplacementReference& ref) {
  const GearFactors g(dt);
  const std::size_t n = p.size();
  double max_disp_sq = 0.0;
#pragma omp parallel reduction(max : max_disp_sq) if (n >= k_parallel_sweep_min)
  max_disp_sq = gear_sweep<Dim, false, true>(p, q, split_range(n, team_size(), thread_id()), g, ref, BodyForce{});
  return max_disp_sq;
}

// The contact law with u_t advanced by the trapezoid rule under Gear (see the file header). With
// UpdateHistory the stored value s becomes u_t(t + dt) + dt/2 rate after two half steps, and the
// force is that of u_t(t + dt); without, the force of u_t = s - dt/2 rate (a contact with no
// stored history yet has u_t = 0), and nothing is stored. The law itself is unchanged; only
// what it is handed differs. Cost: the law runs twice per touching contact and step.
template <class Law>
struct GearHistoryLaw : Law {
  template <bool UpdateHistory, class R>
  void evaluate(const ContactKinematicsT<R>& c, Vec3T<R>& stored, double dt, ContactResultT<R>& out) const {
    if constexpr (!Law::k_has_history) {
      Law::template evaluate<UpdateHistory>(c, stored, dt, out);
    } else if constexpr (UpdateHistory) {
      Law::template evaluate<true>(c, stored, 0.5 * dt, out);
      ContactResultT<R> ahead;
      Law::template evaluate<true>(c, stored, 0.5 * dt, ahead);
    } else {
      Vec3T<R> u = stored;
      Law::template evaluate<true>(c, u, -0.5 * dt, out);
      ContactResultT<R> fresh;
      Law::template evaluate<false>(c, stored, dt, fresh);
      const auto established = dot(stored, stored) != R(0.0);
      out.force_i = select(established, out.force_i, fresh.force_i);
      out.torque_i = select(established, out.torque_i, fresh.torque_i);
      out.torque_j = select(established, out.torque_j, fresh.torque_j);
    }
  }
};

}  // namespace dem

namespace dem {

// Gear3 as the step's integrator policy (integrators/integrator.hpp names the interface): the
// derivative columns beside the particles, carried through every reorder; forces through
// GearHistoryLaw; stable for omega_0 dt < sqrt(2), that is below k_gear3_stability_bound / 2 of
// velocity Verlet's limit (which is taken at omega_0 dt = 2).
class Gear3 {
 public:
  static constexpr const char* k_name = "Gear";
  static constexpr const char* k_stability = "omega_0 dt < sqrt(2)";

  template <class Law>
  static GearHistoryLaw<Law> force_law(const Law& law) { return GearHistoryLaw<Law>{law}; }
  static double dt_limit(double verlet_limit) { return verlet_limit * 0.5 * k_gear3_stability_bound; }

  // Starts from the forces in the columns, unless columns were restored (a resumed run).
  template <int Dim>
  void start(const ParticleColumns<Dim>& p) {
    if (columns_.empty()) columns_.start_from(p);
  }
  void restore(GearColumns columns) { columns_ = std::move(columns); }
  bool carries_columns() const { return !columns_.empty(); }
  void follow_reorder(const std::vector<ParticleIndex>& new_slot) { columns_.scatter(new_slot); }
  std::size_t bytes() const { return columns_.bytes(); }
  const GearColumns& columns() const { return columns_; }
  GearColumns& columns() { return columns_; }

  template <int Dim>
  double begin_run(ParticleColumns<Dim>& p, double dt, const DisplacementReference& ref) {
    factors_ = GearFactors(dt);
    return gear_predict_all(p, columns_, dt, ref);
  }
  // Corrects the step and predicts the next. The step size is begin_run's (a run keeps one dt).
  template <int Dim>
  double between_steps(ParticleColumns<Dim>& p, IndexRange range, double, const DisplacementReference& ref,
                       const BodyForce& body) {
    return gear_sweep<Dim, true, true>(p, columns_, range, factors_, ref, body);
  }
  // The last step of a run only corrects, so between run() calls the columns hold the corrected
  // state, as for velocity Verlet.
  template <int Dim>
  void end_run(ParticleColumns<Dim>& p, IndexRange range, double, const DisplacementReference& ref,
               const BodyForce& body) {
    gear_sweep<Dim, true, false>(p, columns_, range, factors_, ref, body);
  }

 private:
  GearColumns columns_;
  GearFactors factors_{1.0};
};

}  // namespace dem
