#include "tools/chute/run_outputs.hpp"

#include <cmath>
#include <cstdio>
#include <optional>
#include <sstream>
#include <stdexcept>

#include "io/atomic_file.hpp"

#include "dem_git_info.hpp"  // DEM_GIT_COMMIT, DEM_GIT_DIRTY: written by the build (tools/CMakeLists.txt)
#ifndef DEM_VERSION
#define DEM_VERSION "unknown"
#endif

namespace dem {
namespace {

std::string number_text(double v) {
  if (!std::isfinite(v)) return "nan";
  char text[32];
  std::snprintf(text, sizeof text, "%.10g", v);
  return text;
}

constexpr const char* k_series_header =
    "step,time,kinetic_translational,kinetic_rotational,kinetic_per_particle,mass_flux,contacts,max_overlap,"
    "steps_per_second";
constexpr std::size_t k_series_columns = 9;
constexpr const char* k_series_preamble =
    "# chute time series, one row per sample; units: step, time in t_0 = sqrt(d/g), energies in m g d "
    "(totals over mobile particles; kinetic_per_particle is the translational one per mobile particle), "
    "mass_flux per unit width (m/(d t_0); m/t_0 in 2D), max_overlap in d, steps_per_second of the wall clock\n";

// The CPU's model name from /proc/cpuinfo (metadata.json's "machine"), "unknown CPU" without one.
std::string cpu_model_name() {
  std::ifstream cpu("/proc/cpuinfo");
  std::string line;
  while (std::getline(cpu, line))
    if (line.rfind("model name", 0) == 0) {
      const auto from = line.find_first_not_of(" \t", line.find(':') + 1);
      if (line.find(':') != std::string::npos && from != std::string::npos) return line.substr(from);
    }
  return "unknown CPU";
}

}  // namespace

std::string flow_verdict(const FlowHistory& h) {
  switch (h.flow) {
    case FlowState::stopped: return "the flow stopped: the tilt is below the angle of repose";
    case FlowState::accelerating: return "the flow keeps accelerating: the tilt is above the range of steady flow";
    case FlowState::lifted_off:
      return "the flow lifted off the base and accelerates (the paper's theta_max criterion): the tilt is above the "
             "range of steady flow; " + h.last_window;
    case FlowState::steady: return "steady flow, reached at step " + std::to_string(h.steady_at > 0 ? h.steady_at : h.steps);
    case FlowState::developing: break;
  }
  if (h.fixed_length) return "not judged steady by the detector (fixed-length run)";
  if (h.steady_at > 0 && !h.averaged)
    return "judged steady at step " + std::to_string(h.steady_at) + "; averaging (its window not yet complete)";
  if (h.steady_at > 0)  // steady, averaged, and then the detector saw the flow drift again
    return "judged steady at step " + std::to_string(h.steady_at) +
           ", drifting again by the end of the averaging window (the averages include the drift)";
  return "no steady state within run.max_steps";
}

void write_profiles_csv(const std::filesystem::path& file, const Profiles& profiles,
                        const std::vector<std::string>& comments) {
  std::ostringstream o;
  for (const std::string& c : comments) o << "# " << c << '\n';
  o << "# columns (units): z (d)";
  for (const ProfileColumn& c : profiles.columns) o << ", " << c.name << " (" << c.unit << ")";
  o << "\n# each <name>_err is the standard error of the mean over " << profiles.blocks << " blocks ("
    << profiles.samples << " samples)\nz";
  for (const ProfileColumn& c : profiles.columns) o << ',' << c.name << ',' << c.name << "_err";
  o << '\n';
  for (std::size_t s = 0; s < profiles.z.size(); ++s) {
    o << number_text(profiles.z[s]);
    for (const ProfileColumn& c : profiles.columns) o << ',' << number_text(c.mean[s]) << ',' << number_text(c.error[s]);
    o << '\n';
  }
  write_file_atomically(file, o.str());
}

namespace {

std::vector<std::string> split_fields(const std::string& line) {
  std::vector<std::string> fields;
  std::string field;
  std::istringstream in(line);
  while (std::getline(in, field, ',')) fields.push_back(field);
  if (!line.empty() && line.back() == ',') fields.emplace_back();
  return fields;
}

// A field that is a whole number (an unsigned step or count), or a whole decimal number.
bool is_count(const std::string& f) {
  return !f.empty() && f.find_first_not_of("0123456789") == std::string::npos && f.size() < 20;
}
bool is_number(const std::string& f) {
  if (f == "nan") return true;
  char* end = nullptr;
  std::strtod(f.c_str(), &end);
  return !f.empty() && end == f.c_str() + f.size();
}

// The row in today's columns, or nothing when `fields` is not a whole row of either layout. The
// older layout lacks kinetic_per_particle (column 5), derived from the total and the mobile count.
std::optional<std::string> whole_row(const std::vector<std::string>& fields, double mobile_particles) {
  const bool old_layout = fields.size() == k_series_columns - 1;
  if (fields.size() != k_series_columns && !old_layout) return std::nullopt;
  for (std::size_t k = 0; k < fields.size(); ++k) {
    const bool count = k == 0 || k == (old_layout ? 5u : 6u);
    if (count ? !is_count(fields[k]) : !is_number(fields[k])) return std::nullopt;
  }
  std::string row;
  for (std::size_t k = 0; k < fields.size(); ++k) {
    if (old_layout && k == 4) row += number_text(std::strtod(fields[2].c_str(), nullptr) / mobile_particles) + ',';
    row += fields[k] + (k + 1 < fields.size() ? "," : "");
  }
  return row;
}

}  // namespace

TimeSeriesFile::TimeSeriesFile(const std::filesystem::path& file, std::uint64_t keep_until_step,
                               const std::filesystem::path& source, double mobile_particles)
    : file_(file) {
  if (keep_until_step > 0) {
    // Keep the header and the rows up to the checkpoint; the resumed run writes the rest again.
    const std::filesystem::path from = source.empty() ? file : source;
    std::ifstream in(from);
    std::ostringstream kept;
    kept << k_series_preamble << k_series_header << '\n';
    if (!in) {
      const std::string what = std::filesystem::exists(from) ? " cannot be read; " : " does not exist; ";
      warnings_.push_back("time series " + from.string() + what + (from == file ? "it" : file.string()) +
                          " starts again at step " + std::to_string(keep_until_step));
    }
    std::string line;
    std::size_t dropped = 0, line_number = 0;
    std::uint64_t last_kept = 0;
    while (std::getline(in, line)) {
      ++line_number;
      if (line.empty() || line[0] == '#' || line.rfind("step,", 0) == 0) continue;
      const std::optional<std::string> row = whole_row(split_fields(line), mobile_particles);
      if (!row) {
        ++dropped;
        continue;
      }
      const std::uint64_t step = std::stoull(row->substr(0, row->find(',')));
      if (step > keep_until_step) break;
      kept << *row << '\n';
      last_kept = step;
    }
    if (dropped > 0)
      warnings_.push_back("time series " + from.string() + ": dropped " + std::to_string(dropped) +
                          " rows that are not whole rows (a cut write or damage)");
    // A checkpoint is taken at a sample, whose row the series holds: one that ends earlier was cut.
    if (in.eof() && last_kept < keep_until_step)
      warnings_.push_back("time series " + from.string() + " ends at step " + std::to_string(last_kept) +
                          ", before the checkpoint's step " + std::to_string(keep_until_step) +
                          ": the rows between are missing (the file was cut short or replaced)");
    write_file_atomically(file, kept.str());
    out_.open(file, std::ios::app);
  } else {
    out_.open(file, std::ios::trunc);
    out_ << k_series_preamble << k_series_header << '\n';
  }
  if (!out_) throw std::runtime_error("time series " + file.string() + ": cannot open it for writing");
}

void TimeSeriesFile::append(const TimeSeriesRow& r) {
  out_ << r.step << ',' << number_text(r.time) << ',' << number_text(r.kinetic_translational) << ','
       << number_text(r.kinetic_rotational) << ',' << number_text(r.kinetic_per_particle) << ','
       << number_text(r.mass_flux) << ',' << r.contacts << ',' << number_text(r.max_overlap) << ','
       << number_text(r.steps_per_second) << '\n';
  out_.flush();
  if (!out_) throw std::runtime_error("time series " + file_.string() + ": write failed");
}

namespace {
// The mass flux through a plane normal to x: per unit width of the cell in 3D; the 2D cell has
// no width.
const char* flux_unit(int dimension) { return dimension == 3 ? "m / (d t_0) (per unit width)" : "m / t_0"; }
}  // namespace

nlohmann::ordered_json run_output_units(int dimension) {
  const std::string per_width = flux_unit(dimension);
  nlohmann::ordered_json series;
  series["step"] = "steps";
  series["time"] = "t_0 = sqrt(d / g)";
  series["kinetic_translational"] = "m g d (sum over mobile particles)";
  series["kinetic_rotational"] = "m g d (sum over mobile particles)";
  series["kinetic_per_particle"] = "m g d (translational, per mobile particle)";
  series["mass_flux"] = per_width;
  series["contacts"] = "touching pairs";
  series["max_overlap"] = "d";
  series["steps_per_second"] = "steps / s (wall clock)";
  nlohmann::ordered_json summary;
  summary["base_top"] = summary["surface_height"] = summary["bulk_from_z"] = summary["bulk_to_z"] = "d";
  summary["bulk_packing_fraction"] = "1";
  summary["surface_velocity"] = "sqrt(g d)";
  summary["bulk_sigma_xz_over_sigma_zz"] = summary["bulk_normal_stress_anomaly"] =
      summary["bulk_sigma_yy_over_sigma_zz"] = "1";
  summary["mass_flux"] = per_width;
  summary["steps_per_second"] = "steps / s (wall clock)";
  nlohmann::ordered_json units;
  units["timeseries.csv"] = series;
  units["summary"] = summary;
  units["tilt_degrees"] = "degrees";
  return units;
}

std::string summary_line(const RunSummary& s, int dimension, int threads) {
  char text[512];
  if (s.bulk_phi.slices > 0)
    std::snprintf(text, sizeof text,
                  "summary: bulk packing fraction %.4f +- %.4f, surface at z = %.1f d with v_x = %.3f +- %.3f sqrt(g d), "
                  "mass flux %.3f +- %.3f %s, %.0f steps/s (%d thread%s)",
                  s.bulk_phi.mean, s.bulk_phi.error, s.surface_height, s.surface_vx.mean, s.surface_vx.error, s.flux,
                  s.flux_error, flux_unit(dimension), s.steps_per_second, threads, threads == 1 ? "" : "s");
  else
    std::snprintf(text, sizeof text,
                  "summary: %llu steps, %.0f steps/s; no averaged profiles (the run reached no averaging window)",
                  static_cast<unsigned long long>(s.steps), s.steps_per_second);
  return text;
}

void write_run_metadata(const std::filesystem::path& file, const RunMetadata& m, const RunSummary& s) {
  // Unmeasured values are NaN in the summary and null here (nlohmann writes a NaN as null).
  auto step_or_null = [](std::uint64_t step) { return step > 0 ? nlohmann::json(step) : nlohmann::json(nullptr); };
  nlohmann::ordered_json summary;
  summary["flow_state"] = flow_state_name(s.flow);
  summary["verdict"] = s.verdict;
  summary["steps"] = s.steps;
  summary["steady_at_step"] = step_or_null(s.steady_at_step);
  summary["base_top"] = s.base_top;
  summary["surface_height"] = s.surface_height;
  summary["bulk_packing_fraction"] = s.bulk_phi.mean;
  summary["bulk_packing_fraction_error"] = s.bulk_phi.error;
  summary["surface_velocity"] = s.surface_vx.mean;
  summary["surface_velocity_error"] = s.surface_vx.error;
  summary["bulk_from_z"] = s.bulk_low;
  summary["bulk_to_z"] = s.bulk_high;
  summary["bulk_sigma_xz_over_sigma_zz"] = s.shear_ratio.mean;
  summary["bulk_sigma_xz_over_sigma_zz_error"] = s.shear_ratio.error;
  summary["bulk_normal_stress_anomaly"] = s.xx_ratio.slices > 0 ? s.xx_ratio.mean - 1.0 : k_unmeasured;
  summary["bulk_normal_stress_anomaly_error"] = s.xx_ratio.error;
  summary["bulk_sigma_yy_over_sigma_zz"] = s.yy_ratio.mean;
  summary["bulk_sigma_yy_over_sigma_zz_error"] = s.yy_ratio.error;
  summary["averaged_from_step"] = step_or_null(s.averaged_from_step);
  summary["mass_flux"] = s.flux;
  summary["mass_flux_error"] = s.flux_error;
  summary["steps_per_second"] = s.steps_per_second;
  nlohmann::ordered_json meta;
  meta["program"] = "chute (dem_chute)";
  meta["version"] = DEM_VERSION;
  meta["commit"] = DEM_GIT_COMMIT;
  meta["commit_modified"] = DEM_GIT_DIRTY != 0;  // built from a tree whose tracked files differed from the commit
  meta["status"] = m.status;
  meta["dimension"] = m.dimension;
  meta["tilt_degrees"] = m.tilt_degrees;
  meta["particles"] = m.particles;
  meta["threads"] = m.threads;
  meta["neighbor_builds"] = m.neighbor_builds;
  meta["machine"] = cpu_model_name();
  meta["scene"] = m.scene;
  meta["summary"] = summary;
  meta["units"] = run_output_units(m.dimension);
  meta["config"] = m.config_toml;
  write_file_atomically(file, meta.dump(2) + "\n");
}

std::string recorded_status(const std::filesystem::path& file) {
  std::ifstream in(file);
  const nlohmann::json meta = nlohmann::json::parse(in, nullptr, false);
  if (meta.is_discarded() || !meta.is_object() || !meta.contains("status") || !meta["status"].is_string())
    return "unknown";
  return meta["status"].get<std::string>();
}

}  // namespace dem
