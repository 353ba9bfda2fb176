// What a run says, and the files of its directory that are not snapshots or checkpoints: the
// verdict on the flow, the depth profiles (CSV, written whole and atomically), the time series
// (CSV, appended as the run goes, cut back to the checkpoint's step on resume), and the run's
// metadata (JSON, rewritten atomically: status, build, machine, scene, summary, units, config).
#pragma once

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "tools/chute/slice_profiles.hpp"
#include "tools/chute/steady_state.hpp"

namespace dem {

inline constexpr double k_unmeasured = std::numeric_limits<double>::quiet_NaN();

// What a finished (or stopped) run says.
struct RunSummary {
  FlowState flow = FlowState::developing;
  bool interrupted = false;
  bool steady_reached = false;
  // Values the run did not measure (no averaging window, no steady state) are NaN, or 0 for the
  // steps; metadata.json writes them as null.
  std::uint64_t steps = 0, steady_at_step = 0;
  double base_top = 0.0, surface_height = k_unmeasured;
  BulkValue bulk_phi{k_unmeasured, k_unmeasured, 0}, surface_vx{k_unmeasured, k_unmeasured, 0};
  // Bulk stress ratios, block by block: sigma_xz/sigma_zz (tan(theta) in steady flow),
  // sigma_xx/sigma_zz (1 + the normal stress anomaly), sigma_yy/sigma_zz (3D).
  BulkValue shear_ratio{k_unmeasured, k_unmeasured, 0}, xx_ratio{k_unmeasured, k_unmeasured, 0},
      yy_ratio{k_unmeasured, k_unmeasured, 0};
  double bulk_low = k_unmeasured, bulk_high = k_unmeasured;
  std::uint64_t averaged_from_step = 0;  // 0: no averaging window
  double flux = k_unmeasured, flux_error = k_unmeasured;
  double steps_per_second = 0.0;
  std::string verdict;  // one sentence on what the flow did
};

// What the verdict on the flow depends on.
struct FlowHistory {
  FlowState flow = FlowState::developing;
  bool fixed_length = false;      // run.mode = "fixed": the run takes its steps whatever the flow does
  std::uint64_t steady_at = 0;    // the step the detector judged the flow steady (0: never)
  std::uint64_t steps = 0;        // steps done
  bool averaged = false;          // the averaging window is complete
  std::string last_window;        // the detector's last window (SteadyStateDetector::describe)
};

// One sentence on what the flow did (RunSummary::verdict).
std::string flow_verdict(const FlowHistory& history);

// The summary line the command prints after the verdict: the bulk values with their errors, or,
// without an averaging window, the steps and the speed.
std::string summary_line(const RunSummary& summary, int dimension, int threads);

// What metadata.json says besides the summary.
struct RunMetadata {
  std::string status;  // running, interrupted, failed, finished
  int dimension = 3;
  double tilt_degrees = 0.0;
  std::size_t particles = 0;
  int threads = 1;
  std::uint64_t neighbor_builds = 0;
  std::string scene;        // how the scene was made (or where it was resumed from)
  std::string config_toml;  // the full configuration
};

// Replaces `file` atomically with the run's metadata; unmeasured values (NaN, step 0) are null.
void write_run_metadata(const std::filesystem::path& file, const RunMetadata& meta, const RunSummary& summary);

// The status a metadata.json records; "unknown" when it cannot be read or names none.
std::string recorded_status(const std::filesystem::path& file);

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
