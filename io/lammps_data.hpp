// LAMMPS text I/O for side-by-side runs: reads a data file of atom_style sphere (the chute
// benchmark's data.chute) into particle columns, and writes `dump custom` snapshots that LAMMPS's
// own tools, OVITO and bench/side_by_side.py read.
//
// Units are the file's own (LAMMPS `units lj` for data.chute: d = 1, density 1, so m = pi/6).
// Mass = density * pi d^3 / 6, as atom_style sphere defines it (LAMMPS's read_data uses the sphere
// volume for `dimension 2` files too).
//
// 2D: LAMMPS's disks lie in its x-y plane, ours in x-z (spinning about y). The 2D reader and dump
// map the axes by the proper rotation `chute export` uses (tools/chute/lammps_export.hpp): LAMMPS
// (x, y, z) is our (x, z, -y), so LAMMPS's omega_z is our -omega_y.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

#include "kernel/primitives/periodic_box.hpp"
#include "soa/particle_columns.hpp"

namespace dem {

struct LammpsData {
  ParticleColumns<3> particles;  // ParticleId value = LAMMPS atom id
  PeriodicBox box;               // x and y lengths of the periodic box
  double origin_x = 0.0, origin_y = 0.0;  // xlo, ylo: subtracted from every x, y position
  double z_lo = 0.0, z_hi = 0.0;          // the file's z bounds (our z is open; kept for dumps)
  int atom_types = 0;
  std::size_t frozen = 0;
  // Frozen particles whose Velocities line was not all zero. freeze() zeroes them; LAMMPS's fix
  // freeze keeps them and lets them enter contact damping, so a non-zero count means the two
  // programs do not simulate the same thing.
  std::size_t frozen_with_velocity = 0;
};

// Reads a LAMMPS data file of atom_style sphere: header counts and box, an `Atoms` section with
// `id type diameter density x y z [ix iy iz]` and an optional `Velocities` section with
// `id vx vy vz wx wy wz`. x and y are periodic: positions are shifted by (xlo, ylo) and wrapped into
// [0, L), the image flags ix, iy counting every wrap. Atoms of type frozen_type (0: none) are frozen.
// Comments (#) and CRLF line ends are accepted. Throws std::runtime_error "path:line: what was
// expected" for a malformed or truncated file, a missing or duplicate atom, an unknown section or
// header keyword, or a triclinic box.
LammpsData read_lammps_data(const std::string& path, int frozen_type);

// A `dimension 2` data file (as `chute export` writes for a 2D scene): x periodic, y open (our z),
// every z exactly 0. Positions keep their y (our z) as written; the box is L_x by 1, as our 2D
// scenes are (the y length of a 2D box is unused).
struct LammpsPlaneData {
  ParticleColumns<2> particles;  // ParticleId value = LAMMPS atom id
  PeriodicBox box;
  double origin_x = 0.0;  // xlo: subtracted from every x position
  int atom_types = 0;
  std::size_t frozen = 0;
  std::size_t frozen_with_velocity = 0;  // as in LammpsData
};

// Reads a 2D data file as read_lammps_data reads a 3D one, with the same errors, and also refuses
// an atom off the plane (z != 0) and a velocity or spin out of it (vz, wx, wy != 0).
LammpsPlaneData read_lammps_data_2d(const std::string& path, int frozen_type);

// Writes a LAMMPS `dump custom` snapshot, atoms sorted by id:
//   ITEM: ATOMS id type x y z vx vy vz omegax omegay omegaz fx fy fz tqx tqy tqz radius ix iy iz
// with every number printed %.17g (round-trips exactly); type is 2 for frozen particles, else 1;
// ix, iy the periodic image counts (iz 0: z is open). Ids are the particle ids, shifted by one when
// they start at 0 (LAMMPS's read_dump refuses id 0), as `chute export` numbers the atoms.
// Box bounds are "pp pp ss": [0, L) in x and y, and the particles' z extent (z is open).
// Atomic (io/atomic_file.hpp): an existing good file is never replaced by a partial one.
// Throws std::runtime_error (std::system_error) naming the file on any I/O failure.
void write_lammps_dump(const std::string& path, const ParticleColumns<3>& particles, const PeriodicBox& box,
                       std::uint64_t step);

// The same dump of 2D disks in LAMMPS's 2D frame (x, our z, 0), every vector rotated as the
// reader's (above): box bounds "pp ss pp" ([0, L_x), the z extent, [-0.5, 0.5]), iy = iz = 0.
void write_lammps_dump(const std::string& path, const ParticleColumns<2>& particles, const PeriodicBox& box,
                       std::uint64_t step);

}  // namespace dem
