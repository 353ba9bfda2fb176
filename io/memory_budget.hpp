// Refusing, before anything is allocated, a particle count the machine cannot hold: a data file's
// header or a config can ask for 10^9 particles in one number, and finding out by std::bad_alloc
// takes minutes and leaves a run directory that says "running".
#pragma once

#include <sys/resource.h>

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <stdexcept>
#include <string>

namespace dem {

// Bytes per particle a run may need at its peak. The simulation itself holds a few hundred
// (Simulation::memory(): particle columns, pair table, cell grid); building a loose scene and
// reading a data file peak several times higher, so the bound is generous on purpose: it is there
// to refuse counts that cannot fit by far, at once, not to squeeze the last run into memory.
inline constexpr double k_simulation_bytes_per_particle = 2000.0;

// The value of `key` (in kB) in a /proc file of "Key: value kB" lines, in bytes; 0 if absent.
inline double proc_kib_bytes(const char* file, const std::string& key) {
  std::ifstream in(file);
  std::string line;
  while (std::getline(in, line))
    if (line.rfind(key, 0) == 0) return std::strtod(line.c_str() + key.size(), nullptr) * 1024.0;
  return 0.0;
}

// A number from a one-line cgroup file ("max" and unreadable files: 0, no limit).
inline double cgroup_value(const std::string& file) {
  std::ifstream in(file);
  std::string word;
  if (!(in >> word) || word == "max") return 0.0;
  return std::strtod(word.c_str(), nullptr);
}

// The value of `key` in a cgroup v2 memory.stat ("key bytes" lines); 0 if absent.
inline double cgroup_stat(const std::string& file, const std::string& key) {
  std::ifstream in(file);
  std::string name;
  double value = 0.0;
  while (in >> name >> value)
    if (name == key) return value;
  return 0.0;
}

// What the cgroup v2 directory `dir` (its memory.max, memory.current, memory.stat) leaves this
// process, in bytes; 0 when it sets no limit. memory.current counts the page cache, which the
// kernel reclaims before it refuses memory, so the file-backed pages (memory.stat's `file`) are
// not counted as taken.
inline double cgroup_headroom(const std::string& dir) {
  const double limit = cgroup_value(dir + "/memory.max");
  if (limit <= 0.0) return 0.0;
  const double taken = cgroup_value(dir + "/memory.current") - cgroup_stat(dir + "/memory.stat", "file");
  return std::max(1.0, limit - std::max(0.0, taken));
}

// This process's cgroup v2 directory ("0::/path" in /proc/self/cgroup), or "" under cgroup v1.
inline std::string own_cgroup_directory() {
  std::ifstream in("/proc/self/cgroup");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("0::", 0) == 0) return "/sys/fs/cgroup" + line.substr(3);
  return "";
}

// The memory this process may still take, in bytes: the least of MemAvailable (/proc/meminfo),
// what its cgroup's memory.max leaves (cgroup v2, cgroup_headroom) and what its address-space
// limit (ulimit -v) leaves beside what it has mapped; 0 when none can be read (then nothing is
// refused).
inline double available_memory_bytes() {
  double available = proc_kib_bytes("/proc/meminfo", "MemAvailable:");
  auto tighten = [&](double bound) {
    if (bound > 0.0 && (available <= 0.0 || bound < available)) available = bound;
  };
  if (const std::string dir = own_cgroup_directory(); !dir.empty()) tighten(cgroup_headroom(dir));
  rlimit as{};
  if (getrlimit(RLIMIT_AS, &as) == 0 && as.rlim_cur != RLIM_INFINITY)
    tighten(std::max(1.0, static_cast<double>(as.rlim_cur) - proc_kib_bytes("/proc/self/status", "VmSize:")));
  return available;
}

inline std::string gigabytes(double bytes) {
  char text[32];
  std::snprintf(text, sizeof text, "%.3g GB", bytes / 1e9);
  return text;
}

// Throws std::invalid_argument naming `what` and the memory it needs when `particles` particles
// at `bytes_per_particle` would not fit into the memory available now (available_memory_bytes).
inline void check_memory_for(double particles, double bytes_per_particle, const std::string& what) {
  const double needed = particles * bytes_per_particle, available = available_memory_bytes();
  if (available > 0.0 && needed > available)
    throw std::invalid_argument(what + " needs about " + gigabytes(needed) + " of memory (" +
                                std::to_string(static_cast<std::uint64_t>(particles)) + " particles at about " +
                                std::to_string(static_cast<int>(bytes_per_particle)) + " B each), but only " +
                                gigabytes(available) + " is available");
}

}  // namespace dem
