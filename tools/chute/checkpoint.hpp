// The chute driver's checkpoint: one binary file with everything a run needs to continue bit for
// bit: the configuration text, the box, every particle column (forces, torques and image counters
// included), what Simulation::Resumed carries (contact history, step, build count, a Gear run's
// derivative columns), and two opaque strings (the driver's running averages and detector state,
// the random generator's state). The layout, byte by byte, is in docs/checkpoint.md.
//
// A write replaces the file atomically (io/atomic_file.hpp), so a crash leaves the previous
// checkpoint valid. A read checks magic, byte order, version, length, CRC-32 and dimension, then
// that the columns agree in length and that every history contact names particles; every error
// is a CheckpointError whose message names the file and the problem.
#pragma once

#include <cstdint>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <string_view>

#include "kernel/primitives/periodic_box.hpp"
#include "kernel/simulation.hpp"
#include "soa/particle_columns.hpp"
#include "tools/chute/slice_profiles.hpp"
#include "tools/chute/steady_state.hpp"

namespace dem {

inline constexpr std::uint32_t k_checkpoint_version = 1;

class CheckpointError : public std::runtime_error {
 public:
  CheckpointError(const std::filesystem::path& file, const std::string& problem)
      : std::runtime_error("checkpoint " + file.string() + ": " + problem) {}
};

template <int Dim>
struct CheckpointContents {
  std::string config_toml;  // the run's configuration as TOML text (stored as given)
  PeriodicBox box;
  ParticleColumns<Dim> particles;  // as after the saved step, forces and torques included
  typename Simulation<Dim>::Resumed resumed;
  std::string driver_state;  // opaque bytes: the driver's averages and detector state
  std::string rng_state;     // opaque bytes: the random generator's state
};

// What a checkpoint of `sim` holds. Calls sim.sync_point() first (a rebuild and reorder), without
// which a resumed run would not repeat the original bit for bit; the original may run on after.
template <int Dim>
CheckpointContents<Dim> capture_checkpoint(Simulation<Dim>& sim, std::string config_toml, std::string driver_state,
                                           std::string rng_state) {
  sim.sync_point();
  return {std::move(config_toml), sim.box(), sim.particles(), sim.resume_point(), std::move(driver_state),
          std::move(rng_state)};
}

// Where a chute run is in its life: developing (until steady, or until the averaging window),
// averaging (the depth profiles), done.
enum class RunPhase { developing, averaging, done };

// The chute driver's own state, the DRVR section's bytes: text, every double in hexfloat, so that a
// resumed run continues bit for bit (docs/checkpoint.md). The detector's stopped flux is not part
// of it: the driver derives it from the scene.
struct DriverState {
  RunPhase phase = RunPhase::developing;
  std::uint64_t steady_at = 0, averaging_from = 0;
  std::vector<double> averaged_flux;  // the flux of every sample of the averaging window so far
  SteadyStateDetector detector;
  SliceAverager averager;             // not stored while developing
};

std::string encode_driver_state(const DriverState& state);
// Throws std::runtime_error when the text is not a driver state.
DriverState decode_driver_state(const std::string& text);

// Replaces `file` atomically; refuses (before touching anything) contents the reader would refuse.
template <int Dim>
void write_checkpoint(const std::filesystem::path& file, const CheckpointContents<Dim>& contents);

// The dimension (2 or 3) a checkpoint holds, from its header alone (no checksum pass), so that a
// driver can choose read_checkpoint<2> or <3>.
int checkpoint_dimension(const std::filesystem::path& file);

// Whether `file` starts with a checkpoint's magic bytes, or an xz stream's (the study's saved
// checkpoints), or is a checkpoint cut inside its magic, whatever its name.
bool looks_like_checkpoint(const std::filesystem::path& file);

template <int Dim>
CheckpointContents<Dim> read_checkpoint(const std::filesystem::path& file);

// CRC-32 of zlib, gzip and PNG (zlib's own crc32); chainable: crc32(b, crc32(a)) == crc32(a + b).
// The checkpoint's checksum; exposed for tests and tools.
std::uint32_t crc32(std::string_view bytes, std::uint32_t crc = 0);

extern template void write_checkpoint<2>(const std::filesystem::path&, const CheckpointContents<2>&);
extern template void write_checkpoint<3>(const std::filesystem::path&, const CheckpointContents<3>&);
extern template CheckpointContents<2> read_checkpoint<2>(const std::filesystem::path&);
extern template CheckpointContents<3> read_checkpoint<3>(const std::filesystem::path&);

}  // namespace dem
