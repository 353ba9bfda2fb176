// The files of a run directory that are not snapshots or checkpoints: the depth profiles (CSV,
// written whole and atomically), the time series (CSV, appended as the run goes, cut back to the
// checkpoint's step on resume), and the run's metadata (JSON, rewritten atomically).
#pragma once

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "tools/chute/slice_profiles.hpp"

namespace dem {

// Header: '#' lines (what, units, how averaged), then "z,<name>,<name>_err,..." and one row per slice.
void write_profiles_csv(const std::filesystem::path& file, const Profiles& profiles,
                        const std::vector<std::string>& comments);

struct TimeSeriesRow {
  std::uint64_t step;
  double time, kinetic_translational, kinetic_rotational, kinetic_per_particle, mass_flux;
  std::size_t contacts;
  double max_overlap, steps_per_second;
};

class TimeSeriesFile {
 public:
  // Opens `file` for appending. A fresh run (keep_until_step = 0) starts it with its header. A
  // resumed run takes the rows up to keep_until_step from `source` (the same file, or the one in
  // the directory it was resumed from) and drops any written after its checkpoint; a row that does
  // not read as a whole row (a write cut short, a damaged file) is dropped with a warning, and a
  // file from before the per-particle energy column gets it from `mobile_particles`.
  TimeSeriesFile(const std::filesystem::path& file, std::uint64_t keep_until_step,
                 const std::filesystem::path& source = {}, double mobile_particles = 1.0);
  void append(const TimeSeriesRow& row);
  const std::vector<std::string>& warnings() const { return warnings_; }

 private:
  std::filesystem::path file_;
  std::ofstream out_;
  std::vector<std::string> warnings_;
};

// The units of every time-series column and summary value (metadata.json's "units").
nlohmann::ordered_json run_output_units(int dimension);

}  // namespace dem
