// Particle snapshots for ParaView: a VTK XML UnstructuredGrid (.vtu) of one vertex cell per
// particle, points at the particle centres, and point data
//   id (UInt32), radius, frozen (UInt8), velocity, omega, force (Float64; the last three 3-vectors),
// with the snapshot time as the field-data array TimeValue (which ParaView's reader shows as the
// time of the file). Units are the simulation's (the paper's reduced units, d = m = g = 1).
// Particles are written in id order, so a point index means the same particle in every snapshot of
// a run, whatever the storage order was. 2D disks are written at y = 0 (they move in x-z).
//
// Encodings: `binary` is the VTK XML inline binary form (base64 of a UInt64 byte count followed by
// the little-endian values), about 2.3 times smaller than `ascii`, which prints every Float64
// with 17 significant digits. Both round-trip every value exactly. (Appended raw binary would be
// smaller still, but it makes the file invalid XML, and the tests and other tools parse it as XML.)
#pragma once

#include <filesystem>

#include "soa/particle_columns.hpp"

namespace dem {

enum class VtuEncoding { ascii, binary };

// Writes `path` atomically (io/atomic_file.hpp: a temporary file beside it, renamed over it), so a
// reader (or a crash) never sees a partial snapshot. Throws std::runtime_error naming the file on
// any I/O failure.
template <int Dim>
void write_vtu(const std::filesystem::path& path, const ParticleColumns<Dim>& particles, double time,
               VtuEncoding encoding = VtuEncoding::binary);

// Writes `directory`/series.pvd atomically: a ParaView collection of every step_<N>.vtu in the
// directory, in step order, each at time N * dt, so that ParaView opens a run's snapshots as one
// time series. Called after each snapshot; a resumed run's rewritten snapshots keep their names.
void write_pvd_series(const std::filesystem::path& directory, double dt);

}  // namespace dem
