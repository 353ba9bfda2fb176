// One chute run, from a config or a checkpoint to its run directory:
//   developing  run, sampling the time series, until the steady-state detector says steady (mode
//               steady) or until `steps - average_steps` (mode fixed);
//   averaging   sample the depth profiles for `average_steps`;
//   done        write profiles, metadata and a final checkpoint, and say what the flow did.
// In steady mode a stopped, lifted-off or accelerating flow, or max_steps without a steady state,
// ends the run with that verdict; a fixed-length run takes all its steps and reports the verdict.
// Checkpoints are written every checkpoint_every steps and when a stop is asked for (SIGINT, SIGTERM); a scheduled one is a sync point (Simulation::sync_point), so a run resumed
// from it repeats the rest of the uninterrupted run bit for bit.
#pragma once

#include <atomic>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>

#include "kernel/simulation.hpp"
#include "tools/chute/checkpoint.hpp"
#include "tools/chute/chute_config.hpp"
#include "tools/chute/run_lock.hpp"
#include "tools/chute/run_outputs.hpp"
#include "tools/chute/slice_profiles.hpp"
#include "tools/chute/state_guard.hpp"
#include "tools/chute/steady_state.hpp"

namespace dem {

// Raised when the state goes bad (NaN/Inf, an overlap above the guard): names particle and step.
struct RunStateError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// Raised when memory runs out after the setup; metadata.json then says "failed".
struct RunOutOfMemory : std::runtime_error {
  using std::runtime_error::runtime_error;
};

template <int Dim>
class ChuteRun {
 public:
  // A fresh run: builds the scene. Refuses a directory that already holds a run, one that another
  // run is writing, and one that holds files of the names a run writes but is not a run's.
  static std::unique_ptr<ChuteRun> start(const ChuteConfig& config);
  // A run taken up from its checkpoint (overrides may lengthen it: run.steps, run.max_steps).
  // stop_after_step: the step the run will be asked to stop at (0: none), refused when it is not
  // after the checkpoint's, before anything changes.
  static std::unique_ptr<ChuteRun> resume(const std::filesystem::path& checkpoint,
                                          const std::vector<std::string>& overrides, std::uint64_t stop_after_step = 0);

  // Runs until done or until `stop` is set (then checkpoints and returns, interrupted = true).
  // Throws RunStateError when the state goes bad and RunOutOfMemory when memory runs out, each
  // after metadata.json says "failed".
  // stop_after_step > 0 ends the run there as if interrupted, with a checkpoint (the scheduled one
  // if it falls there; only then does the resumed run repeat the uninterrupted one bit for bit).
  RunSummary run(const std::atomic<bool>& stop, std::uint64_t stop_after_step = 0);

  const Simulation<Dim>& simulation() const { return *sim_; }
  const SliceAverager& averages() const { return averager_; }
  const ChuteConfig& config() const { return config_; }
  std::string scene_description() const { return scene_description_; }

 private:
  ChuteRun(ChuteConfig config, std::unique_ptr<Simulation<Dim>> sim);
  RunSummary run_steps(const std::atomic<bool>& stop, std::uint64_t stop_after_step);
  void sample(bool& stop_now);
  void extend();
  void check_resumed_length(bool finishes) const;
  void check_starting_state();
  std::string fault_epilogue() const;
  void begin_averaging();
  double base_area() const;
  double stopped_flux() const;
  void write_checkpoint_now();
  void write_snapshot();
  void write_metadata(const RunSummary& summary, const std::string& status) const;
  RunSummary summarize(bool interrupted) const;
  std::string driver_state() const;
  void restore_driver_state(const std::string& text);
  std::filesystem::path directory() const { return config_.output.directory; }

  ChuteConfig config_;
  std::unique_ptr<Simulation<Dim>> sim_;
  std::string scene_description_;
  RunPhase phase_ = RunPhase::developing;
  SteadyStateDetector detector_;
  SliceAverager averager_;
  std::vector<double> averaged_flux_;
  std::uint64_t steady_at_ = 0, averaging_from_ = 0;
  double steps_per_second_ = 0.0;
  double mobile_ = 1.0;
  double max_overlap_ = 0.0;
  TimeSeriesRow last_row_{};
  std::uint64_t resumed_from_ = 0;
  std::filesystem::path series_source_;  // a resumed run's earlier time series
  StateLimits limits_;
  RunDirectoryLock lock_;  // held while the run writes its directory
};

extern template class ChuteRun<2>;
extern template class ChuteRun<3>;

}  // namespace dem
