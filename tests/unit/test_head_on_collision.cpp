// Head-on collisions against analytic results (linear spring-dashpot) and an independent
// high-accuracy integration of the 1-D contact equation (Hertz).
#include <doctest/doctest.h>

#include <cmath>
#include <numbers>

#include "scenes/accuracy_scenes.hpp"
#include "tests/support/two_body.hpp"

using namespace dem;
using dem::test::collide_head_on;
using dem::test::collide_head_on_phase_averaged;

TEST_CASE_TEMPLATE("linear head-on collision with the 2d-linear preset matches the analytic e_n and contact time", T,
                   std::integral_constant<int, 2>, std::integral_constant<int, 3>) {
  constexpr int dim = T::value;
  const ContactModel model = contact_preset("2d-linear");
  const scenes::ContactOutcome exact = scenes::linear_contact_exact(model.k_n, model.damping_n, 0.5);
  CHECK(exact.restitution == doctest::Approx(0.920138).epsilon(1e-6));
  CHECK(exact.contact_time == doctest::Approx(4.969e-3).epsilon(1e-3));

  const auto averaged = collide_head_on_phase_averaged<dim>(model, 1.0, 1e-4, 32);
  MESSAGE("dim " << dim << ": e_n = " << averaged.restitution_normal << ", contact time = " << averaged.contact_time);
  CHECK(std::fabs(averaged.restitution_normal - exact.restitution) < 5e-4);
  CHECK(std::fabs(averaged.contact_time - exact.contact_time) < 0.01 * exact.contact_time);

  // Any single phase: the dashpot force jumps by k tau v at both contact edges, which a fixed step
  // places to within dt; the edge impulse error bounds |de| by k tau dt / m_eff.
  const double edge_bound = model.k_n * model.damping_n * 1e-4 / 0.5;
  for (double phase : {0.0, 0.25, 0.5, 0.75}) {
    const auto one = collide_head_on<dim>(model, 1.0, 1e-4, phase);
    CHECK(std::fabs(one.restitution_normal - exact.restitution) < edge_bound);
  }
}

TEST_CASE("undamped linear collision: e_n and contact time errors fall as dt^2") {
  // With no dashpot the force is continuous at the contact edges and velocity Verlet is second
  // order: the worst error over impact phases, and the phase-averaged contact time, fall 4x per
  // halving of dt.
  ContactModel model = contact_preset("2d-linear");
  model.damping_n = 0.0;
  const scenes::ContactOutcome exact = scenes::linear_contact_exact(model.k_n, 0.0, 0.5);
  double previous_e = 0.0, previous_t = 0.0;
  for (double dt : {1e-4, 5e-5, 2.5e-5}) {
    const int phases = 16;
    double worst_e = 0.0, mean_t = 0.0;
    for (int k = 0; k < phases; ++k) {
      const auto o = collide_head_on<3>(model, 1.0, dt, (k + 0.5) / phases);
      worst_e = std::max(worst_e, std::fabs(o.restitution_normal - 1.0));
      mean_t += o.contact_time / phases;
    }
    const double err_t = std::fabs(mean_t - exact.contact_time);
    MESSAGE("dt " << dt << ": worst |e - 1| = " << worst_e << ", |t_c error| = " << err_t);
    if (previous_e > 0.0) {
      CHECK(previous_e / worst_e == doctest::Approx(4.0).epsilon(0.25));
      CHECK(previous_t / err_t == doctest::Approx(4.0).epsilon(0.25));
    }
    previous_e = worst_e;
    previous_t = err_t;
  }
}

TEST_CASE("damped linear collision: the phase-averaged e_n error is first order in dt") {
  // Velocity Verlet hands the dashpot the mid-step velocity v(t - dt/2): an O(dt) lag. This test
  // pins that order (a regression to zeroth order, or a fix to second, both show up here).
  const ContactModel model = contact_preset("2d-linear");
  const double exact = scenes::linear_contact_exact(model.k_n, model.damping_n, 0.5).restitution;
  double previous = 0.0;
  for (double dt : {1e-4, 5e-5, 2.5e-5}) {
    const double err = std::fabs(collide_head_on_phase_averaged<2>(model, 1.0, dt, 256).restitution_normal - exact);
    MESSAGE("dt " << dt << ": |e_n error| = " << err);
    CHECK(err < 1e-4);
    if (previous > 0.0) CHECK(previous / err == doctest::Approx(2.0).epsilon(0.3));
    previous = err;
  }
}

TEST_CASE_TEMPLATE("Hertz head-on collision with the 3d-hertz preset matches an RK4 reference", T,
                   std::integral_constant<int, 2>, std::integral_constant<int, 3>) {
  constexpr int dim = T::value;
  const ContactModel model = contact_preset("3d-hertz");
  double previous = 1.0;
  for (double speed : {0.01, 1.0, 10.0}) {
    const double reference = scenes::contact_reference(ForceShape::hertz, model.k_n, model.damping_n, 0.5, speed, 1e-7).restitution;
    const double dt = 1e-4;
    const auto o = collide_head_on_phase_averaged<dim>(model, speed, dt, 8);
    MESSAGE("dim " << dim << " v " << speed << ": e_n = " << o.restitution_normal << ", reference " << reference);
    CHECK(std::fabs(o.restitution_normal - reference) < 1e-4);
    CHECK(o.restitution_normal < previous);  // Hertz: e_n falls with impact speed
    previous = o.restitution_normal;
  }
}
