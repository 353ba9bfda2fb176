// The scale-out path: writes a scene (fresh or running) as a LAMMPS data file and input script,
// so that the same chute can be run with LAMMPS on many MPI ranks:
//   directory/data.scene  atom_style sphere: Atoms (id type diameter density x y z ix iy iz) and
//                         Velocities (id vx vy vz wx wy wz); type 1 mobile, type 2 frozen
//   directory/in.scene    units lj, the mapped pair style, fix nve/sphere on type 1, the base held,
//                         gravity g = 1 tilted by the chute's angle (in degrees, as configured),
//                         the time step, thermo of the mobile kinetic energy, run N
// Run it with  cd directory && mpirun --allow-run-as-root -np 2 lmp -in in.scene [-var steps N]
// [-var newton on] [-var skin S].
//
// Units are the simulation's (the paper's reduced units, d = m = g = 1; LAMMPS `units lj`).
// LAMMPS gets mass as density * (pi/6) d^3, so the density written is mass / ((pi/6) d^3), for 2D
// disks too (LAMMPS's read_data uses the sphere volume in 2D as well). 2D scenes (disks in x-z,
// spinning about y) are written in LAMMPS's 2D plane: our (x, z) is LAMMPS's (x, y), our spin
// omega_y is LAMMPS's -omega_z (a proper rotation of the axes), with fix nve/sphere disc.
//
// The contact law: our LAMMPS-parametrised presets ("lammps-chute-hooke", "lammps-chute-hertz") are
// LAMMPS's own gran/hooke/history and gran/hertz/history, so the export is exact. The paper's law
// (Ertas et al., Eqs. 1-6) is mapped for identical spheres of diameter d and mass m:
//   k_n(LAMMPS) = k_n  (linear)   or  2 k_n / d  (Hertz: sqrt(delta/d) = (2/d) sqrt(delta R R/(2R)))
//   k_t(LAMMPS) = k_s  (linear)   or  2 k_s / d  (Hertz)
//   gamma_n = k_n(LAMMPS) tau_n / m_eff,  gamma_t = k_t(LAMMPS) tau_s / m_eff,  m_eff = m / 2
//   xmu = mu,  dampflag = 1 if tau_s > 0
// with the base left out of the integration instead of fix freeze (which would make m_eff = m at
// base contacts) and written with mass m, so that m_eff = m / 2 at every contact, as the paper's
// mass-free damping needs. What still differs is listed in LammpsContactMapping::inexact and in
// docs/lammps_export.md (chiefly the spin lever: |r12|/2 in the paper, R in LAMMPS).
//
// A LAMMPS data file carries no contact history: an exported running state restarts every contact
// with zero tangential displacement (LAMMPS's run and a Simulation built from the same columns
// agree; a run that went on from the exported step would not).
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "kernel/models/contact_model.hpp"
#include "kernel/neighbor_list.hpp"
#include "kernel/primitives/periodic_box.hpp"
#include "soa/particle_columns.hpp"

namespace dem {

// LAMMPS's pair_style gran/{hooke,hertz}/history arguments and how the base is held.
struct LammpsContactMapping {
  ForceShape shape = ForceShape::linear;
  double k_n = 0.0, k_t = 0.0, gamma_n = 0.0, gamma_t = 0.0, xmu = 0.0;
  int dampflag = 0;
  // true: fix freeze on the base (LAMMPS's m_eff is then the mobile mass, as LammpsLaw has it);
  // false: the base is left out of fix nve/sphere and m_eff = m_i m_j / (m_i + m_j) everywhere.
  bool freeze_base = true;
  // > 0: every frozen particle is written with this mass (the paper law's mapping, see above);
  // 0: true masses.
  double frozen_mass = 0.0;
  // What the LAMMPS run does not reproduce of ours, one sentence each; empty: the same law.
  std::vector<std::string> inexact;

  // "gran/hooke/history 200000 57142.857142857145 50 0 0.5 0", every number round-tripping.
  std::string pair_style() const;
};

// Maps `model` for the particles of a scene: the reference diameter d and mass m are the means
// over the mobile particles (over all when none is mobile). Throws std::invalid_argument for an
// invalid model, an empty scene, or a friction coefficient above LAMMPS's limit of 1e4.
template <int Dim>
LammpsContactMapping map_contact_model_to_lammps(const ContactModel& model, const ParticleColumns<Dim>& particles);

// The LAMMPS-parametrised law (Parametrization::lammps: our LammpsLaw, which is LAMMPS's own pair
// style) with the coefficients map_contact_model_to_lammps gives `model` on these particles: a
// LAMMPS-parametrised model is returned as it is. Exported, it is written exactly, its base held by
// fix freeze, and LAMMPS and our kernel run the same law force for force (dem_lammps_run with these
// numbers, bench/side_by_side.py). Against the paper's law itself it differs by the spin lever
// (R = d/2, not |r12|/2) and at base contacts by m_eff (the mobile mass, not m/2).
template <int Dim>
ContactModel lammps_parametrised_model(const ContactModel& model, const ParticleColumns<Dim>& particles);

struct LammpsExportOptions {
  std::uint64_t steps = 1000;        // in.scene's `variable steps index N` (-var steps overrides)
  std::uint64_t thermo_every = 100;  // thermo output interval (the last step is always printed)
  double skin = NeighborSettings{}.skin;  // in.scene's `variable skin index S` (-var skin overrides)
  bool newton = false;  // in.scene's `variable newton index off` (-var newton on), as LAMMPS's chute benchmark
  std::uint64_t dump_every = 0;      // > 0: dump custom to dump.scene.<step> every this many steps
};

struct LammpsExportSummary {
  std::filesystem::path data_file, input_file;
  LammpsContactMapping mapping;
  std::uint32_t id_offset = 0;  // LAMMPS id = our id + id_offset (1 when the scene has id 0)
  std::size_t atoms = 0, frozen = 0;
};

// Writes directory/data.scene and directory/in.scene (creating the directory), each atomically
// (a temporary file renamed over it). Positions are written in [0, L) with image flags from
// image_x, image_y, so LAMMPS's unwrapped coordinates continue ours. Atoms are sorted by id.
// The last line LAMMPS prints is
//   dem_export final step <N> ke_trans <E_t> ke_rot <E_r>
// with the kinetic energies of the mobile particles (%.17g). Throws std::invalid_argument for a
// scene it cannot write (empty, dt <= 0, a tilt outside [0, 90) degrees, ids that overflow
// LAMMPS's 32-bit signed ids) and std::runtime_error naming the file on an I/O failure.
template <int Dim>
LammpsExportSummary export_lammps_scene(const std::filesystem::path& directory, const ParticleColumns<Dim>& particles,
                                        const PeriodicBox& box, const ContactModel& model,
                                        double tilt_degrees, double dt, const LammpsExportOptions& options = {});

}  // namespace dem
