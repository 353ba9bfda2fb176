#include "tools/chute/chute_run.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <tuple>

#ifdef _OPENMP
#include <omp.h>
#endif

#include "kernel/energy.hpp"
#include "kernel/primitives/thread_range.hpp"
#include "tools/chute/atomic_file.hpp"
#include "tools/chute/checkpoint.hpp"
#include "tools/chute/chute_scenes.hpp"
#include "tools/chute/progress_line.hpp"
#include "tools/chute/run_outputs.hpp"
#include "tools/chute/vtu_writer.hpp"
#include "tools/lammps_data.hpp"

#ifndef DEM_GIT_COMMIT
#define DEM_GIT_COMMIT "unknown"
#endif
#ifndef DEM_VERSION
#define DEM_VERSION "unknown"
#endif

namespace dem {
namespace {

namespace fs = std::filesystem;

SimulationSettings settings_for(const ChuteConfig& c) {
  SimulationSettings s;
  s.contact = c.contact;
  s.body_force = BodyForce::chute(c.run.tilt_degrees);
  s.dt = c.run.dt;
  s.allow_unstable_dt = c.run.allow_unstable_dt;
  s.integrator = c.run.integrator == IntegratorKind::gear3 ? Integrator::gear3 : Integrator::velocity_verlet;
  s.neighbors.flow_frame = c.run.flow_frame;
  // The kernel's own guard checks every sample interval, inside the run, so that a bad state is
  // caught within sample_every steps of where it began.
  s.guard.check_finite = true;
  s.guard.overlap_limit = c.measure.overlap_guard;
  s.guard.check_every = c.measure.sample_every;
  return s;
}

void use_threads(const ChuteConfig& c) {
#ifdef _OPENMP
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

std::string machine_description() {
  std::ifstream cpu("/proc/cpuinfo");
  std::string line, model = "unknown CPU";
  while (std::getline(cpu, line))
    if (line.rfind("model name", 0) == 0) {
      model = line.substr(line.find(':') + 2);
      break;
    }
  return model;
}

// Keys a resume may change: how long it runs and where it writes; not the physics.
void check_resume_overrides(const std::vector<std::string>& overrides) {
  for (const std::string& o : overrides) {
    const std::string key = o.substr(0, o.find('='));
    const bool allowed = key == "run.steps" || key == "run.max_steps" || key == "run.threads" ||
                         key.rfind("output.", 0) == 0;
    if (!allowed)
      throw std::invalid_argument("resume: '" + key +
                                  "' cannot change in a resumed run (only run.steps, run.max_steps, run.threads, output.*)");
  }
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
  for (const char* held : {"checkpoint.bin", "metadata.json", "timeseries.csv"})
    if (fs::exists(dir / held))
      throw std::invalid_argument("output directory " + dir.string() + " already holds a run (" + held +
                                  "); resume it with `chute resume " + (dir / "checkpoint.bin").string() +
                                  "` or choose another output.directory");
  use_threads(config);
  if (config.scene.start == StartKind::checkpoint) {
    // Another run's state as the start of a new one (a tilt sweep up and down, for hysteresis):
    // particles, velocities, spins and contact history carry over; the step count, the detector
    // and the averages start afresh, and the forces are recomputed for the new body force.
    CheckpointContents<Dim> saved = read_checkpoint<Dim>(config.scene.checkpoint);
    typename Simulation<Dim>::Resumed state;
    state.history = std::move(saved.resumed.history);
    fs::create_directories(dir);
    auto sim = std::make_unique<Simulation<Dim>>(std::move(saved.particles), saved.box, settings_for(config), state);
    sim->refresh_forces();
    std::unique_ptr<ChuteRun> run(new ChuteRun(config, std::move(sim)));
    run->scene_description_ = "the state of " + config.scene.checkpoint + " (its step " +
                              std::to_string(saved.resumed.step) + ")";
    return run;
  }
  ChuteScene<Dim> scene = make_chute_scene<Dim>(config.scene);
  fs::create_directories(dir);
  auto sim = std::make_unique<Simulation<Dim>>(std::move(scene.particles), scene.box, settings_for(config));
  std::unique_ptr<ChuteRun> run(new ChuteRun(config, std::move(sim)));
  run->scene_description_ = describe(scene.report, Dim);
  for (const std::string& w : scene.report.warnings) std::fprintf(stderr, "chute: warning: %s\n", w.c_str());
  return run;
}

template <int Dim>
std::unique_ptr<ChuteRun<Dim>> ChuteRun<Dim>::resume(const fs::path& checkpoint, const std::vector<std::string>& overrides) {
  check_resume_overrides(overrides);
  CheckpointContents<Dim> saved = read_checkpoint<Dim>(checkpoint);
  ChuteConfig config = parse_chute_config(saved.config_toml, checkpoint.string() + " (its stored config)", overrides);
  use_threads(config);
  auto sim = std::make_unique<Simulation<Dim>>(std::move(saved.particles), saved.box, settings_for(config), saved.resumed);
  std::unique_ptr<ChuteRun> run(new ChuteRun(config, std::move(sim)));
  run->restore_driver_state(saved.driver_state);
  // A finished fixed-length run resumed with more steps runs on; its averaging window is then the
  // last average_steps of the new length, so the old averages are dropped.
  if (run->phase_ == RunPhase::done && config.run.mode == RunMode::fixed && run->sim_->steps_done() < config.run.steps) {
    run->phase_ = RunPhase::developing;
    run->averaged_flux_.clear();
    run->averager_ = SliceAverager();
  }
  run->resumed_from_ = run->sim_->steps_done();
  run->scene_description_ = "resumed from " + checkpoint.string() + " at step " + std::to_string(run->resumed_from_);
  return run;
}

template <int Dim>
RunSummary ChuteRun<Dim>::run(const std::atomic<bool>& stop, std::uint64_t stop_after_step) {
  const RunConfig& rc = config_.run;
  const std::uint64_t every = config_.measure.sample_every;
  TimeSeriesFile series(directory() / "timeseries.csv", resumed_from_);
  if (resumed_from_ == 0) write_file_atomically(directory() / "config.toml", to_toml(config_));
  const std::uint64_t last_step = rc.mode == RunMode::fixed ? rc.steps : rc.max_steps;
  ProgressLine progress(config_.output.progress_every, sim_->steps_done());
  write_metadata(summarize(false), "running");
  while (phase_ != RunPhase::done) {
    if (stop.load()) {
      progress.finish();
      write_checkpoint_now();
      RunSummary s = summarize(true);
      write_metadata(s, "interrupted");
      return s;
    }
    if (sim_->steps_done() >= last_step) {
      phase_ = RunPhase::done;
      break;
    }
    try {
      sim_->run(std::min(every, last_step - sim_->steps_done()));
    } catch (const SimulationFault& fault) {
      progress.finish();
      write_metadata(summarize(false), "failed");
      const bool overlap = fault.report().kind == FaultReport::Kind::overlap;
      throw RunStateError(std::string(fault.what()) + (overlap ? " (measure.overlap_guard sets the limit)" : "") +
                          "; the last good checkpoint is kept");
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
    progress.update(step, last_step, sim_->time(), row.kinetic_translational / mobile_,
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
  max_overlap_ = 0.0;
  visit_contact_law(config_.contact, [&](const auto& law) {
    for_each_contact(p, sim_->box(), sim_->contacts(), law,
                     [&](std::size_t, std::size_t, const ContactKinematics& k, const ContactResult&) {
                       max_overlap_ = std::max(max_overlap_, k.radius_i + k.radius_j - std::sqrt(k.dist_sq));
                     });
    if (phase_ == RunPhase::averaging) averager_.sample(p, sim_->box(), sim_->contacts(), law);
  });
  const KineticEnergy ke = kinetic_energy(p);
  double momentum_x = 0.0;
  for (std::size_t i = 0; i < p.size(); ++i) momentum_x += p.frozen[i] ? 0.0 : p.mass[i] * p.vel_x[i];
  // Mass flux per unit width: the integral of rho v_x over z, i.e. total x momentum per base area.
  const double flux = momentum_x / base_area();
  last_row_ = {step, sim_->time(), ke.translational, ke.rotational, flux, sim_->contacts().touching_count(), max_overlap_, 0.0};
  detector_.add(ke.translational / mobile_, flux);
  if (phase_ == RunPhase::averaging) {
    averaged_flux_.push_back(flux);
    if (averager_.complete()) end_now = true;
    return;
  }
  const RunConfig& rc = config_.run;
  const FlowState state = detector_.state();
  // A steady-mode run ends on a verdict; a fixed-length run takes its steps whatever the flow does
  // (a static pile is watched on purpose, for creep).
  if (rc.mode == RunMode::steady && (state == FlowState::stopped || state == FlowState::accelerating)) {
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
  if (config_.output.snapshot_vtu) write_vtu(dir / (std::string(name) + ".vtu"), sim_->particles(), sim_->time());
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
  for (std::size_t i = 0; i < p.size(); ++i)
    if (p.frozen[i]) s.base_top = std::max(s.base_top, p.pos_z[i] + p.radius[i]);
  if (averager_.complete()) {
    const Profiles profiles = averager_.result();
    const ProfileColumn& phi = profiles.column("phi");
    const double peak = *std::max_element(phi.mean.begin(), phi.mean.end(),
                                          [](double a, double b) { return !(a >= b) && std::isfinite(b); });
    for (std::size_t k = 0; k < phi.mean.size(); ++k)
      if (std::isfinite(phi.mean[k]) && phi.mean[k] >= 0.5 * peak) s.surface_height = profiles.z[k];
    // Bulk: clear of the base's layering and of the loose surface layer (5-8 d thick, the paper).
    double lo = s.base_top + 4.0, hi = s.surface_height - 6.0;
    if (hi <= lo) {
      lo = s.base_top + 1.0;
      hi = s.surface_height - 1.0;
    }
    s.bulk_phi = profiles.bulk("phi", lo, hi);
    s.bulk_low = lo;
    s.bulk_high = hi;
    s.averaged_from_step = averaging_from_;
    s.shear_ratio = profiles.bulk_ratio("sigma_xz", "sigma_zz", lo, hi);
    s.xx_ratio = profiles.bulk_ratio("sigma_xx", "sigma_zz", lo, hi);
    s.yy_ratio = profiles.bulk_ratio("sigma_yy", "sigma_zz", lo, hi);
    s.surface_vx = profiles.bulk("v_x", s.surface_height - 1.0, s.surface_height);
    const std::size_t blocks = config_.measure.blocks, per = averaged_flux_.size() / blocks;
    std::vector<double> means(blocks, 0.0);
    for (std::size_t b = 0; b < blocks; ++b) {
      for (std::size_t k = b * per; k < (b + 1) * per; ++k) means[b] += averaged_flux_[k];
      means[b] /= static_cast<double>(std::max<std::size_t>(per, 1));
    }
    for (double m : means) s.flux += m / static_cast<double>(blocks);
    double squares = 0.0;
    for (double m : means) squares += (m - s.flux) * (m - s.flux);
    s.flux_error = std::sqrt(squares / static_cast<double>(blocks * (blocks - 1)));
  }
  switch (s.flow) {
    case FlowState::stopped: s.verdict = "the flow stopped: the tilt is below the angle of repose"; break;
    case FlowState::accelerating:
      s.verdict = "the flow keeps accelerating: the tilt is above the range of steady flow"; break;
    case FlowState::steady:
      s.verdict = "steady flow, reached at step " + std::to_string(steady_at_ > 0 ? steady_at_ : s.steps); break;
    case FlowState::developing:
      if (config_.run.mode == RunMode::fixed)
        s.verdict = "not judged steady by the detector (fixed-length run)";
      else if (steady_at_ > 0 && !averager_.complete())
        s.verdict = "judged steady at step " + std::to_string(steady_at_) +
                    "; run.max_steps came before the averaging window was complete";
      else if (steady_at_ > 0)  // steady, averaged, and then the detector saw the flow drift again
        s.verdict = "judged steady at step " + std::to_string(steady_at_) +
                    ", drifting again by the end of the averaging window (the averages include the drift)";
      else
        s.verdict = "no steady state within run.max_steps";
      break;
  }
  return s;
}

template <int Dim>
void ChuteRun<Dim>::write_metadata(const RunSummary& s, const std::string& status) const {
  JsonObject summary;
  summary.add("flow_state", flow_state_name(s.flow))
      .add("verdict", s.verdict)
      .add("steps", s.steps)
      .add("steady_at_step", s.steady_at_step)
      .add("base_top", s.base_top)
      .add("surface_height", s.surface_height)
      .add("bulk_packing_fraction", s.bulk_phi.mean)
      .add("bulk_packing_fraction_error", s.bulk_phi.error)
      .add("surface_velocity", s.surface_vx.mean)
      .add("surface_velocity_error", s.surface_vx.error)
      .add("bulk_from_z", s.bulk_low)
      .add("bulk_to_z", s.bulk_high)
      .add("bulk_sigma_xz_over_sigma_zz", s.shear_ratio.mean)
      .add("bulk_sigma_xz_over_sigma_zz_error", s.shear_ratio.error)
      .add("bulk_normal_stress_anomaly", s.xx_ratio.slices > 0 ? s.xx_ratio.mean - 1.0 : std::nan(""))
      .add("bulk_normal_stress_anomaly_error", s.xx_ratio.error)
      .add("bulk_sigma_yy_over_sigma_zz", s.yy_ratio.mean)
      .add("bulk_sigma_yy_over_sigma_zz_error", s.yy_ratio.error)
      .add("averaged_from_step", s.averaged_from_step)
      .add("mass_flux", s.flux)
      .add("mass_flux_error", s.flux_error)
      .add("steps_per_second", s.steps_per_second);
  JsonObject meta;
  meta.add("program", "chute (dem_chute)")
      .add("version", DEM_VERSION)
      .add("commit", DEM_GIT_COMMIT)
      .add("status", status)
      .add("dimension", Dim)
      .add("tilt_degrees", config_.run.tilt_degrees)
      .add("particles", static_cast<std::uint64_t>(sim_->particles().size()))
      .add("threads", max_threads())
      .add("neighbor_builds", static_cast<std::uint64_t>(sim_->neighbors().builds()))
      .add("machine", machine_description())
      .add("scene", scene_description_)
      .add_object("summary", summary)
      .add("config", to_toml(config_));
  write_file_atomically(directory() / "metadata.json", meta.text() + "\n");
}

template <int Dim>
std::string ChuteRun<Dim>::driver_state() const {
  std::ostringstream o;
  o << std::hexfloat << "phase " << static_cast<int>(phase_) << " steady_at " << steady_at_ << " averaging_from "
    << averaging_from_ << " flux " << averaged_flux_.size();
  for (double f : averaged_flux_) o << ' ' << f;
  o << '\n' << detector_.serialize() << (phase_ == RunPhase::developing ? std::string("none\n") : averager_.serialize());
  return o.str();
}

template <int Dim>
void ChuteRun<Dim>::restore_driver_state(const std::string& text) {
  std::istringstream in(text);
  std::string tag, line;
  int phase = 0;
  std::size_t fluxes = 0;
  in >> tag >> phase >> tag >> steady_at_ >> tag >> averaging_from_ >> tag >> fluxes;
  if (!in || phase < 0 || phase > 2) throw std::runtime_error("checkpoint: the driver state is unreadable");
  phase_ = static_cast<RunPhase>(phase);
  averaged_flux_.resize(fluxes);
  for (double& f : averaged_flux_) {
    std::string word;
    in >> word;
    f = std::strtod(word.c_str(), nullptr);
  }
  std::getline(in, line);
  std::getline(in, line);
  detector_ = SteadyStateDetector::deserialize(line);
  detector_.set_stopped_flux(stopped_flux());
  std::string rest((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (phase_ != RunPhase::developing) averager_ = SliceAverager::deserialize(rest);
}

template class ChuteRun<2>;
template class ChuteRun<3>;

}  // namespace dem
