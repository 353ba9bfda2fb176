// Bad parameters are refused at set-up with std::invalid_argument, and the message names the
// offending value, so a config mistake is found from the message alone. Units: d = m = g = 1.
#include <doctest/doctest.h>

#include <cctype>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <string>
#include <vector>

#include "kernel/simulation.hpp"

using namespace dem;

namespace {

// The message of the std::invalid_argument that f throws ("" if it throws nothing or another type).
template <class F>
std::string invalid_argument_message(F&& f) {
  try {
    f();
  } catch (const std::invalid_argument& e) {
    return e.what();
  } catch (...) {
  }
  return "";
}

// Every number written in a message, however it is formatted.
std::vector<double> numbers_in(const std::string& text) {
  std::vector<double> out;
  const char* s = text.c_str();
  while (*s) {
    char* end = nullptr;
    const double x = std::strtod(s, &end);
    const bool numeric = end != s && (std::isdigit(static_cast<unsigned char>(*s)) || *s == '-' || *s == '+' || *s == '.');
    if (numeric && std::isfinite(x)) {
      out.push_back(x);
      s = end;
    } else {
      ++s;
    }
  }
  return out;
}

// True if the message states `value` to at least 4 significant digits (a message that rounds
// 1e-7 to 0.000000 does not name it).
bool names_value(const std::string& message, double value) {
  for (double x : numbers_in(message))
    if (std::fabs(x - value) <= 5e-4 * std::fabs(value)) return true;
  return false;
}

ParticleColumns<3> two_spheres() {
  ParticleColumns<3> p;
  p.add(ParticleId{0}, 5.0, 5.0, 5.0, 1.0, 1.0);
  p.add(ParticleId{1}, 7.0, 5.0, 5.0, 1.0, 1.0);
  return p;
}

SimulationSettings settings_with(const ContactModel& model, double dt) {
  SimulationSettings s;
  s.contact = model;
  s.dt = dt;
  return s;
}

}  // namespace

TEST_CASE("contact model parameters out of range are refused, naming the parameter and the value") {
  auto check_refused = [](const ContactModel& model, const char* parameter, double value) {
    CHECK_THROWS_AS(model.validate(), std::invalid_argument);
    const std::string message = invalid_argument_message([&] { model.validate(); });
    CAPTURE(message);
    CHECK(message.find(parameter) != std::string::npos);
    CHECK(names_value(message, value));
  };
  const ContactModel good = contact_preset("3d-linear");
  CHECK_NOTHROW(good.validate());
  ContactModel m = good;

  m.k_n = -2e5;
  CHECK_THROWS_WITH_AS(m.validate(), doctest::Contains("-200000"), std::invalid_argument);
  check_refused(m, "k_n", -2e5);
  // The simulation runs the same check before it computes anything.
  CHECK_THROWS_WITH_AS(Simulation<3>(two_spheres(), PeriodicBox(20.0, 20.0), settings_with(m, 1e-4)),
                       doctest::Contains("-200000"), std::invalid_argument);

  m = good;
  m.mu = -0.25;
  CHECK_THROWS_WITH_AS(m.validate(), doctest::Contains("-0.25"), std::invalid_argument);
  check_refused(m, "mu", -0.25);

  m = good;
  m.k_n = std::numeric_limits<double>::quiet_NaN();
  CHECK_THROWS_WITH_AS(m.validate(), doctest::Contains("nan"), std::invalid_argument);

  m = good;
  m.k_t = -3.0;
  check_refused(m, "k_t", -3.0);
  m = good;
  m.damping_n = -1.5e-4;
  check_refused(m, "normal damping", -1.5e-4);
  m = good;
  m.damping_t = -2.5;
  check_refused(m, "tangential damping", -2.5);

  // Friction needs a tangential spring; without friction none is needed.
  m = good;
  m.k_t = 0.0;
  CHECK_THROWS_WITH_AS(m.validate(), doctest::Contains("k_t"), std::invalid_argument);
  m.mu = 0.0;
  CHECK_NOTHROW(m.validate());
}

TEST_CASE("unknown preset name is refused, naming it") {
  CHECK_THROWS_WITH_AS(contact_preset("4d-quantum"), doctest::Contains("4d-quantum"), std::invalid_argument);
  CHECK_THROWS_WITH_AS(contact_preset(""), doctest::Contains("''"), std::invalid_argument);
  for (const char* name : {"2d-linear", "3d-hertz", "3d-linear"}) CHECK_NOTHROW(contact_preset(name).validate());
}

TEST_CASE("chute tilt outside [0, 90) degrees is refused, naming the value") {
  CHECK_THROWS_WITH_AS(BodyForce::chute(-1.0), doctest::Contains("-1"), std::invalid_argument);
  CHECK_THROWS_WITH_AS(BodyForce::chute(90.0), doctest::Contains("90"), std::invalid_argument);
  CHECK_THROWS_WITH_AS(BodyForce::chute(123.5), doctest::Contains("123.5"), std::invalid_argument);
  CHECK_THROWS_AS(BodyForce::chute(std::numeric_limits<double>::quiet_NaN()), std::invalid_argument);
  CHECK_THROWS_WITH_AS(BodyForce::chute(20.0, -1.0), doctest::Contains("-1"), std::invalid_argument);
  // Both ends of the valid range work and point gravity where Eq. 7 says.
  const BodyForce flat = BodyForce::chute(0.0);
  CHECK(flat.g_x == 0.0);
  CHECK(flat.g_z == -1.0);
  const BodyForce steep = BodyForce::chute(89.9);
  CHECK(steep.g_x == doctest::Approx(std::sin(89.9 * std::numbers::pi / 180.0)).epsilon(1e-15));
}

TEST_CASE("time step at or above the velocity Verlet stability limit is refused, naming dt and the limit") {
  // omega_0 dt < 2 for the stiffest mode of two unit particles: normal 2 k_n / m; tangential,
  // with friction, k_t (1 + m R^2 / I) 2 / m. With k_t = 2/7 k_n they coincide in 3D
  // (1 + 5/2 = 7/2) and the normal one wins in 2D (1 + 2 = 3). Hertz stiffness is taken at an
  // overlap of 5%: 1.5 sqrt(0.05) k_n.
  struct Case {
    std::string preset;
    int dim;
    double exact;
  };
  const double linear = 2.0 / std::sqrt(2.0 * 2e5);
  const double hertz = 2.0 / std::sqrt(2.0 * 2e5 * 1.5 * std::sqrt(0.05));
  for (const Case& c : {Case{"3d-linear", 3, linear}, Case{"2d-linear", 2, linear}, Case{"3d-hertz", 3, hertz}}) {
    CAPTURE(c.preset);
    CAPTURE(c.dim);
    const ContactModel model = contact_preset(c.preset);
    const double limit = velocity_verlet_dt_limit(model, c.dim, 1.0, 0.5);
    CHECK(limit == doctest::Approx(c.exact).epsilon(1e-12));
    auto build = [&](double dt) {
      if (c.dim == 3) {
        Simulation<3> sim(two_spheres(), PeriodicBox(20.0, 20.0), settings_with(model, dt));
        sim.run(10);
      } else {
        ParticleColumns<2> p;
        p.add(ParticleId{0}, 5.0, 0.0, 5.0, 1.0, 1.0);
        p.add(ParticleId{1}, 7.0, 0.0, 5.0, 1.0, 1.0);
        Simulation<2> sim(std::move(p), PeriodicBox(20.0, 20.0), settings_with(model, dt));
        sim.run(10);
      }
    };
    for (double factor : {1.0, 1.01}) {
      const double dt = factor * limit;
      const std::string message = invalid_argument_message([&] { build(dt); });
      CAPTURE(message);
      CHECK(!message.empty());
      CHECK(names_value(message, dt));
      CHECK(names_value(message, limit));
    }
    CHECK_NOTHROW(build(0.9 * limit));
  }
}

TEST_CASE("a time step must be positive, and the message names it") {
  const ContactModel model = contact_preset("3d-linear");
  for (double dt : {0.0, -1e-4}) {
    const std::string message =
        invalid_argument_message([&] { Simulation<3>(two_spheres(), PeriodicBox(20.0, 20.0), settings_with(model, dt)); });
    CAPTURE(message);
    CHECK(!message.empty());
    CHECK(names_value(message, dt));
  }
}

// A stiff model's limit of 3.2e-6 must come out with its digits, not as a six-decimal "0.000003".
TEST_CASE("the stability message names dt and the limit for a stiff contact (limit 3.2e-6)") {
  ContactModel model = contact_preset("3d-linear");
  model.k_n = 2e11;
  model.k_t = 2.0 / 7.0 * model.k_n;
  const double limit = velocity_verlet_dt_limit(model, 3, 1.0, 0.5);
  CHECK(limit == doctest::Approx(2.0 / std::sqrt(2.0 * 2e11)).epsilon(1e-12));
  const double dt = 1.01 * limit;
  const std::string message =
      invalid_argument_message([&] { Simulation<3>(two_spheres(), PeriodicBox(20.0, 20.0), settings_with(model, dt)); });
  CAPTURE(message);
  CHECK(!message.empty());
  CHECK(names_value(message, dt));
  CHECK(names_value(message, limit));
}

TEST_CASE("other set-up mistakes are refused, naming the value") {
  ParticleColumns<3> p;
  CHECK_THROWS_WITH_AS(p.add(ParticleId{0}, 1.0, 1.0, 1.0, -0.5, 1.0), doctest::Contains("-0.5"),
                       std::invalid_argument);
  CHECK_THROWS_WITH_AS(p.add(ParticleId{0}, 1.0, 1.0, 1.0, 1.0, -2.0), doctest::Contains("-2"), std::invalid_argument);
  CHECK_THROWS_WITH_AS(PeriodicBox(-3.0, 10.0), doctest::Contains("-3"), std::invalid_argument);
  CHECK_THROWS_WITH_AS(PeriodicBox(10.0, -4.0), doctest::Contains("-4"), std::invalid_argument);
  NeighborSettings skin;
  skin.skin = -0.1;
  CHECK_THROWS_WITH_AS(NeighborList<3>{skin}, doctest::Contains("-0.1"), std::invalid_argument);
  NeighborSettings reorder;
  reorder.reorder_every = -2;
  CHECK_THROWS_WITH_AS(NeighborList<3>{reorder}, doctest::Contains("-2"), std::invalid_argument);
  CHECK_THROWS_WITH_AS(Simulation<3>(ParticleColumns<3>{}, PeriodicBox(20.0, 20.0),
                                     settings_with(contact_preset("3d-linear"), 1e-4)),
                       doctest::Contains("no particles"), std::invalid_argument);
}
