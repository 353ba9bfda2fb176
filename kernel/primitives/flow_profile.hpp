// The mean horizontal flow velocity u(z) as a function of height, measured at a neighbour build,
// so that the rebuild test can follow each particle in the flow's frame (neighbor_list.hpp).
//
// Why: in a chute the surface moves at ~15 d/tau over a base at rest, so the lab-frame test
// (some particle moved skin/2) rebuilds every ~33 steps on data.chute although neighbours move
// together; what breaks a pair list is relative motion. With e_i = x_i - x_i,ref - t u(z_i,ref)
// the particle's displacement from the flow carried for the time t since the build, and E the
// largest |e_i|, a pair absent from the list (at least a + skin apart at the build, a = R_i + R_j)
// cannot touch while
//     (1 + t G) (a_max + 2 E) <= a_max + skin,
// G bounding |u(z) - u(z')| / |z - z'|. Proof: a touching pair has |r_ij(t)| < a, so its
// build-time separation carried by the flow, r_ij,ref + t (u(z_i) - u(z_j)), is shorter than
// a + 2 E; the carried part is horizontal, so |z_ij,ref| < a + 2 E and the carried part is at most
// t G (a + 2 E); hence |r_ij,ref| < (1 + t G)(a + 2 E) <= a + skin: it was listed. With u = 0
// (G = 0) this is the lab-frame test 2 E <= skin.
//
// u is piecewise linear between knots a bin width apart from the lowest particle up, fitted to
// the particles' velocities by least squares, constant beyond the first and last knot. Any u
// gives a correct test; a good one only makes rebuilds rarer.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <vector>

#include "soa/particle_columns.hpp"

namespace dem {

// What the integration sweep needs per step: each slot's carry u(z_ref) (float; see
// NeighborList::due for the margin the rounding takes) and the time since the build. Per slot,
// not looked up in the profile per step: the lookup (a float-to-int conversion and four gathers
// per particle) would cost the integration sweep more than its own arithmetic (bench_stages,
// BM_Integration). Default: no flow frame (the lab frame).
struct FlowFrame {
  const float* carry_x = nullptr;
  const float* carry_y = nullptr;
  double elapsed = 0.0;  // time since the build
  bool active() const { return carry_x != nullptr; }

  // Slot i's displacement since the build minus the flow's carry, (dx, dy) in place; z is not carried.
  void remove_carry(std::size_t i, double& dx, double& dy) const {
    dx -= elapsed * static_cast<double>(carry_x[i]);
    dy -= elapsed * static_cast<double>(carry_y[i]);
  }
};

class FlowProfile {
 public:
  // Bins of `width` in z from the lowest particle up (at most k_max_bins: particles above
  // are left out of the fit, as are those of bins holding fewer than k_min_count particles).
  static constexpr std::size_t k_max_bins = 256;
  static constexpr std::size_t k_min_count = 8;

  template <int Dim>
  void measure(const ParticleColumns<Dim>& p, double width);

  // G: the largest |u(z) - u(z')| / |z - z'| (0 before any measurement).
  double shear_bound() const { return shear_bound_; }
  // At the measurement: the largest speed |v_i|, and the largest |v_i - u(z_i)| (z not carried).
  double largest_speed() const { return largest_speed_; }
  double largest_residual_speed() const { return largest_residual_speed_; }
  // Whether the flow frame would keep a list longer than the lab frame, extrapolating the
  // measured speeds ballistically: the lab test lasts skin / (2 |v|max); the flow-frame test
  // until (1 + t G)(reach + 2 t |v - u|max) = reach + skin. A nearly still or a disordered scene
  // (large G from noise, little mean flow) keeps the lab frame; the margin pays for the sweep's
  // profile lookups.
  bool outlasts_lab_frame(double reach, double skin, double margin = 1.25) const {
    if (knots() == 0) return false;
    const double g = shear_bound_, w = largest_residual_speed_;
    const double b = g * reach + 2.0 * w;
    const double t_flow = g * w > 0.0 ? (std::sqrt(b * b + 8.0 * g * w * skin) - b) / (4.0 * g * w)
                                      : (b > 0.0 ? skin / b : INFINITY);
    const double t_lab = largest_speed_ > 0.0 ? skin / (2.0 * largest_speed_) : INFINITY;
    return t_flow > margin * t_lab;
  }
  std::size_t knots() const { return u_x_.size(); }
  // u at height z, constant beyond the first and last knot (zero before any measurement).
  void velocity_at(double z, double& ux, double& uy) const {
    ux = uy = 0.0;
    if (knots() == 0) return;
    // In knot spacings, clamped so that a NaN height (caught later by the guards) gives knot 0,
    // not an index out of the table.
    double t = (z - z0_) * inv_width_;
    t = t > 0.0 ? t : 0.0;
    const double last_knot = static_cast<double>(knots() - 1);
    t = t < last_knot ? t : last_knot;
    const auto k = static_cast<std::size_t>(t);  // the knot below (the last one's slope is zero)
    const double f = t - static_cast<double>(k);
    ux = u_x_[k] + f * slope_x_[k];
    uy = u_y_[k] + f * slope_y_[k];
  }
  // Slot i's carry u(ref_z[i]) rounded to float, for i < n (what FlowFrame reads). Returns a
  // bound on the rounding, |carry - u| <= bound for every slot: each component rounds by at
  // most half an ulp, 2^-24 of it (2^-126 near zero: subnormals), so the error vector is at most
  // sqrt(2) 2^-24 |u|max long, which 2^-23 |u|max + 2^-125 bounds.
  double fill_carries(const double* ref_z, std::size_t n, float* carry_x, float* carry_y) const {
    double largest = 0.0;
#pragma omp parallel for schedule(static) reduction(max : largest)
    for (std::size_t i = 0; i < n; ++i) {
      double ux = 0.0, uy = 0.0;
      velocity_at(ref_z[i], ux, uy);
      carry_x[i] = static_cast<float>(ux);
      carry_y[i] = static_cast<float>(uy);
      largest = std::max({largest, std::fabs(ux), std::fabs(uy)});
    }
    return std::ldexp(largest, -23) + std::ldexp(1.0, -125);
  }
  std::size_t bytes() const { return 4 * u_x_.capacity() * sizeof(double); }

 private:
  // The least-squares system for u at the knots: symmetric tridiagonal (diag, and upper, the
  // entries above it), one right-hand side per horizontal axis.
  struct NormalEquations {
    std::vector<double> diag, upper, rhs_x, rhs_y;
    std::size_t fitted = 0;  // particles in the fit
  };
  void clear();
  // z_min and z_max lowered and raised to the particles' heights, largest_speed_ measured;
  // whether any particle is mobile.
  template <int Dim>
  bool scan_heights_and_speeds(const ParticleColumns<Dim>& p, double& z_min, double& z_max);
  // Height z's bin and its fraction f of the bin; false above the last of `bins`.
  bool locate(double z, std::size_t bins, std::size_t& bin, double& f) const;
  template <int Dim>
  NormalEquations normal_equations(const ParticleColumns<Dim>& p, std::size_t knots) const;
  static void add_smoothing(NormalEquations& fit);
  void solve(NormalEquations& fit);
  void take_slopes();
  template <int Dim>
  void measure_residual_speed(const ParticleColumns<Dim>& p);

  double z0_ = 0.0, inv_width_ = 0.0, shear_bound_ = 0.0;
  double largest_speed_ = 0.0, largest_residual_speed_ = 0.0;
  // One entry per knot; slope_[k] = u_[k + 1] - u_[k] (per bin), zero for the last knot.
  std::vector<double> u_x_, u_y_, slope_x_, slope_y_;
};

template <int Dim>
void FlowProfile::measure(const ParticleColumns<Dim>& p, double width) {
  clear();
  double z_min = INFINITY, z_max = -INFINITY;
  const bool any_mobile = scan_heights_and_speeds(p, z_min, z_max);
  if (!any_mobile || !(z_min <= z_max) || !(width > 0.0)) return;  // nothing moves: the lab frame
  z0_ = z_min;
  inv_width_ = 1.0 / width;
  // Counted in double first: a sphere thrown far up must not overflow the conversion.
  const double span_bins = std::floor((z_max - z_min) * inv_width_);
  const std::size_t knots =
      span_bins < static_cast<double>(k_max_bins) ? static_cast<std::size_t>(span_bins) + 2 : k_max_bins + 1;
  NormalEquations fit = normal_equations(p, knots);
  if (fit.fitted == 0) return;
  add_smoothing(fit);
  solve(fit);
  take_slopes();
  measure_residual_speed(p);
}

inline void FlowProfile::clear() {
  u_x_.clear();
  u_y_.clear();
  slope_x_.clear();
  slope_y_.clear();
  shear_bound_ = largest_speed_ = largest_residual_speed_ = 0.0;
}

template <int Dim>
bool FlowProfile::scan_heights_and_speeds(const ParticleColumns<Dim>& p, double& z_min, double& z_max) {
  bool any_mobile = false;
  for (std::size_t i = 0; i < p.size(); ++i) {
    z_min = std::min(z_min, p.pos_z[i]);
    z_max = std::max(z_max, p.pos_z[i]);
    any_mobile = any_mobile || !p.frozen[i];
    const double vy = Dim == 3 ? p.vel_y[i] : 0.0;
    largest_speed_ = std::max(largest_speed_, std::sqrt(p.vel_x[i] * p.vel_x[i] + vy * vy + p.vel_z[i] * p.vel_z[i]));
  }
  return any_mobile;
}

inline bool FlowProfile::locate(double z, std::size_t bins, std::size_t& bin, double& f) const {
  const double t = (z - z0_) * inv_width_;
  if (!(t < static_cast<double>(bins))) return false;
  bin = static_cast<std::size_t>(t);
  f = t - static_cast<double>(bin);
  return true;
}

// Least-squares fit of the continuous piecewise-linear u to the particles' velocities, the frozen
// ones' (zero) included, so that u vanishes at a base at rest and a base particle's displacement in
// the flow frame stays small (hat functions on the knots: a tridiagonal system), serial in slot
// order so that the numbers do not depend on the thread count. Particles in bins with fewer than
// k_min_count particles, or above the last bin, are left out.
template <int Dim>
FlowProfile::NormalEquations FlowProfile::normal_equations(const ParticleColumns<Dim>& p, std::size_t knots) const {
  const std::size_t bins = knots - 1;
  std::vector<std::size_t> count(bins, 0);
  std::size_t b = 0;
  double f = 0.0;
  for (std::size_t i = 0; i < p.size(); ++i)
    if (locate(p.pos_z[i], bins, b, f)) ++count[b];
  NormalEquations fit;
  for (std::vector<double>* v : {&fit.diag, &fit.upper, &fit.rhs_x, &fit.rhs_y}) v->assign(knots, 0.0);
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (!locate(p.pos_z[i], bins, b, f) || count[b] < k_min_count) continue;
    const double g = 1.0 - f, vy = Dim == 3 ? p.vel_y[i] : 0.0;
    fit.diag[b] += g * g;
    fit.diag[b + 1] += f * f;
    fit.upper[b] += g * f;
    fit.rhs_x[b] += g * p.vel_x[i];
    fit.rhs_x[b + 1] += f * p.vel_x[i];
    fit.rhs_y[b] += g * vy;
    fit.rhs_y[b + 1] += f * vy;
    ++fit.fitted;
  }
  return fit;
}

// A small penalty on knot-to-knot differences makes u linear across bins left empty and constant
// beyond the data.
inline void FlowProfile::add_smoothing(NormalEquations& fit) {
  const std::size_t bins = fit.diag.size() - 1;
  const double penalty = 1e-6 * static_cast<double>(fit.fitted) / static_cast<double>(bins);
  for (std::size_t k = 0; k < bins; ++k) {
    fit.diag[k] += penalty;
    fit.diag[k + 1] += penalty;
    fit.upper[k] -= penalty;
  }
}

// Thomas algorithm (the matrix is symmetric positive definite: no pivoting needed); u_ from fit,
// which it overwrites.
inline void FlowProfile::solve(NormalEquations& fit) {
  const std::size_t knots = fit.diag.size();
  std::vector<double>& diag = fit.diag;
  std::vector<double>& rhs_x = fit.rhs_x;
  std::vector<double>& rhs_y = fit.rhs_y;
  const std::vector<double>& upper = fit.upper;
  for (std::size_t k = 1; k < knots; ++k) {
    const double m = upper[k - 1] / diag[k - 1];
    diag[k] -= m * upper[k - 1];
    rhs_x[k] -= m * rhs_x[k - 1];
    rhs_y[k] -= m * rhs_y[k - 1];
  }
  u_x_.assign(knots, 0.0);
  u_y_.assign(knots, 0.0);
  for (std::size_t k = knots; k-- > 0;) {
    const double above_x = k + 1 < knots ? upper[k] * u_x_[k + 1] : 0.0;
    const double above_y = k + 1 < knots ? upper[k] * u_y_[k + 1] : 0.0;
    u_x_[k] = (rhs_x[k] - above_x) / diag[k];
    u_y_[k] = (rhs_y[k] - above_y) / diag[k];
  }
}

// slope_ from u_, and G from the steepest slope.
inline void FlowProfile::take_slopes() {
  const std::size_t knots = u_x_.size();
  slope_x_.assign(knots, 0.0);
  slope_y_.assign(knots, 0.0);
  for (std::size_t k = 0; k + 1 < knots; ++k) {
    slope_x_[k] = u_x_[k + 1] - u_x_[k];
    slope_y_[k] = u_y_[k + 1] - u_y_[k];
    // (u_[k] + f slope_[k] rounds off the exact line by ~1e-16 |u|; the rebuild test's margin
    // covers that.)
    shear_bound_ = std::max(shear_bound_, std::hypot(slope_x_[k], slope_y_[k]) * inv_width_);
  }
}

template <int Dim>
void FlowProfile::measure_residual_speed(const ParticleColumns<Dim>& p) {
  for (std::size_t i = 0; i < p.size(); ++i) {
    const double vy = Dim == 3 ? p.vel_y[i] : 0.0;
    double ux = 0.0, uy = 0.0;
    velocity_at(p.pos_z[i], ux, uy);
    const double rx = p.vel_x[i] - ux, ry = vy - uy;
    largest_residual_speed_ = std::max(largest_residual_speed_, std::sqrt(rx * rx + ry * ry + p.vel_z[i] * p.vel_z[i]));
  }
}

}  // namespace dem
