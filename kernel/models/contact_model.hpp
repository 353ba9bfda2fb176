// Run-time description of a contact law (what a config file or preset names), its validation, the
// Table I presets, the velocity-Verlet stability limit, and the one switch that turns the run-time
// choice into a compile-time law type. The switch runs once per run, never per contact.
#pragma once

#include <string>
#include <string_view>
#include <utility>

#include "lammps_law.hpp"
#include "paper_law.hpp"

namespace dem {

enum class Parametrization { paper, lammps };

struct ContactModel {
  Parametrization parametrization = Parametrization::paper;
  ForceShape shape = ForceShape::linear;
  double k_n = 0.0;
  double k_t = 0.0;        // paper: k_s; LAMMPS: k_t
  double damping_n = 0.0;  // paper: tau_n (time); LAMMPS: gamma_n (1/time, times m_eff)
  double damping_t = 0.0;  // paper: tau_s;        LAMMPS: gamma_t (0 for dampflag 0)
  double mu = 0.0;

  // Throws std::invalid_argument naming the offending value.
  void validate() const;
  std::string describe() const;
};

// Table I of the paper, in reduced units (d = m = g = 1):
//   "2d-linear": k_n = 2e5, tau_n = 8.375e-5, k_s/k_n = 2/7, tau_s = 0, mu = 0.5
//   "3d-hertz":  the same with Hertz springs and tau_n = 1.25e-4
//   "3d-linear": the paper's 3D runs with linear springs, all else as "3d-hertz"
//   "lammps-chute-hooke", "lammps-chute-hertz": LAMMPS's chute benchmark (in.hooke): LAMMPS
//     parametrisation, k_n = 2e5, k_t = 2/7 k_n, gamma_n = 50, gamma_t = 0, mu = 0.5
// Throws std::invalid_argument for an unknown name.
ContactModel contact_preset(std::string_view name);

// Largest time step for which velocity Verlet is stable on the stiffest contact: omega_0 dt < 2,
// with omega_0 the larger of the normal and the tangential (spring plus rolling inertia)
// frequencies for the lightest particle pair. A Hertz spring's stiffness grows with overlap; it
// is taken at overlap_fraction of the contact diameter (the overlap guard's default).
double velocity_verlet_dt_limit(const ContactModel& model, int dim, double min_mass, double min_radius,
                                double overlap_fraction = 0.05);

// Calls visit(law) with the law type that compiles exactly what the model needs.
template <class Visitor>
decltype(auto) visit_contact_law(const ContactModel& m, Visitor&& visit) {
  auto pick_shape = [&]<bool Friction, bool Damped>() -> decltype(auto) {
    auto make = [&]<ForceShape Shape>() -> decltype(auto) {
      if (m.parametrization == Parametrization::paper)
        return visit(PaperLaw<Shape, Friction, Damped>{m.k_n, m.k_t, m.damping_n, m.damping_t, m.mu});
      return visit(LammpsLaw<Shape, Friction, Damped>{m.k_n, m.k_t, m.damping_n, m.damping_t, m.mu});
    };
    if (m.shape == ForceShape::hertz) return make.template operator()<ForceShape::hertz>();
    return make.template operator()<ForceShape::linear>();
  };
  const bool friction = m.mu > 0.0;
  const bool damped = friction && m.damping_t > 0.0;
  if (!friction) return pick_shape.template operator()<false, false>();
  if (damped) return pick_shape.template operator()<true, true>();
  return pick_shape.template operator()<true, false>();
}

}  // namespace dem
