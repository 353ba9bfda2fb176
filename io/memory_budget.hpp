// Refusing, before anything is allocated, a particle count the machine cannot hold: a data file's
// header or a config can ask for 10^9 particles in one number, and finding out by std::bad_alloc
// takes minutes and leaves a run directory that says "running".
#pragma once

#include <cstdint>
#include <cstdio>
#include <fstream>
#include <stdexcept>
#include <string>

namespace dem {

// Bytes per particle a run may need at its peak. The simulation itself holds a few hundred
// (Simulation::memory(): particle columns, pair table, cell grid); building a loose scene and
// reading a data file peak several times higher, so the bound is generous on purpose: it is there
// to refuse counts that cannot fit by far, at once, not to squeeze the last run into memory.
inline constexpr double k_simulation_bytes_per_particle = 2000.0;

// MemAvailable of /proc/meminfo in bytes; 0 when it cannot be read (then nothing is refused).
inline double available_memory_bytes() {
  std::ifstream in("/proc/meminfo");
  std::string key;
  double kib = 0.0;
  std::string unit;
  while (in >> key >> kib >> unit)
    if (key == "MemAvailable:") return kib * 1024.0;
  return 0.0;
}

inline std::string gigabytes(double bytes) {
  char text[32];
  std::snprintf(text, sizeof text, "%.3g GB", bytes / 1e9);
  return text;
}

// Throws std::invalid_argument naming `what` and the memory it needs when `particles` particles
// at `bytes_per_particle` would not fit into the memory available now.
inline void check_memory_for(double particles, double bytes_per_particle, const std::string& what) {
  const double needed = particles * bytes_per_particle, available = available_memory_bytes();
  if (available > 0.0 && needed > available)
    throw std::invalid_argument(what + " needs about " + gigabytes(needed) + " of memory (" +
                                std::to_string(static_cast<std::uint64_t>(particles)) + " particles at about " +
                                std::to_string(static_cast<int>(bytes_per_particle)) + " B each), but only " +
                                gigabytes(available) + " is available");
}

}  // namespace dem
