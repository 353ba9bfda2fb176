#include "tools/chute/lammps_export.hpp"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>
#include <numbers>
#include <numeric>
#include <stdexcept>
#include <system_error>
#include <utility>

#include "io/atomic_file.hpp"
#include "kernel/primitives/body_force.hpp"

namespace dem {
namespace {

std::string with_digits(double v, int digits) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.*g", digits, v);
  return buf;
}

// v with `digits` significant digits, in fixed notation when the number is of a size to read well
// that way ("400000", "0.0001", "24"), else as %g gives it.
std::string readable(double v, int digits) {
  const double size = std::fabs(v);
  if (size >= 1e-4 && size < 1e16) {
    const int exponent = static_cast<int>(std::floor(std::log10(size)));
    char buf[64];
    std::snprintf(buf, sizeof buf, "%.*f", std::max(0, digits - 1 - exponent), v);
    if (std::strtod(buf, nullptr) == std::strtod(with_digits(v, digits).c_str(), nullptr)) return buf;
  }
  return with_digits(v, digits);
}

// The fewest significant digits that read back to exactly v (17 always do).
std::string exact(double v) {
  int digits = 1;
  while (digits < 17 && std::strtod(with_digits(v, digits).c_str(), nullptr) != v) ++digits;
  return readable(v, digits);
}

// `text` as '#' comment lines of at most 100 characters (longer words stay whole), continuation
// lines indented.
std::string comment(const std::string& text, const std::string& first_prefix = "# ",
                    const std::string& next_prefix = "#   ") {
  std::string out, line = first_prefix;
  bool line_empty = true;
  std::size_t at = 0;
  while (at < text.size()) {
    const std::size_t end = std::min(text.find(' ', at), text.size());
    const std::string word = text.substr(at, end - at);
    at = end + 1;
    if (word.empty()) continue;
    if (!line_empty && line.size() + 1 + word.size() > 100) {
      out += line + "\n";
      line = next_prefix;
      line_empty = true;
    }
    if (!line_empty) line += ' ';
    line += word;
    line_empty = false;
  }
  return out + line + "\n";
}

// A short number for comments (the commands themselves use exact()).
std::string brief(double v) { return with_digits(v, 6); }

// Means and spreads of the particles the mapping is taken for.
struct SceneSizes {
  double diameter = 0.0, mass = 0.0;           // means over the mobile particles (all if none)
  bool uniform_mobile = true;                  // every mobile diameter and mass equal to the means
  double frozen_diameter_min = 0.0, frozen_diameter_max = 0.0;
  std::size_t frozen = 0;
};

template <int Dim>
SceneSizes scene_sizes(const ParticleColumns<Dim>& p) {
  SceneSizes s;
  const std::size_t n = p.size();
  std::size_t mobile = 0;
  for (std::size_t i = 0; i < n; ++i) mobile += !p.frozen[i];
  const bool use_all = mobile == 0;
  const std::size_t counted = use_all ? n : mobile;
  for (std::size_t i = 0; i < n; ++i) {
    if (p.frozen[i]) {
      const double d = 2.0 * p.radius[i];
      s.frozen_diameter_min = s.frozen == 0 ? d : std::min(s.frozen_diameter_min, d);
      s.frozen_diameter_max = s.frozen == 0 ? d : std::max(s.frozen_diameter_max, d);
      ++s.frozen;
    }
    if (use_all || !p.frozen[i]) {
      s.diameter += 2.0 * p.radius[i];
      s.mass += p.mass[i];
    }
  }
  s.diameter /= static_cast<double>(counted);
  s.mass /= static_cast<double>(counted);
  constexpr double k_same = 1e-12;  // relative: equal but for the rounding of a mean
  for (std::size_t i = 0; i < n; ++i) {
    if (!use_all && p.frozen[i]) continue;
    if (std::fabs(2.0 * p.radius[i] - s.diameter) > k_same * s.diameter || std::fabs(p.mass[i] - s.mass) > k_same * s.mass)
      s.uniform_mobile = false;
  }
  return s;
}

// Our vector (a, b, c) in LAMMPS's frame: the identity in 3D; in 2D our x-z plane becomes LAMMPS's
// x-y plane by the proper rotation x -> x, z -> y, y -> -z.
template <int Dim>
Vec3 to_lammps(double a, double b, double c) {
  if constexpr (Dim == 3) return {a, b, c};
  return {a, c, 0.0 - b};  // not -b: a zero y must stay +0, not print as "-0"
}

}  // namespace

std::string LammpsContactMapping::pair_style() const {
  return std::string(shape == ForceShape::hertz ? "gran/hertz/history " : "gran/hooke/history ") + exact(k_n) + ' ' +
         exact(k_t) + ' ' + exact(gamma_n) + ' ' + exact(gamma_t) + ' ' + exact(xmu) + ' ' + std::to_string(dampflag);
}

template <int Dim>
LammpsContactMapping map_contact_model_to_lammps(const ContactModel& model, const ParticleColumns<Dim>& p) {
  model.validate();
  if (p.size() == 0) throw std::invalid_argument("LAMMPS export: the scene has no particles");
  // LAMMPS's pair_style gran/* accepts 0 <= xmu <= 1e4.
  if (model.mu > 1e4) throw std::invalid_argument("LAMMPS export: mu = " + exact(model.mu) + " exceeds LAMMPS's limit 1e4");
  LammpsContactMapping m;
  m.shape = model.shape;
  m.xmu = model.mu;
  const bool friction = model.mu > 0.0;
  if (model.parametrization == Parametrization::lammps) {
    m.k_n = model.k_n;
    m.k_t = model.k_t;
    m.gamma_n = model.damping_n;
    m.dampflag = friction && model.damping_t > 0.0 ? 1 : 0;
    m.gamma_t = m.dampflag ? model.damping_t : 0.0;
    m.freeze_base = true;  // LammpsLaw's m_eff with a frozen partner (inv_mass 0) is the mobile mass
    return m;
  }

  const SceneSizes s = scene_sizes(p);
  const double d = s.diameter;
  // Paper f(delta/d) = sqrt(delta/d); LAMMPS's sqrt(delta R_i R_j/(R_i + R_j)) = sqrt(delta d/4) for
  // two spheres of diameter d: the ratio 2/d goes into both stiffnesses.
  const double spring_scale = model.shape == ForceShape::hertz ? 2.0 / d : 1.0;
  const double m_eff = 0.5 * s.mass;
  m.k_n = spring_scale * model.k_n;
  m.k_t = spring_scale * model.k_t;
  // Paper damping k_n f tau_n v_n = LAMMPS's f_L m_eff gamma_n v_n (f_L the LAMMPS Hertz factor).
  m.gamma_n = m.k_n * model.damping_n / m_eff;
  m.dampflag = friction && model.damping_t > 0.0 ? 1 : 0;
  m.gamma_t = m.dampflag ? m.k_t * model.damping_t / m_eff : 0.0;
  m.freeze_base = false;
  m.frozen_mass = s.frozen > 0 ? s.mass : 0.0;

  if (!s.uniform_mobile)
    m.inexact.push_back("the mobile particles differ in size or mass, and LAMMPS has one set of coefficients: the "
                        "mapping holds for the mean diameter " + brief(d) + " and mass " + brief(s.mass) +
                        " (other pairs get m_eff = m_i m_j/(m_i+m_j) in the damping and, for Hertz, the factor "
                        "2 sqrt(R_i R_j)/d on the force)");
  if (model.shape == ForceShape::hertz && s.frozen > 0 &&
      (std::fabs(s.frozen_diameter_min - d) > 1e-12 * d || std::fabs(s.frozen_diameter_max - d) > 1e-12 * d))
    m.inexact.push_back("Hertz contacts with base particles of diameter d_b != d get sqrt(d_b/d) times the paper's "
                        "force in LAMMPS (base diameters " + brief(s.frozen_diameter_min) + " to " +
                        brief(s.frozen_diameter_max) + ", d = " + brief(d) + ")");
  if (friction)
    m.inexact.push_back("spin lever: the paper's surface velocity (w_i + w_j) x r12/2 and torque -r12/2 x F_t use "
                        "|r12|/2 = (d - delta)/2, LAMMPS's use R = d/2, so the spin coupling differs by the "
                        "factor (d-delta)/d at every contact");
  if (m.dampflag)
    m.inexact.push_back("a contact capped by Coulomb with zero tangential displacement keeps the capped damping force "
                        "here and gets none in LAMMPS");
  return m;
}

template <int Dim>
ContactModel lammps_parametrised_model(const ContactModel& model, const ParticleColumns<Dim>& p) {
  if (model.parametrization == Parametrization::lammps) {
    model.validate();
    return model;
  }
  const LammpsContactMapping m = map_contact_model_to_lammps(model, p);
  ContactModel lammps;
  lammps.parametrization = Parametrization::lammps;
  lammps.shape = m.shape;
  lammps.k_n = m.k_n;
  lammps.k_t = m.k_t;
  lammps.damping_n = m.gamma_n;
  lammps.damping_t = m.gamma_t;
  lammps.mu = m.xmu;
  return lammps;
}

namespace {

void check_export_arguments(double tilt_degrees, double dt, const LammpsExportOptions& options) {
  if (!(dt > 0.0 && std::isfinite(dt))) throw std::invalid_argument("LAMMPS export: dt must be finite and > 0, got " + exact(dt));
  if (!(tilt_degrees >= 0.0 && tilt_degrees < 90.0))
    throw std::invalid_argument("LAMMPS export: the tilt must be in [0, 90) degrees, got " + exact(tilt_degrees));
  if (!(options.skin >= 0.0)) throw std::invalid_argument("LAMMPS export: skin must be >= 0, got " + exact(options.skin));
  if (options.thermo_every == 0) throw std::invalid_argument("LAMMPS export: thermo_every must be > 0");
}

template <int Dim>
std::vector<ParticleIndex> slots_by_id(const ParticleColumns<Dim>& p) {
  std::vector<ParticleIndex> order(p.size());
  std::iota(order.begin(), order.end(), ParticleIndex{0});
  std::sort(order.begin(), order.end(), [&](ParticleIndex a, ParticleIndex b) { return p.id[a] < p.id[b]; });
  return order;
}

// What to add to our ids to make LAMMPS's, which start at 1. order: the slots by id, not empty.
template <int Dim>
std::uint32_t lammps_id_offset(const ParticleColumns<Dim>& p, const std::vector<ParticleIndex>& order) {
  const std::uint32_t id_offset = p.id[order.front()].value == 0 ? 1 : 0;
  // LAMMPS's default tagint is a 32-bit signed integer.
  if (std::uint64_t{p.id[order.back()].value} + id_offset > std::numeric_limits<std::int32_t>::max())
    throw std::invalid_argument("LAMMPS export: particle id " + std::to_string(p.id[order.back()].value) +
                                " does not fit LAMMPS's 32-bit atom ids");
  return id_offset;
}

template <int Dim>
std::size_t count_frozen(const ParticleColumns<Dim>& p) {
  std::size_t frozen = 0;
  for (std::size_t i = 0; i < p.size(); ++i) frozen += p.frozen[i];
  return frozen;
}

// The data file's text, built line by line with snprintf; a line too long for the buffer is an error.
struct DataText {
  std::string text;
  char buf[640];

  void emit(int len) {
    if (len < 0 || static_cast<std::size_t>(len) >= sizeof buf) throw std::runtime_error("LAMMPS export: formatting failed");
    text.append(buf, static_cast<std::size_t>(len));
  }
};

// The title, counts and box of data.scene.
template <int Dim>
void emit_data_header(DataText& out, const ParticleColumns<Dim>& p, const PeriodicBox& box, std::size_t frozen) {
  const std::size_t n = p.size();
  // The open axis (z; LAMMPS's y in 2D): the particles' extent with one largest diameter to spare.
  // The in.scene boundary shrink-wraps it (m), so these are only the starting bounds.
  double open_lo = std::numeric_limits<double>::infinity(), open_hi = -open_lo, largest = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    open_lo = std::min(open_lo, p.pos_z[i] - p.radius[i]);
    open_hi = std::max(open_hi, p.pos_z[i] + p.radius[i]);
    largest = std::max(largest, 2.0 * p.radius[i]);
  }
  open_lo -= largest;
  open_hi += largest;

  out.emit(std::snprintf(out.buf, sizeof out.buf,
                         "LAMMPS data file (atom_style sphere) from dem::export_lammps_scene: %zu atoms, %zu frozen "
                         "(type 2)\n\n%zu atoms\n2 atom types\n\n",
                         n, frozen, n));
  if constexpr (Dim == 3) {
    out.emit(std::snprintf(out.buf, sizeof out.buf, "0 %.17g xlo xhi\n0 %.17g ylo yhi\n%.17g %.17g zlo zhi\n",
                           box.length_x, box.length_y, open_lo, open_hi));
  } else {
    out.emit(std::snprintf(out.buf, sizeof out.buf, "0 %.17g xlo xhi\n%.17g %.17g ylo yhi\n-0.5 0.5 zlo zhi\n",
                           box.length_x, open_lo, open_hi));
  }
}

template <int Dim>
void emit_atoms(DataText& out, const ParticleColumns<Dim>& p, const std::vector<ParticleIndex>& order,
                std::uint32_t id_offset, double frozen_mass) {
  out.text += "\nAtoms # sphere\n\n";
  constexpr double k_sphere_volume_per_d3 = std::numbers::pi / 6.0;
  for (const ParticleIndex i : order) {
    const double diameter = 2.0 * p.radius[i];
    const double mass = p.frozen[i] && frozen_mass > 0.0 ? frozen_mass : p.mass[i];
    const double density = mass / (k_sphere_volume_per_d3 * diameter * diameter * diameter);
    const Vec3 x = to_lammps<Dim>(p.pos_x[i], p.pos_y[i], p.pos_z[i]);
    const int ix = p.image_x[i], iy = Dim == 3 ? p.image_y[i] : 0;
    out.emit(std::snprintf(out.buf, sizeof out.buf, "%u %d %.17g %.17g %.17g %.17g %.17g %d %d 0\n",
                           p.id[i].value + id_offset, p.frozen[i] ? 2 : 1, diameter, density, x.x, x.y, x.z, ix, iy));
  }
}

template <int Dim>
void emit_velocities(DataText& out, const ParticleColumns<Dim>& p, const std::vector<ParticleIndex>& order,
                     std::uint32_t id_offset) {
  out.text += "\nVelocities\n\n";
  for (const ParticleIndex i : order) {
    const Vec3 v = to_lammps<Dim>(p.vel_x[i], p.vel_y[i], p.vel_z[i]);
    const Vec3 w = to_lammps<Dim>(p.omega_x[i], p.omega_y[i], p.omega_z[i]);
    out.emit(std::snprintf(out.buf, sizeof out.buf, "%u %.17g %.17g %.17g %.17g %.17g %.17g\n",
                           p.id[i].value + id_offset, v.x, v.y, v.z, w.x, w.y, w.z));
  }
}

template <int Dim>
std::string data_file_text(const ParticleColumns<Dim>& p, const PeriodicBox& box, const std::vector<ParticleIndex>& order,
                           const LammpsExportSummary& summary) {
  DataText out;
  out.text.reserve(512 + p.size() * 300);
  emit_data_header(out, p, box, summary.frozen);
  emit_atoms(out, p, order, summary.id_offset, summary.mapping.frozen_mass);
  emit_velocities(out, p, order, summary.id_offset);
  return std::move(out.text);
}

// in.scene's commented header: what was mapped and what differs.
template <int Dim>
std::string script_comments(const PeriodicBox& box, const ContactModel& model, const LammpsExportSummary& summary) {
  const LammpsContactMapping& map = summary.mapping;
  std::string in;
  in += "# LAMMPS input from dem::export_lammps_scene (tools/chute/lammps_export.cpp); reads data.scene.\n";
  in += "# Run:  lmp -in in.scene [-var steps N]   or   mpirun --allow-run-as-root -np 2 lmp -in in.scene\n";
  in += comment("Scene: " + std::to_string(summary.atoms) + " particles, " + std::to_string(summary.frozen) +
                " frozen (type 2), " + std::to_string(Dim) + "D, box " + brief(box.length_x) +
                (Dim == 3 ? " x " + brief(box.length_y) : std::string()) + " periodic, open in " +
                (Dim == 3 ? "z." : "y (our z)."));
  in += comment("Our contact model: " + model.describe());
  if (summary.id_offset) in += "# LAMMPS atom ids are our particle ids + 1 (LAMMPS ids start at 1).\n";
  if constexpr (Dim == 2)
    in += comment("2D: our x-z plane is LAMMPS's x-y plane (our z -> y, our y -> -z, so our omega_y -> -omega_z); "
                  "disks have the inertia m r^2/2 (nve/sphere disc).");
  if (map.inexact.empty()) {
    in += "# The pair style below is our contact law itself (the same forces to rounding).\n";
  } else {
    in += "# Mapped from the paper's law; what LAMMPS does differently:\n";
    for (const std::string& what : map.inexact) in += comment(what, "#   - ", "#     ");
  }
  if (map.frozen_mass > 0.0)
    in += comment("Frozen particles are written with mass " + brief(map.frozen_mass) +
                  " (the mobile mass) and no fix integrates them (no fix freeze), so the damping's m_eff is m/2 at "
                  "base contacts as everywhere.");
  in += comment("No contact history is carried over: every contact starts with zero tangential displacement.");
  return in;
}

// The variables, then the commands up to the groups: units, box, data, pair style, neighbours, time step.
template <int Dim>
std::string setup_commands(const LammpsContactMapping& map, double dt, const LammpsExportOptions& options) {
  std::string in;
  in += "variable      steps index " + std::to_string(options.steps) + "\n";
  in += std::string("variable      newton index ") + (options.newton ? "on" : "off") + "\n";
  in += "variable      skin index " + exact(options.skin) + "\n";
  in += "units         lj\n";
  in += "dimension     " + std::to_string(Dim) + "\n";
  in += "atom_style    sphere\n";
  in += Dim == 3 ? "boundary      p p m\n" : "boundary      p m p\n";
  in += "newton        ${newton}\n";
  in += "comm_modify   vel yes\n";
  in += "read_data     data.scene\n";
  in += "pair_style    " + map.pair_style() + "\n";
  in += "pair_coeff    * *\n";
  in += "neighbor      ${skin} bin\n";
  in += "neigh_modify  every 1 delay 0 check yes\n";
  in += "timestep      " + exact(dt) + "\n";
  in += "group         mobile type 1\n";
  in += "group         base type 2\n";
  in += "neigh_modify  exclude group base base\n";
  return in;
}

// Gravity of magnitude g = 1 tilted by the configured angle, which is written as configured
// (LAMMPS turns it into the same sine and cosine as BodyForce::chute).
template <int Dim>
std::string gravity_command(double tilt_degrees) {
  if constexpr (Dim == 3) {
    return "fix           gravity all gravity 1 chute " + exact(tilt_degrees) + "\n";
  } else {
    // The chute style is for 3D only; in LAMMPS's 2D plane the same gravity is a vector (LAMMPS
    // normalises it).
    const BodyForce b = BodyForce::chute(tilt_degrees);
    const Vec3 g = to_lammps<Dim>(b.g_x, b.g_y, b.g_z);
    std::string in = "# gravity 1 tilted " + exact(tilt_degrees) + " degrees from -y towards +x\n";
    in += "fix           gravity all gravity 1 vector " + exact(g.x) + ' ' + exact(g.y) + ' ' + exact(g.z) + "\n";
    return in;
  }
}

// The fixes that hold the base and integrate the mobile particles.
template <int Dim>
std::string integration_commands(const LammpsContactMapping& map) {
  std::string in;
  if (map.freeze_base)
    in += "fix           hold base freeze\n";
  else
    in += "# base: no fix integrates it, so it stays where it is at rest (its velocities are zero)\n";
  in += std::string("fix           integrate mobile nve/sphere") + (Dim == 2 ? " disc" : "") + "\n";
  if constexpr (Dim == 2) in += "fix           plane all enforce2d\n";
  return in;
}

// The energies, thermo and dump output, the run and the final print.
template <int Dim>
std::string output_and_run_commands(const LammpsExportOptions& options) {
  std::string in;
  in += "compute       ke_mobile mobile ke\n";
  in += "compute       rot_mobile mobile erotate/sphere\n";
  // compute erotate/sphere takes the sphere's inertia 2/5 m r^2 in 2D too; a disk has 1/2 m r^2.
  in += std::string("variable      ke_rot equal c_rot_mobile") + (Dim == 2 ? "*1.25" : "") + "\n";
  in += "thermo_style  custom step atoms c_ke_mobile v_ke_rot\n";
  in += "thermo_modify norm no format float %.17g\n";
  in += "thermo        " + std::to_string(options.thermo_every) + "\n";
  if (options.dump_every > 0)
    in += "dump          snapshots all custom " + std::to_string(options.dump_every) +
          " dump.scene.* id type x y z ix iy iz vx vy vz omegax omegay omegaz fx fy fz\n"
          "dump_modify   snapshots sort id format float %.17g\n";
  in += "run           ${steps}\n";
  in += "print         \"dem_export final step $(step) ke_trans $(c_ke_mobile:%.17g) ke_rot $(v_ke_rot:%.17g)\"\n";
  return in;
}

// The input script: a commented header saying what was mapped and what differs, then commands.
template <int Dim>
std::string input_script_text(const PeriodicBox& box, const ContactModel& model, double tilt_degrees, double dt,
                              const LammpsExportOptions& options, const LammpsExportSummary& summary) {
  std::string in = script_comments<Dim>(box, model, summary);
  in += setup_commands<Dim>(summary.mapping, dt, options);
  in += gravity_command<Dim>(tilt_degrees);
  in += integration_commands<Dim>(summary.mapping);
  in += output_and_run_commands<Dim>(options);
  return in;
}

void write_export_files(const std::filesystem::path& directory, const std::string& data, const std::string& in,
                        LammpsExportSummary& summary) {
  std::filesystem::create_directories(directory);
  summary.data_file = directory / "data.scene";
  summary.input_file = directory / "in.scene";
  write_file_atomically(summary.data_file, data);
  write_file_atomically(summary.input_file, in);
}

}  // namespace

template <int Dim>
LammpsExportSummary export_lammps_scene(const std::filesystem::path& directory, const ParticleColumns<Dim>& p,
                                        const PeriodicBox& box, const ContactModel& model,
                                        double tilt_degrees, double dt, const LammpsExportOptions& options) {
  check_export_arguments(tilt_degrees, dt, options);
  LammpsExportSummary summary;
  summary.mapping = map_contact_model_to_lammps(model, p);
  const std::vector<ParticleIndex> order = slots_by_id(p);
  summary.id_offset = lammps_id_offset(p, order);
  summary.atoms = p.size();
  summary.frozen = count_frozen(p);
  const std::string data = data_file_text(p, box, order, summary);
  const std::string in = input_script_text<Dim>(box, model, tilt_degrees, dt, options, summary);
  write_export_files(directory, data, in, summary);
  return summary;
}

template LammpsContactMapping map_contact_model_to_lammps<2>(const ContactModel&, const ParticleColumns<2>&);
template LammpsContactMapping map_contact_model_to_lammps<3>(const ContactModel&, const ParticleColumns<3>&);
template ContactModel lammps_parametrised_model<2>(const ContactModel&, const ParticleColumns<2>&);
template ContactModel lammps_parametrised_model<3>(const ContactModel&, const ParticleColumns<3>&);
template LammpsExportSummary export_lammps_scene<2>(const std::filesystem::path&, const ParticleColumns<2>&,
                                                    const PeriodicBox&, const ContactModel&, double, double,
                                                    const LammpsExportOptions&);
template LammpsExportSummary export_lammps_scene<3>(const std::filesystem::path&, const ParticleColumns<3>&,
                                                    const PeriodicBox&, const ContactModel&, double, double,
                                                    const LammpsExportOptions&);

}  // namespace dem
