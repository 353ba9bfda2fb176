// The size of the last-level cache, for choices that depend on whether a system's columns stay
// cached between steps (the prefetches and the pool packing of force_stage.hpp).
#pragma once

#include <cstddef>
#include <fstream>
#include <string>

namespace dem {

// The largest cache level Linux lists for CPU 0 (sysfs; a VM lists its virtual CPU's, or, on
// some VMs, nothing), else 32 MiB. glibc's sysconf(_SC_LEVEL3_CACHE_SIZE) is not used: on the
// AMD EPYC VM it reports 512 MiB, the whole package's L3, where sysfs gives the 32 MiB one core
// sees. Read once.
inline std::size_t last_level_cache_bytes() {
  static const std::size_t bytes = [] {
    std::size_t best_level = 0, best_bytes = std::size_t{32} << 20;
    for (int index = 0; index < 8; ++index) {
      const std::string dir = "/sys/devices/system/cpu/cpu0/cache/index" + std::to_string(index) + "/";
      std::ifstream level_file(dir + "level"), size_file(dir + "size");
      std::size_t level = 0, size = 0;
      std::string unit;
      if (!(level_file >> level) || !(size_file >> size)) continue;
      size_file >> unit;  // "32768K"
      if (unit == "K") size <<= 10;
      else if (unit == "M") size <<= 20;
      if (level > best_level && size > 0) best_level = level, best_bytes = size;
    }
    return best_bytes;
  }();
  return bytes;
}

// Whether a step over `particles` touches more than the last-level cache holds, at about 256 B
// per particle (columns, pair table, history): then its data comes from memory at every step.
inline bool outgrows_cache(std::size_t particles) { return particles * 256 > last_level_cache_bytes(); }

}  // namespace dem
