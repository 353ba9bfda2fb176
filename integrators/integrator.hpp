// The step's integrator, chosen at run time and made a type once per Simulation::run().
//
// An integrator is a policy type (velocity_verlet.hpp, gear.hpp) with:
//   force_law(law)          the law as the force stage must see it (Gear advances u_t by the
//                           trapezoid rule through a wrapper; Verlet hands the law on)
//   dt_limit(verlet_limit)  its stability limit, from velocity Verlet's of the stiffest contact
//   start(p)                after the first forces of a simulation
//   begin_run(p, dt, ref)   before the first force evaluation of a run() call, on all slots;
//                           returns the largest squared displacement since the last build
//   between_steps(p, range, dt, ref, body)   the fused sweep between two steps, on a block of
//                           slots whose forces are final, forces reset to the body force after
//   end_run(p, range, dt, ref, body)         the last step's completion
//   carries_columns(), follow_reorder(new_slot), bytes()   its own columns, if any
// A new integrator is one new file with such a type, an entry in Integrator and IntegratorState,
// and its name in integrator_kind().
#pragma once

#include <variant>

#include "integrators/gear.hpp"
#include "integrators/velocity_verlet.hpp"

namespace dem {

// velocity_verlet: kick-drift-kick, symplectic, stable for omega_0 dt < 2.
// gear3: the paper's third-order Gear predictor-corrector, stable for omega_0 dt < sqrt(2);
//   forces see the predicted positions and velocities; 96 B more per particle.
enum class Integrator { velocity_verlet, gear3 };

using IntegratorState = std::variant<VelocityVerlet, Gear3>;

inline IntegratorState make_integrator(Integrator kind) {
  if (kind == Integrator::gear3) return Gear3{};
  return VelocityVerlet{};
}

}  // namespace dem
