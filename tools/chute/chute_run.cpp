#include "tools/chute/chute_run.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <new>
#include <tuple>

#ifdef _OPENMP
#include <omp.h>
#endif

#include "io/atomic_file.hpp"
#include "io/lammps_data.hpp"
#include "kernel/energy.hpp"
#include "kernel/primitives/exact_text.hpp"
#include "kernel/primitives/thread_range.hpp"
#include "tools/chute/block_statistics.hpp"
#include "tools/chute/checkpoint.hpp"
#include "tools/chute/chute_scenes.hpp"
#include "tools/chute/layer_packing.hpp"
#include "tools/chute/progress_line.hpp"
#include "tools/chute/run_outputs.hpp"
#include "tools/chute/stacked_layer.hpp"
#include "tools/chute/state_guard.hpp"
#include "tools/chute/thread_governor.hpp"
#include "tools/chute/vtu_writer.hpp"

namespace dem {
namespace {

namespace fs = std::filesystem;

SimulationSettings settings_for(const ChuteConfig& c) {
  SimulationSettings s;
  s.contact = c.contact;
  s.body_force = BodyForce::chute(c.run.tilt_degrees);
  s.dt = c.run.dt;
  s.allow_unstable_dt = c.run.allow_unstable_dt;
  s.integrator = c.run.integrator;
  s.neighbors.flow_frame = c.run.flow_frame;
  s.neighbors.cell_order = c.run.cell_order;
  // The kernel's own guard checks every sample interval, inside the run, so that a bad state is
  // caught within sample_every steps of where it began.
  s.guard.check_finite = true;
  s.guard.overlap_limit = c.measure.overlap_guard;
  s.guard.check_every = c.measure.sample_every;
  return s;
}

void use_threads(const ChuteConfig& c) {
#ifdef _OPENMP
  if (c.run.threads > omp_get_num_procs())
    std::fprintf(stderr, "chute: warning: run.threads = %d is above the %d processors: every step waits for threads that "
                 "share a core, many times slower\n", c.run.threads, omp_get_num_procs());
  if (c.run.threads > 0) omp_set_num_threads(c.run.threads);
#else
  (void)c;
#endif
}

// 2D disks as 3D columns (y = 0), for the LAMMPS dump writer.
template <int Dim>
ParticleColumns<3> as_three_dimensional(const ParticleColumns<Dim>& p) {
  if constexpr (Dim == 3) {
    return p;
  } else {
    ParticleColumns<3> q;
    auto source = std::tie(p.pos_x, p.pos_y, p.pos_z, p.vel_x, p.vel_y, p.vel_z, p.omega_x, p.omega_y, p.omega_z,
                           p.force_x, p.force_y, p.force_z, p.torque_x, p.torque_y, p.torque_z, p.radius, p.mass,
                           p.inv_mass, p.inv_inertia, p.id, p.image_x, p.image_y, p.frozen);
    auto target = std::tie(q.pos_x, q.pos_y, q.pos_z, q.vel_x, q.vel_y, q.vel_z, q.omega_x, q.omega_y, q.omega_z,
                           q.force_x, q.force_y, q.force_z, q.torque_x, q.torque_y, q.torque_z, q.radius, q.mass,
                           q.inv_mass, q.inv_inertia, q.id, q.image_x, q.image_y, q.frozen);
    target = source;
    return q;
  }
}

bool sets_key(const std::vector<std::string>& overrides, const std::string& key) {
  for (const std::string& o : overrides)
    if (o.substr(0, o.find('=')) == key) return true;
  return false;
}

// The files that make a directory a run's: a fresh run refuses to overwrite them.
constexpr const char* k_run_files[] = {"checkpoint.bin", "metadata.json", "timeseries.csv"};
// Every file of a fixed name a fresh run writes (or replaces) in its directory.
constexpr const char* k_written_files[] = {"checkpoint.bin", "metadata.json", "timeseries.csv", "config.toml",
                                           "profiles.csv"};

bool holds_run_files(const fs::path& dir) {
  for (const char* f : k_run_files)
    if (fs::exists(dir / f)) return true;
  return false;
}

// Refuses a directory a fresh run must not write: one holding a run's checkpoint (resume it
// instead), or files a run would overwrite where no run's metadata.json says they are a run's
// (a user's own config.toml, say).
void check_fresh_directory(const fs::path& dir) {
  if (fs::exists(dir / "checkpoint.bin"))
    throw std::invalid_argument("output directory " + dir.string() + " already holds a run; resume it with `chute resume " +
                                (dir / "checkpoint.bin").string() + "` or choose another output.directory");
  if (recorded_status(dir / "metadata.json") != "unknown") return;
  std::string found;
  for (const char* f : k_written_files)
    if (fs::exists(dir / f)) found += std::string(found.empty() ? "" : ", ") + f;
  if (!found.empty())
    throw std::invalid_argument("output directory " + dir.string() + " holds " + found +
                                " but no chute run's metadata.json: a run would overwrite them; choose another "
                                "output.directory");
}

// The directory of a fresh run, created, locked and checked again under the lock (another run may
// have taken it while this one built its scene); the leftovers of a run that died before its first
// checkpoint (nothing can resume it) are removed.
RunDirectoryLock claim_fresh_directory(const fs::path& dir) {
  RunDirectoryLock lock = RunDirectoryLock::creating(dir);
  check_fresh_directory(dir);
  if (holds_run_files(dir)) {
    std::fprintf(stderr, "chute: warning: %s holds a run that left no checkpoint (status '%s'); starting afresh there\n",
                 dir.string().c_str(), recorded_status(dir / "metadata.json").c_str());
    for (const char* f : k_written_files) fs::remove(dir / f);
  }
  return lock;
}

std::string describe(const ChuteSceneReport& r, int dim) {
  char text[256];
  std::snprintf(text, sizeof text, "%zu flowing on %zu base particles (%.3f per d%s, base top z = %.2f d), fill top z = %.1f d",
                r.flowing_particles, r.base_particles, r.base_areal_density, dim == 3 ? "^2" : "",
                r.base_top, r.fill_top);
  return text;
}

}  // namespace

template <int Dim>
ChuteRun<Dim>::ChuteRun(ChuteConfig config, std::unique_ptr<Simulation<Dim>> sim)
    : config_(std::move(config)), sim_(std::move(sim)) {
  const auto& p = sim_->particles();
  mobile_ = static_cast<double>(std::count(p.frozen.begin(), p.frozen.end(), std::uint8_t{0}));
  const std::uint64_t per_window = config_.run.window_steps / config_.measure.sample_every;
  detector_ = SteadyStateDetector(per_window, config_.run.max_speed);
  detector_.set_stopped_flux(stopped_flux());
  limits_ = chute_state_limits(p, base_area(), config_.run.dt);
}

// The base's area (3D) or length (2D): fluxes and slice densities are per unit of it.
template <int Dim>
double ChuteRun<Dim>::base_area() const {
  return Dim == 3 ? sim_->box().length_x * sim_->box().length_y : sim_->box().length_x;
}

// The flux of the mobile mass moving downslope at 1e-3 sqrt(g d): below it a window does not flow.
template <int Dim>
double ChuteRun<Dim>::stopped_flux() const {
  const auto& p = sim_->particles();
  double mass = 0.0;
  for (std::size_t i = 0; i < p.size(); ++i) mass += p.frozen[i] ? 0.0 : p.mass[i];
  return 1e-3 * mass / base_area();
}

template <int Dim>
std::unique_ptr<ChuteRun<Dim>> ChuteRun<Dim>::start(const ChuteConfig& config) {
  if (config.scene.dimension != Dim) throw std::logic_error("chute run of the wrong dimension");
  const fs::path dir = config.output.directory;
  check_fresh_directory(dir);  // before the scene is built, which can take minutes
  use_threads(config);
  if (config.scene.start == StartKind::checkpoint) {
    // Another run's state as the start of a new one (a tilt sweep up and down, for hysteresis):
    // particles, velocities, spins and contact history carry over; the step count, the detector
    // and the averages start afresh, and the forces are recomputed for the new body force.
    StartingState<Dim> saved = read_starting_state<Dim>(config.scene);
    typename Simulation<Dim>::Resumed state;
    state.history = std::move(saved.history);
    RunDirectoryLock lock = claim_fresh_directory(dir);
    auto sim = std::make_unique<Simulation<Dim>>(std::move(saved.particles), saved.box, settings_for(config), state);
    sim->refresh_forces();
    std::unique_ptr<ChuteRun> run(new ChuteRun(config, std::move(sim)));
    run->lock_ = std::move(lock);
    run->scene_description_ = "the state of " + config.scene.checkpoint + " (its step " +
                              std::to_string(saved.source_step) + ")" +
                              (config.scene.stack > 1 ? ", its mobile layer stacked " + std::to_string(config.scene.stack) +
                                                            " times"
                                                      : "") +
                              (config.scene.perturb > 0.0 ? ", its velocities kicked by rms " +
                                                                exact_text(config.scene.perturb) + " per axis (seed " +
                                                                std::to_string(config.scene.seed) + ")"
                                                          : "");
    run->check_starting_state();
    return run;
  }
  check_scene_memory(config.scene);
  ChuteScene<Dim> scene = make_chute_scene<Dim>(config.scene);
  RunDirectoryLock lock = claim_fresh_directory(dir);
  auto sim = std::make_unique<Simulation<Dim>>(std::move(scene.particles), scene.box, settings_for(config));
  std::unique_ptr<ChuteRun> run(new ChuteRun(config, std::move(sim)));
  run->lock_ = std::move(lock);
  run->scene_description_ = describe(scene.report, Dim);
  for (const std::string& w : scene.report.warnings) std::fprintf(stderr, "chute: warning: %s\n", w.c_str());
  run->check_starting_state();
  return run;
}

template <int Dim>
std::unique_ptr<ChuteRun<Dim>> ChuteRun<Dim>::resume(const fs::path& checkpoint, const std::vector<std::string>& overrides,
                                                     std::uint64_t stop_after_step) {
  CheckpointContents<Dim> saved = read_checkpoint<Dim>(checkpoint);
  const std::string stored_source = checkpoint.string() + " (its stored config)";
  check_resume_overrides(parse_chute_config(saved.config_toml, stored_source, {}, ConfigUse::resume), overrides);
  ChuteConfig config = parse_chute_config(saved.config_toml, stored_source + (overrides.empty() ? "" : " or --set"),
                                          overrides, ConfigUse::resume);
  if (config.scene.dimension != Dim)
    throw CheckpointError(checkpoint, "its stored config says scene.dimension = " + std::to_string(config.scene.dimension) +
                                          " but its header and particles are " + std::to_string(Dim) + "D");
  // The run goes on where its checkpoint is, unless output.directory says elsewhere; the time
  // series up to the checkpoint comes along from the checkpoint's directory.
  const fs::path source_dir = checkpoint.has_parent_path() ? checkpoint.parent_path() : fs::path(".");
  if (!sets_key(overrides, "output.directory")) config.output.directory = source_dir.string();
  const fs::path target_dir = config.output.directory;
  const bool elsewhere = !fs::exists(target_dir) || !fs::equivalent(target_dir, source_dir);
  RunDirectoryLock lock = elsewhere ? RunDirectoryLock::creating(target_dir) : RunDirectoryLock(target_dir);
  if (elsewhere && holds_run_files(target_dir))
    throw std::invalid_argument("output directory " + target_dir.string() +
                                " already holds a run; choose another output.directory to resume into");
  use_threads(config);
  auto sim = std::make_unique<Simulation<Dim>>(std::move(saved.particles), saved.box, settings_for(config), saved.resumed);
  std::unique_ptr<ChuteRun> run(new ChuteRun(config, std::move(sim)));
  run->lock_ = std::move(lock);
  run->restore_driver_state(saved.driver_state);
  // A steady-mode run that reached run.max_steps while averaging, when max_steps still ended the
  // window, kept its state and its window's start: it goes on averaging (run()).
  if (run->phase_ == RunPhase::done && config.run.mode == RunMode::steady && run->steady_at_ > 0 &&
      config.run.average_steps > 0 && !run->averager_.complete())
    run->phase_ = RunPhase::averaging;
  run->resumed_from_ = run->sim_->steps_done();
  run->series_source_ = source_dir / "timeseries.csv";
  run->scene_description_ = "resumed from " + checkpoint.string() + " at step " + std::to_string(run->resumed_from_);
  run->check_starting_state();  // a bad state first: it is what the user must know
  // A finished state whose finish was never recorded (killed between the last checkpoint and the
  // metadata) resumed as it is: no steps, then the outputs of a finished run.
  const bool finishes = recorded_status(source_dir / "metadata.json") != "finished" &&
                        !sets_key(overrides, "run.steps") && !sets_key(overrides, "run.max_steps");
  run->check_resumed_length(finishes);
  if (stop_after_step > 0 && stop_after_step <= run->resumed_from_)
    throw std::invalid_argument("--stop-after " + std::to_string(stop_after_step) + " is not after the run's step " +
                                std::to_string(run->resumed_from_));
  if (run->phase_ == RunPhase::done && config.run.mode == RunMode::fixed && run->resumed_from_ < config.run.steps)
    run->extend();  // a finished fixed-length run given more steps
  // The sample at the checkpoint's step was taken before it was written: a fixed run whose window
  // begins at that step (a developing run, or a finished one extended) begins averaging now, as a
  // run of this length would have.
  const RunConfig& rc = config.run;
  if (run->phase_ == RunPhase::developing && rc.mode == RunMode::fixed && rc.average_steps > 0 &&
      rc.steps - rc.average_steps == run->resumed_from_)
    run->begin_averaging();
  return run;
}

// A finished fixed-length run resumed with more steps runs on; its averaging window is then the
// last average_steps of the new length, which must not begin before the step it resumes from.
// The finished run's profiles are kept beside the new ones, under the step they end at.
template <int Dim>
void ChuteRun<Dim>::extend() {
  const RunConfig& rc = config_.run;
  const std::uint64_t now = sim_->steps_done();
  if (rc.average_steps > 0 && rc.steps - rc.average_steps < now)
    throw std::invalid_argument("resume: the run ended at step " + std::to_string(now) + "; to average its last " +
                                std::to_string(rc.average_steps) + " steps run.steps must be at least " +
                                std::to_string(now + rc.average_steps));
  phase_ = RunPhase::developing;
  averaged_flux_.clear();
  averager_ = SliceAverager();
  const fs::path old_profiles = fs::path(series_source_).parent_path() / "profiles.csv";
  if (fs::exists(old_profiles) && fs::equivalent(old_profiles.parent_path(), directory()))
    fs::rename(old_profiles, directory() / ("profiles_to_step_" + std::to_string(now) + ".csv"));
  // A window that begins at this step begins in resume(), as a developing run's does.
}

// A resume must leave the run steps to take, and must not cut into an averaging window that has
// begun or should have: a resumed run that did nothing would still rewrite its metadata and
// checkpoint, and one cut short would end without the profiles it was averaging.
template <int Dim>
void ChuteRun<Dim>::check_resumed_length(bool finishes) const {
  const RunConfig& rc = config_.run;
  const std::uint64_t now = resumed_from_;
  const std::string at = "the run is at step " + std::to_string(now);
  if (phase_ == RunPhase::done && finishes) return;
  if (phase_ == RunPhase::done) {
    if (rc.mode == RunMode::steady)
      throw std::invalid_argument("resume: " + at + " and finished in steady mode; to go on from its state start a "
                                  "new run from its checkpoint (scene.start = \"checkpoint\", docs/chute.md)");
    if (rc.steps <= now)
      throw std::invalid_argument("resume: " + at + " and finished; nothing to do with run.steps = " +
                                  std::to_string(rc.steps) + " (give more steps to run on)");
    return;  // extend() checks the new averaging window
  }
  if (rc.mode == RunMode::steady) {
    // An averaging run finishes its window whatever run.max_steps says (run()).
    if (phase_ != RunPhase::averaging && rc.max_steps <= now)
      throw std::invalid_argument("resume: " + at + "; run.max_steps = " + std::to_string(rc.max_steps) +
                                  " leaves no steps (give more)");
    return;
  }
  const std::uint64_t needed = phase_ == RunPhase::averaging ? averaging_from_ + rc.average_steps : now + rc.average_steps;
  if (rc.average_steps == 0 && rc.steps < now)
    throw std::invalid_argument("resume: " + at + "; run.steps = " + std::to_string(rc.steps) +
                                " is behind it (give more)");
  if (rc.steps < needed)
    throw std::invalid_argument("resume: " + at + (phase_ == RunPhase::averaging
                                                        ? ", averaging since step " + std::to_string(averaging_from_)
                                                        : std::string(", not yet averaging")) +
                                "; to average " + std::to_string(rc.average_steps) +
                                " steps run.steps must be at least " + std::to_string(needed));
}

// The kernel's guards and the driver's on the state a run starts from (a data file or a
// checkpoint can hold what no run would reach).
template <int Dim>
void ChuteRun<Dim>::check_starting_state() {
  try {
    sim_->check_guards();
  } catch (const SimulationFault& fault) {
    const FaultReport& r = fault.report();
    if (r.kind != FaultReport::Kind::overlap) throw RunStateError("the starting state: " + std::string(fault.what()));
    char text[256];
    std::snprintf(text, sizeof text, "the starting state has an overlap of %.6g of the contact diameter between particle ids %u and %u, above measure.overlap_guard = %g",
                  r.value, r.first.value, r.second.value, config_.measure.overlap_guard);
    throw RunStateError(text);
  }
  if (const auto bad = find_impossible_particle(sim_->particles(), limits_))
    throw RunStateError("the starting state: " + *bad);
}

template <int Dim>
std::string ChuteRun<Dim>::fault_epilogue() const {
  return fs::exists(directory() / "checkpoint.bin") ? "; the last good checkpoint is kept"
                                                    : "; no checkpoint was written before it (`chute run` starts it afresh)";
}

template <int Dim>
RunSummary ChuteRun<Dim>::run(const std::atomic<bool>& stop, std::uint64_t stop_after_step) {
  try {
    return run_steps(stop, stop_after_step);
  } catch (const std::bad_alloc& e) {
    // Memory ran out after the setup (a grown pair list, a checkpoint's buffer): the run cannot
    // go on, and its directory must not go on saying "running". Writing that needs a little
    // memory too; if even that fails, the error below is still what the user sees.
    const std::uint64_t step = sim_->steps_done();
    try {
      write_metadata(summarize(false), "failed");
    } catch (const std::exception&) {
    }
    throw RunOutOfMemory("out of memory at step " + std::to_string(step) + " (" + e.what() +
                         "); metadata.json says failed" + fault_epilogue());
  } catch (const RunStateError&) {
    throw;  // metadata.json already says failed
  } catch (const std::exception& e) {
    // An output that cannot be written (a full disk, a directory gone): the run cannot go on, and
    // its directory must not go on saying "running" if that much can still be written.
    // With a good checkpoint the run is resumable once the output can be written again, so it
    // says interrupted (what a scheduler resumes), not failed.
    const std::string status = fs::is_regular_file(directory() / "checkpoint.bin") ? "interrupted" : "failed";
    bool recorded = false;
    try {
      write_metadata(summarize(false), status);
      recorded = true;
    } catch (const std::exception&) {
    }
    throw std::runtime_error(std::string(e.what()) + " (at step " + std::to_string(sim_->steps_done()) + ")" +
                             (recorded ? "; metadata.json says " + status : std::string("; metadata.json could not be updated either")) +
                             fault_epilogue());
  }
}

template <int Dim>
RunSummary ChuteRun<Dim>::run_steps(const std::atomic<bool>& stop, std::uint64_t stop_after_step) {
  const RunConfig& rc = config_.run;
  const std::uint64_t every = config_.measure.sample_every;
  // metadata.json first: files without it are not taken for a run's (check_fresh_directory).
  write_metadata(summarize(false), "running");
  TimeSeriesFile series(directory() / "timeseries.csv", resumed_from_, series_source_, mobile_);
  for (const std::string& w : series.warnings()) std::fprintf(stderr, "chute: warning: %s\n", w.c_str());
  // The configuration the run goes on with (a resume's lengths and directory included).
  write_file_atomically(directory() / "config.toml", to_toml(config_));
  // run.max_steps bounds a steady-mode run's search for a steady state; a flow judged steady by
  // then is averaged for its whole window, past max_steps if need be.
  auto last_step = [&] {
    if (rc.mode == RunMode::fixed) return rc.steps;
    return steady_at_ > 0 ? std::max(rc.max_steps, averaging_from_ + rc.average_steps) : rc.max_steps;
  };
  ProgressLine progress(config_.output.progress_every, sim_->steps_done());
  ThreadGovernor governor(max_threads(), "chute");
  while (phase_ != RunPhase::done) {
    if (stop.load()) {
      progress.finish();
      write_checkpoint_now();
      RunSummary s = summarize(true);
      write_metadata(s, "interrupted");
      return s;
    }
    if (sim_->steps_done() >= last_step()) {
      phase_ = RunPhase::done;
      break;
    }
    governor.between_batches();
    try {
      sim_->run(std::min(every, last_step() - sim_->steps_done()));
    } catch (const SimulationFault& fault) {
      progress.finish();
      write_metadata(summarize(false), "failed");
      const bool overlap = fault.report().kind == FaultReport::Kind::overlap;
      throw RunStateError(std::string(fault.what()) + (overlap ? " (measure.overlap_guard sets the limit)" : "") +
                          fault_epilogue());
    }
    if (const auto bad = find_impossible_particle(sim_->particles(), limits_)) {
      progress.finish();
      write_metadata(summarize(false), "failed");
      throw RunStateError(*bad + " at step " + std::to_string(sim_->steps_done()) + fault_epilogue());
    }
    bool end_now = false;
    sample(end_now);
    steps_per_second_ = progress.steps_per_second();
    const std::uint64_t step = sim_->steps_done();
    TimeSeriesRow row = last_row_;
    row.steps_per_second = steps_per_second_;
    series.append(row);
    if (end_now) phase_ = RunPhase::done;
    const bool scheduled =
        phase_ != RunPhase::done && config_.output.checkpoint_every > 0 && step % config_.output.checkpoint_every == 0;
    if (scheduled) write_checkpoint_now();
    if (config_.output.snapshot_every > 0 && step % config_.output.snapshot_every == 0) write_snapshot();
    progress.update(step, last_step(), sim_->time(), row.kinetic_per_particle,
                    std::string(phase_ == RunPhase::averaging ? "averaging, " : "") + detector_.describe());
    if (stop_after_step > 0 && step >= stop_after_step && phase_ != RunPhase::done) {
      progress.finish();
      if (!scheduled) write_checkpoint_now();
      RunSummary s = summarize(true);
      write_metadata(s, "interrupted");
      return s;
    }
  }
  progress.finish();
  RunSummary s = summarize(false);
  if (averager_.complete()) {
    write_profiles_csv(directory() / "profiles.csv", averager_.result(),
                       {"chute depth profiles: " + std::string(Dim == 3 ? "3D spheres" : "2D disks") + ", tilt " +
                            std::to_string(rc.tilt_degrees) + " deg, " + config_.contact.describe(),
                        "averaged over steps " + std::to_string(averaging_from_) + " to " +
                            std::to_string(sim_->steps_done()) + ", slices of " + std::to_string(config_.measure.slice_width) +
                            " d; units are the paper's (d, m, g)",
                        "stress: compressive normal stresses positive; sigma_xz > 0 down the slope (steady: tan(theta) "
                        "sigma_zz); kinetic plus contact parts"});
  }
  write_checkpoint_now();
  write_metadata(s, "finished");
  return s;
}

template <int Dim>
void ChuteRun<Dim>::sample(bool& end_now) {
  const auto& p = sim_->particles();
  const std::uint64_t step = sim_->steps_done();
  // From positions alone: evaluating the law on every contact for it cost a few per cent of a
  // 2D run.
  max_overlap_ = sim_->largest_overlap().depth;
  if (phase_ == RunPhase::averaging)
    visit_contact_law(config_.contact,
                      [&](const auto& law) { averager_.sample(p, sim_->box(), sim_->contacts(), law); });
  const KineticEnergy ke = kinetic_energy(p);
  double momentum_x = 0.0;
  for (std::size_t i = 0; i < p.size(); ++i) momentum_x += p.frozen[i] ? 0.0 : p.mass[i] * p.vel_x[i];
  // Mass flux: the integral of rho v_x over z, i.e. total x momentum per base area (per unit width
  // in 3D; the 2D cell has no width).
  const double flux = momentum_x / base_area();
  last_row_ = {step,          sim_->time(), ke.translational, ke.rotational, ke.translational / mobile_, flux,
               sim_->contacts().touching_count(), max_overlap_, 0.0};
  detector_.add(ke.translational / mobile_, flux, layer_packing(p, base_area()));
  if (phase_ == RunPhase::averaging) {
    averaged_flux_.push_back(flux);
    if (averager_.complete()) end_now = true;
    return;
  }
  const RunConfig& rc = config_.run;
  const FlowState state = detector_.state();
  // A steady-mode run ends on a verdict; a fixed-length run takes its steps whatever the flow does
  // (a static pile is watched on purpose, for creep).
  if (rc.mode == RunMode::steady && ends_steady_run(state)) {
    end_now = true;
    return;
  }
  const bool due = rc.mode == RunMode::fixed ? step >= rc.steps - rc.average_steps : state == FlowState::steady;
  if (!due) return;
  if (rc.mode == RunMode::steady) steady_at_ = step;
  if (rc.average_steps == 0) {
    end_now = rc.mode == RunMode::steady;
    return;
  }
  begin_averaging();
}

template <int Dim>
void ChuteRun<Dim>::begin_averaging() {
  const auto& p = sim_->particles();
  double z_min = 0.0, z_top = 0.0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    z_min = i == 0 ? p.pos_z[i] - p.radius[i] : std::min(z_min, p.pos_z[i] - p.radius[i]);
    if (!p.frozen[i]) z_top = std::max(z_top, p.pos_z[i] + p.radius[i]);
  }
  SliceLayout layout;
  layout.width = config_.measure.slice_width;
  layout.z_min = std::floor(z_min);
  layout.count = static_cast<std::size_t>(std::ceil((z_top + 3.0 - layout.z_min) / layout.width));
  layout.area = base_area();
  const std::uint64_t samples = config_.run.average_steps / config_.measure.sample_every;
  averager_ = SliceAverager(layout, config_.measure.blocks, samples / config_.measure.blocks);
  averaging_from_ = sim_->steps_done();
  phase_ = RunPhase::averaging;
}

template <int Dim>
void ChuteRun<Dim>::write_checkpoint_now() {
  write_checkpoint(directory() / "checkpoint.bin", capture_checkpoint(*sim_, to_toml(config_), driver_state(), ""));
}

template <int Dim>
void ChuteRun<Dim>::write_snapshot() {
  const fs::path dir = directory() / "snapshots";
  fs::create_directories(dir);
  char name[32];
  std::snprintf(name, sizeof name, "step_%012llu", static_cast<unsigned long long>(sim_->steps_done()));
  if (config_.output.snapshot_vtu) {
    write_vtu(dir / (std::string(name) + ".vtu"), sim_->particles(), sim_->time());
    write_pvd_series(dir, config_.run.dt);
  }
  if (config_.output.snapshot_dump)
    write_lammps_dump((dir / (std::string(name) + ".dump")).string(), as_three_dimensional(sim_->particles()), sim_->box(),
                      sim_->steps_done());
}

template <int Dim>
RunSummary ChuteRun<Dim>::summarize(bool interrupted) const {
  RunSummary s;
  s.flow = detector_.state();
  s.interrupted = interrupted;
  s.steps = sim_->steps_done();
  s.steady_reached = steady_at_ > 0;
  s.steady_at_step = steady_at_;
  s.steps_per_second = steps_per_second_;
  const auto& p = sim_->particles();
  s.base_top = std::max(s.base_top, frozen_base_top(p));  // the summary's base top is never below 0
  if (averager_.complete()) {
    const Profiles profiles = averager_.result();
    const ProfileColumn& phi = profiles.column("phi");
    double peak = 0.0;
    for (double v : phi.mean)
      if (std::isfinite(v)) peak = std::max(peak, v);
    for (std::size_t k = 0; k < phi.mean.size(); ++k)
      if (std::isfinite(phi.mean[k]) && phi.mean[k] >= 0.5 * peak) s.surface_height = profiles.z[k];
    // Bulk: clear of the base's layering and of the loose surface layer (5-8 d thick, the paper).
    double lo = s.base_top + k_bulk_above_base, hi = s.surface_height - k_bulk_below_top;
    if (hi <= lo) {  // a layer under 10 d: 1 d clear of each end, and under 2 d the whole layer
      lo = s.base_top + 1.0;
      hi = s.surface_height - 1.0;
      if (hi <= lo) lo = s.base_top, hi = s.surface_height;
    }
    s.bulk_phi = profiles.bulk("phi", lo, hi);
    s.bulk_low = lo;
    s.bulk_high = hi;
    s.averaged_from_step = averaging_from_;
    s.shear_ratio = profiles.bulk_ratio("sigma_xz", "sigma_zz", lo, hi);
    s.xx_ratio = profiles.bulk_ratio("sigma_xx", "sigma_zz", lo, hi);
    if constexpr (Dim == 3) s.yy_ratio = profiles.bulk_ratio("sigma_yy", "sigma_zz", lo, hi);  // 2D: unmeasured
    s.surface_vx = profiles.bulk("v_x", s.surface_height - 1.0, s.surface_height);
    const MeanAndError flux = block_mean(averaged_flux_, config_.measure.blocks);
    s.flux = flux.mean;
    s.flux_error = flux.error;
  }
  s.verdict = flow_verdict(
      {s.flow, config_.run.mode == RunMode::fixed, steady_at_, s.steps, averager_.complete(), detector_.describe()});
  return s;
}

template <int Dim>
void ChuteRun<Dim>::write_metadata(const RunSummary& s, const std::string& status) const {
  write_run_metadata(directory() / "metadata.json",
                     {status, Dim, config_.run.tilt_degrees, sim_->particles().size(), max_threads(),
                      sim_->neighbors().builds(), scene_description_, to_toml(config_)},
                     s);
}

template <int Dim>
std::string ChuteRun<Dim>::driver_state() const {
  return encode_driver_state({phase_, steady_at_, averaging_from_, averaged_flux_, detector_, averager_});
}

template <int Dim>
void ChuteRun<Dim>::restore_driver_state(const std::string& text) {
  DriverState d = decode_driver_state(text);
  phase_ = d.phase;
  steady_at_ = d.steady_at;
  averaging_from_ = d.averaging_from;
  averaged_flux_ = std::move(d.averaged_flux);
  detector_ = std::move(d.detector);
  detector_.set_stopped_flux(stopped_flux());
  detector_.set_max_speed(config_.run.max_speed);
  if (phase_ != RunPhase::developing) averager_ = std::move(d.averager);
}

template class ChuteRun<2>;
template class ChuteRun<3>;

}  // namespace dem
