#include "contact_model.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>

namespace dem {
namespace {

void require(bool ok, const std::string& what, double value) {
  if (ok) return;
  std::ostringstream msg;
  msg.precision(17);
  msg << "contact model: " << what << ", got " << value;
  throw std::invalid_argument(msg.str());
}

}  // namespace

void ContactModel::validate() const {
  require(std::isfinite(k_n) && k_n > 0.0, "k_n must be finite and > 0", k_n);
  require(std::isfinite(k_t) && k_t >= 0.0, "k_t (k_s) must be finite and >= 0", k_t);
  require(std::isfinite(damping_n) && damping_n >= 0.0, "normal damping must be finite and >= 0", damping_n);
  require(std::isfinite(damping_t) && damping_t >= 0.0, "tangential damping must be finite and >= 0", damping_t);
  require(std::isfinite(mu) && mu >= 0.0, "friction coefficient mu must be finite and >= 0", mu);
  require(mu == 0.0 || k_t > 0.0, "friction (mu > 0) needs a tangential stiffness k_t > 0", k_t);
}

std::string ContactModel::describe() const {
  std::ostringstream s;
  s << (parametrization == Parametrization::paper ? "paper" : "lammps") << '/'
    << (shape == ForceShape::linear ? "linear" : "hertz") << " k_n=" << k_n << " k_t=" << k_t
    << (parametrization == Parametrization::paper ? " tau_n=" : " gamma_n=") << damping_n
    << (parametrization == Parametrization::paper ? " tau_s=" : " gamma_t=") << damping_t << " mu=" << mu;
  return s.str();
}

ContactModel contact_preset(std::string_view name) {
  ContactModel m;
  m.parametrization = Parametrization::paper;
  m.k_n = 2e5;
  m.k_t = 2.0 / 7.0 * m.k_n;
  m.damping_t = 0.0;
  m.mu = 0.5;
  if (name == "2d-linear") {
    m.shape = ForceShape::linear;
    m.damping_n = 8.375e-5;
  } else if (name == "3d-hertz") {
    m.shape = ForceShape::hertz;
    m.damping_n = 1.25e-4;
  } else if (name == "3d-linear") {
    m.shape = ForceShape::linear;
    m.damping_n = 1.25e-4;
  } else if (name == "lammps-chute-hooke" || name == "lammps-chute-hertz") {
    m.parametrization = Parametrization::lammps;
    m.shape = name == "lammps-chute-hooke" ? ForceShape::linear : ForceShape::hertz;
    m.damping_n = 50.0;  // gamma_n; gamma_t 0 (dampflag 0)
  } else {
    throw std::invalid_argument("unknown contact preset '" + std::string(name) +
                                "' (known: 2d-linear, 3d-hertz, 3d-linear, lammps-chute-hooke, lammps-chute-hertz)");
  }
  return m;
}

double velocity_verlet_dt_limit(const ContactModel& model, int dim, double min_mass, double min_radius,
                                double overlap_fraction) {
  model.validate();
  require(min_mass > 0.0, "the lightest particle mass must be > 0", min_mass);
  require(min_radius > 0.0, "the smallest radius must be > 0", min_radius);
  // Tangent stiffness per unit k: 1 for a linear spring; dF/d(delta) of the Hertz spring at the
  // reference overlap (paper: 1.5 sqrt(delta/d); LAMMPS: 1.5 sqrt(delta R_i R_j / (R_i + R_j))).
  const double diameter = 2.0 * min_radius;
  const double delta = overlap_fraction * diameter;
  double shape_factor = 1.0;
  if (model.shape == ForceShape::hertz) {
    shape_factor = model.parametrization == Parametrization::paper ? 1.5 * std::sqrt(delta / diameter)
                                                                   : 1.5 * std::sqrt(delta * 0.5 * min_radius);
  }
  const double inertia_factor = dim == 3 ? 0.4 : 0.5;
  // Two equal light particles: normal inverse reduced mass 2/m; tangential adds the rolling
  // inertia of each, R^2 / I = 1 / (inertia_factor m).
  const double inv_m_normal = 2.0 / min_mass;
  const double inv_m_tangential = 2.0 * (1.0 + 1.0 / inertia_factor) / min_mass;
  const double omega_n_sq = model.k_n * shape_factor * inv_m_normal;
  const double omega_t_sq = model.mu > 0.0 ? model.k_t * shape_factor * inv_m_tangential : 0.0;
  return 2.0 / std::sqrt(std::max(omega_n_sq, omega_t_sq));
}

}  // namespace dem
