// The mean-flow fit (kernel/primitives/flow_profile.hpp) against an independent solve: the same
// least-squares problem (hat functions on knots one bin apart from the lowest particle, bins
// with fewer than k_min_count particles left out, a small penalty on knot-to-knot differences)
// written as a dense design matrix and solved by Eigen's column-pivoting Householder QR, where the
// kernel assembles the normal equations and solves them by the Thomas algorithm. A ragged profile
// with noise, a sparse bin and an empty one, in 3D (u_x and u_y) and 2D.
#include <doctest/doctest.h>

#include <Eigen/Dense>
#include <cmath>
#include <random>
#include <vector>

#include "kernel/primitives/flow_profile.hpp"
#include "soa/particle_columns.hpp"

using namespace dem;

namespace {

// Particles in a column of `layers` bins of width w: most bins dense, bin `sparse` with too few
// particles to be fitted, bin `empty` with none; v_x, v_y a ragged profile plus noise. The lowest
// particle sits at z = 0 exactly, so the knots are at k w.
template <int Dim>
ParticleColumns<Dim> ragged_column(std::size_t layers, double w, std::size_t sparse, std::size_t empty) {
  ParticleColumns<Dim> p;
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> unit(0.0, 1.0), noise(-0.3, 0.3);
  std::uint32_t id = 0;
  auto add = [&](double z) {
    const ParticleIndex i = p.add(ParticleId{id++}, 10.0 * unit(rng), 10.0 * unit(rng), z, 1.0, 1.0);
    p.vel_x[i] = 3.0 * std::sin(0.7 * z) + 0.2 * z * z + noise(rng);
    p.vel_y[i] = Dim == 3 ? std::cos(z) + noise(rng) : 0.0;
    p.vel_z[i] = noise(rng);
  };
  add(0.0);
  for (std::size_t b = 0; b < layers; ++b) {
    if (b == empty) continue;
    const std::size_t count = b == sparse ? FlowProfile::k_min_count - 1 : 40 + 7 * (b % 5);
    for (std::size_t k = 0; k < count; ++k) add((static_cast<double>(b) + unit(rng)) * w);
  }
  return p;
}

// u at the knots, by QR of the dense problem: one row per fitted particle (weights 1 - f and f on
// the knots around it), one per bin for the penalty sqrt(lambda) (u_k - u_{k+1}).
template <int Dim>
Eigen::VectorXd reference_knots(const ParticleColumns<Dim>& p, double w, std::size_t knots, bool y_axis,
                                bool with_penalty = true) {
  const std::size_t bins = knots - 1;
  std::vector<std::size_t> count(bins, 0);
  for (std::size_t i = 0; i < p.size(); ++i) {
    const double t = p.pos_z[i] / w;
    if (t < static_cast<double>(bins)) ++count[static_cast<std::size_t>(t)];
  }
  std::vector<std::size_t> fitted;
  for (std::size_t i = 0; i < p.size(); ++i) {
    const double t = p.pos_z[i] / w;
    if (t < static_cast<double>(bins) && count[static_cast<std::size_t>(t)] >= FlowProfile::k_min_count)
      fitted.push_back(i);
  }
  Eigen::MatrixXd a = Eigen::MatrixXd::Zero(static_cast<Eigen::Index>(fitted.size() + bins), static_cast<Eigen::Index>(knots));
  Eigen::VectorXd v = Eigen::VectorXd::Zero(a.rows());
  for (std::size_t r = 0; r < fitted.size(); ++r) {
    const std::size_t i = fitted[r];
    const double t = p.pos_z[i] / w;
    const auto b = static_cast<Eigen::Index>(t);
    const double f = t - static_cast<double>(b);
    a(static_cast<Eigen::Index>(r), b) = 1.0 - f;
    a(static_cast<Eigen::Index>(r), b + 1) = f;
    v(static_cast<Eigen::Index>(r)) = y_axis ? p.vel_y[i] : p.vel_x[i];
  }
  const double lambda = with_penalty ? 1e-6 * static_cast<double>(fitted.size()) / static_cast<double>(bins) : 0.0;
  for (std::size_t k = 0; k < bins; ++k) {
    const auto row = static_cast<Eigen::Index>(fitted.size() + k);
    a(row, static_cast<Eigen::Index>(k)) = std::sqrt(lambda);
    a(row, static_cast<Eigen::Index>(k + 1)) = -std::sqrt(lambda);
  }
  return a.colPivHouseholderQr().solve(v);
}

template <int Dim>
double largest_knot_difference(bool with_penalty) {
  const double w = 1.5;
  const std::size_t layers = 24;
  const ParticleColumns<Dim> p = ragged_column<Dim>(layers, w, 9, 15);
  FlowProfile flow;
  flow.measure(p, w);
  REQUIRE(flow.knots() == layers + 1);
  double worst = 0.0;
  for (bool y_axis : {false, true}) {
    if (y_axis && Dim == 2) continue;
    const Eigen::VectorXd u = reference_knots(p, w, flow.knots(), y_axis, with_penalty);
    for (std::size_t k = 0; k < flow.knots(); ++k) {
      double ux = 0.0, uy = 0.0;
      flow.velocity_at(static_cast<double>(k) * w, ux, uy);
      const double kernel = y_axis ? uy : ux;
      worst = std::max(worst, std::abs(kernel - u(static_cast<Eigen::Index>(k))) / (1.0 + std::abs(u(static_cast<Eigen::Index>(k)))));
    }
  }
  return worst;
}

}  // namespace

TEST_CASE("the flow profile's knots equal an independent QR solve of the same least-squares problem (3D)") {
  const double difference = largest_knot_difference<3>(true);
  MESSAGE("3D: largest relative difference at a knot " << difference);
  CHECK(difference < 1e-9);
  // The penalty matters at this tolerance: the same solve without it is far off (the empty bin's
  // knots are then set by nothing but their neighbours' rows), so the check above can fail.
  CHECK(largest_knot_difference<3>(false) > 1e-6);
}

TEST_CASE("the flow profile's knots equal an independent QR solve of the same least-squares problem (2D)") {
  const double difference = largest_knot_difference<2>(true);
  MESSAGE("2D: largest relative difference at a knot " << difference);
  CHECK(difference < 1e-9);
}
