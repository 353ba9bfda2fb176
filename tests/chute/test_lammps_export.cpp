// The LAMMPS export (tools/chute/lammps_export.hpp): the mapping's numbers, the data file's round
// trip through our reader, and the physics: a dense, moving scene exported, run 100 steps by
// Debian's LAMMPS (`lmp`, serial) and 100 steps by our kernel from the same exported state, must
// end with the same kinetic energy. The LAMMPS-parametrised presets are LAMMPS's own law (agreement
// to rounding); the paper's law is mapped, exactly for mu = 0 and up to the spin lever otherwise.
// Without `lmp` on PATH the LAMMPS comparisons are skipped with a message.
#include <doctest/doctest.h>

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <sstream>
#include <string>

#include "io/lammps_data.hpp"
#include "kernel/energy.hpp"
#include "kernel/simulation.hpp"
#include "scenes/packings.hpp"
#include "tools/chute/lammps_export.hpp"

using namespace dem;
namespace fs = std::filesystem;

namespace {

struct TempDir {
  fs::path path;
  TempDir() {
    std::string pattern = (fs::temp_directory_path() / "dem_lammps_export.XXXXXX").string();
    REQUIRE(::mkdtemp(pattern.data()) != nullptr);
    path = pattern;
  }
  ~TempDir() { fs::remove_all(path); }
};

std::string slurp(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

bool have_lammps() { return std::system("command -v lmp > /dev/null 2>&1") == 0; }

struct Energies {
  double translational = 0.0, rotational = 0.0;
};

// Runs in.scene for `steps` steps with serial LAMMPS and reads the line its last command prints.
Energies run_lammps(const fs::path& dir, std::uint64_t steps) {
  const std::string cmd = "cd '" + dir.string() + "' && OMP_NUM_THREADS=1 lmp -in in.scene -var steps " +
                          std::to_string(steps) + " -log log.lammps -screen none > /dev/null 2>&1";
  const int status = std::system(cmd.c_str());
  INFO("LAMMPS log:\n" << slurp(dir / "log.lammps"));
  REQUIRE(status == 0);
  std::istringstream log(slurp(dir / "log.lammps"));
  std::string line;
  Energies e;
  bool found = false;
  while (std::getline(log, line)) {
    if (line.rfind("dem_export final step ", 0) != 0) continue;
    std::istringstream words(line);
    std::string w0, w1, w2, w4, w6;
    std::uint64_t step = 0;
    words >> w0 >> w1 >> w2 >> step >> w4 >> e.translational >> w6 >> e.rotational;
    REQUIRE(!words.fail());
    CHECK(step == steps);
    found = true;
  }
  REQUIRE(found);
  return e;
}

SimulationSettings settings_for(const ContactModel& contact, double tilt_degrees) {
  SimulationSettings s;
  s.contact = contact;
  s.body_force = BodyForce::chute(tilt_degrees);
  s.dt = 1e-4;
  return s;
}

// A dense, moving 3D scene: 8 x 8 x 10 spheres (d = m = 1) on a lattice of spacing 1 jittered by
// 0.01, random velocities and spins of order 1, the bottom layer frozen, under gravity tilted 24
// degrees; then 200 steps of `contact` so that the exported state is a running one (contacts
// loaded, some particles across the periodic faces). A few image counts are set by hand on top.
// Mean overlaps are then 2e-3 d (linear) to 4e-3 d (Hertz), about those of a deep chute.
struct Scene3 {
  ParticleColumns<3> particles;
  PeriodicBox box;
};

Scene3 running_scene(const ContactModel& contact, double tilt_degrees) {
  const int nx = 8, ny = 8, nz = 10;
  const double spacing = 1.0;
  const PeriodicBox box(nx * spacing, ny * spacing);
  Simulation<3> sim(scenes::jittered_lattice<3>(nx, ny, nz, spacing, 0.01, true, 11), box, settings_for(contact, tilt_degrees));
  sim.run(200);
  ParticleColumns<3> p = sim.particles();
  p.image_x[3] += 2;
  p.image_y[5] -= 3;
  return {std::move(p), box};
}

double relative(double a, double b) { return std::fabs(a - b) / std::fabs(b); }

// Mean delta / (R_i + R_j) over the touching pairs: the size of the paper law's lever difference.
template <int Dim>
double mean_overlap(const Simulation<Dim>& sim) {
  const ParticleColumns<Dim>& p = sim.particles();
  const ContactTable& t = sim.contacts();
  double sum = 0.0;
  std::size_t touching = 0;
  for (std::size_t c = 0; c < t.size(); ++c) {
    const ParticleIndex i = t.pair_i[c], j = t.pair_j[c];
    const Vec3 r = sim.box().template separation<Dim>(p.pos_x[i], p.pos_y[i], p.pos_z[i], p.pos_x[j], p.pos_y[j], p.pos_z[j]);
    const double contact = p.radius[i] + p.radius[j], delta = contact - std::sqrt(dot(r, r));
    if (delta <= 0.0) continue;
    sum += delta / contact;
    ++touching;
  }
  return touching ? sum / static_cast<double>(touching) : 0.0;
}

struct Agreement {
  double translational, rotational;  // relative KE differences after 100 steps
  double overlap;                    // mean_overlap() of the exported state
};

// Exports `scene`, runs LAMMPS and our kernel (from the data file read back) 100 steps, and returns
// the relative kinetic-energy differences.
Agreement compare_3d(const Scene3& scene, const ContactModel& contact, double tilt_degrees) {
  TempDir dir;
  const LammpsExportSummary summary = export_lammps_scene(dir.path, scene.particles, scene.box, contact, tilt_degrees, 1e-4);
  const Energies lammps = run_lammps(dir.path, 100);
  LammpsData back = read_lammps_data(summary.data_file.string(), 2);
  Simulation<3> ours(std::move(back.particles), back.box, settings_for(contact, tilt_degrees));
  const double overlap = mean_overlap(ours);
  ours.run(100);
  const KineticEnergy e = kinetic_energy(ours.particles());
  const double dt = relative(e.translational, lammps.translational), dr = relative(e.rotational, lammps.rotational);
  MESSAGE(contact.describe() << ": KE after 100 steps, ours " << e.translational << " / " << e.rotational
                             << ", LAMMPS " << lammps.translational << " / " << lammps.rotational
                             << ": relative difference " << dt << " (translational), " << dr
                             << " (rotational); mean overlap " << overlap << " d");
  return {dt, dr, overlap};
}

// The paper's law against its LAMMPS mapping with friction. The one difference left is the spin
// lever (|r12|/2 here, R in LAMMPS; the test case "the paper's law differs from its mapping only by
// the spin lever" shows it is the only one): the surface velocity that loads the tangential
// spring, and the torque arm, differ by the factor 1 - delta/d at each contact. The kinetic
// energies after 100 steps then differ by a fraction of the mean delta/d: measured 0.06-0.1 of it
// for the translational and 0.05-0.3 for the rotational energy on these scenes (mean overlaps
// 2e-3 to 5e-3 d). The bounds 0.5 and 2 times the mean overlap leave a factor of 5 or more for
// other seeds and compilers, and still fail for a 10% error in k_t (measured 1.4-3.6 and 3-5
// times the mean overlap); errors in k_n, gamma_n or the base's m_eff fail the exact
// frictionless runs.
void check_lever_sized(const Agreement& a) {
  CHECK(a.overlap > 0.0);
  CHECK(a.translational < 0.5 * a.overlap);
  CHECK(a.rotational < 2.0 * a.overlap);
}

}  // namespace

TEST_CASE("the paper's law maps to LAMMPS coefficients for identical spheres") {
  ParticleColumns<3> p;
  p.add(ParticleId{1}, 0, 0, 0, 1.0, 1.0);
  p.add(ParticleId{2}, 0, 0, 1, 1.0, 1.0);
  p.freeze(p.add(ParticleId{3}, 0, 0, -1, 1.0, 1.0));

  const LammpsContactMapping hertz = map_contact_model_to_lammps(contact_preset("3d-hertz"), p);
  CHECK(hertz.shape == ForceShape::hertz);
  CHECK(hertz.k_n == doctest::Approx(4e5).epsilon(1e-15));  // 2 k_n / d
  CHECK(hertz.k_t == doctest::Approx(4e5 * 2.0 / 7.0).epsilon(1e-15));
  CHECK(hertz.gamma_n == doctest::Approx(4e5 * 1.25e-4 / 0.5).epsilon(1e-15));  // k_n tau_n / m_eff
  CHECK(hertz.gamma_t == 0.0);
  CHECK(hertz.dampflag == 0);
  CHECK(hertz.xmu == 0.5);
  CHECK_FALSE(hertz.freeze_base);
  CHECK(hertz.frozen_mass == 1.0);
  CHECK(hertz.inexact.size() == 1);  // the spin lever only
  CHECK(hertz.pair_style().rfind("gran/hertz/history 400000 ", 0) == 0);

  // Linear: the paper's 3D damping is LAMMPS's chute benchmark's gamma_n = 50 for m = 1.
  const LammpsContactMapping linear = map_contact_model_to_lammps(contact_preset("3d-linear"), p);
  CHECK(linear.k_n == 2e5);
  CHECK(linear.gamma_n == doctest::Approx(50.0).epsilon(1e-15));

  // Tangential damping sets dampflag and gamma_t = k_t tau_s / m_eff.
  ContactModel damped = contact_preset("2d-linear");
  damped.damping_t = 1e-4;
  const LammpsContactMapping d = map_contact_model_to_lammps(damped, p);
  CHECK(d.dampflag == 1);
  CHECK(d.gamma_t == doctest::Approx(2e5 * 2.0 / 7.0 * 1e-4 / 0.5).epsilon(1e-15));

  // Without friction nothing but the normal law is left, and that maps exactly.
  ContactModel frictionless = contact_preset("3d-hertz");
  frictionless.mu = 0.0;
  CHECK(map_contact_model_to_lammps(frictionless, p).inexact.empty());

  // A base of another diameter breaks the Hertz mapping at base contacts, not the linear one.
  p.freeze(p.add(ParticleId{4}, 3, 0, -1, 2.0, 8.0));
  CHECK(map_contact_model_to_lammps(frictionless, p).inexact.size() == 1);
  frictionless.shape = ForceShape::linear;
  CHECK(map_contact_model_to_lammps(frictionless, p).inexact.empty());

  // LAMMPS's own parametrisation passes through, base held by fix freeze.
  const LammpsContactMapping own = map_contact_model_to_lammps(contact_preset("lammps-chute-hooke"), p);
  CHECK(own.k_n == 2e5);
  CHECK(own.k_t == 2.0 / 7.0 * 2e5);
  CHECK(own.gamma_n == 50.0);
  CHECK(own.freeze_base);
  CHECK(own.frozen_mass == 0.0);
  CHECK(own.inexact.empty());
}

TEST_CASE("the paper's law differs from its LAMMPS mapping only by the spin lever") {
  // Two identical mobile spheres (d = m = 1) sliding and rolling on each other for 80 steps while
  // the overlap grows and the normal turns; the later steps slip (Coulomb cap). The paper's law
  // with spins scaled by s = d/|r12| gives LAMMPS's force and history, and s times its torque:
  // (w_i + w_j) x r12/2 with w -> s w is LAMMPS's (R w_i + R w_j) x r12/|r12|. Nothing else differs.
  ParticleColumns<3> pair;
  pair.add(ParticleId{1}, 0, 0, 0, 1.0, 1.0);
  pair.add(ParticleId{2}, 0, 0, 1, 1.0, 1.0);
  for (const char* preset : {"3d-hertz", "3d-linear"}) {
    for (const double tau_s : {0.0, 5e-5}) {
      ContactModel model = contact_preset(preset);
      model.damping_t = tau_s;
      const LammpsContactMapping m = map_contact_model_to_lammps(model, pair);
      auto check_law = [&]<ForceShape Shape, bool Damped>() {
        const PaperLaw<Shape, true, Damped> paper{model.k_n, model.k_t, model.damping_n, model.damping_t, model.mu};
        const LammpsLaw<Shape, true, Damped> lammps{m.k_n, m.k_t, m.gamma_n, m.gamma_t, m.xmu};
        Vec3 u_paper{}, u_lammps{};
        int capped = 0;
        const Vec3 w_i{0.5, -1.0, 2.0}, w_j{-0.3, 0.2, 1.0};
        const double dt = 1e-4;
        for (int k = 0; k < 80; ++k) {
          const double dist = 0.997 - 2e-5 * k, angle = 0.003 * k;
          ContactKinematics c;
          c.r12 = {dist * std::sin(angle), 0.0, dist * std::cos(angle)};
          c.dist_sq = dot(c.r12, c.r12);
          c.radius_i = c.radius_j = 0.5;
          c.inv_mass_i = c.inv_mass_j = 1.0;
          c.v12 = {0.3 + (k > 40 ? 0.05 * k : 0.0), 0.1, -0.2};
          ContactResult from_lammps, from_paper;
          c.omega_i = w_i;
          c.omega_j = w_j;
          lammps.template evaluate<true>(c, u_lammps, dt, from_lammps);
          const double s = 1.0 / std::sqrt(c.dist_sq);
          c.omega_i = s * w_i;
          c.omega_j = s * w_j;
          paper.template evaluate<true>(c, u_paper, dt, from_paper);
          INFO(preset << ", tau_s " << tau_s << ", step " << k);
          const double scale = std::sqrt(dot(from_lammps.force_i, from_lammps.force_i));
          auto close = [&](const Vec3& a, const Vec3& b, double unit) {
            const Vec3 d = a - b;
            return std::sqrt(dot(d, d)) <= 1e-12 * unit;
          };
          CHECK(close(from_paper.force_i, from_lammps.force_i, scale));
          CHECK(close(s * from_paper.torque_i, from_lammps.torque_i, scale));
          CHECK(close(s * from_paper.torque_j, from_lammps.torque_j, scale));
          CHECK(close(u_paper, u_lammps, 1e-3));
          const Vec3 n = (1.0 / std::sqrt(c.dist_sq)) * c.r12;
          const Vec3 f_n = dot(from_lammps.force_i, n) * n, f_t = from_lammps.force_i - f_n;
          capped += std::sqrt(dot(f_t, f_t)) >= (1.0 - 1e-9) * m.xmu * std::sqrt(dot(f_n, f_n));
        }
        CHECK(capped > 10);  // both the sticking and the slipping branch were compared
        CHECK(capped < 70);
      };
      if (model.shape == ForceShape::hertz) {
        if (tau_s > 0.0) check_law.template operator()<ForceShape::hertz, true>();
        else check_law.template operator()<ForceShape::hertz, false>();
      } else {
        if (tau_s > 0.0) check_law.template operator()<ForceShape::linear, true>();
        else check_law.template operator()<ForceShape::linear, false>();
      }
    }
  }
}

TEST_CASE("the exported data file reads back to the same particles; in.scene says what it runs") {
  const ContactModel contact = contact_preset("lammps-chute-hertz");
  const Scene3 scene = running_scene(contact, 24.0);
  const ParticleColumns<3>& p = scene.particles;
  TempDir dir;
  const LammpsExportSummary summary =
      export_lammps_scene(dir.path / "nested", p, scene.box, contact, 24.0, 1e-4);
  CHECK(summary.atoms == p.size());
  CHECK(summary.frozen == 64);
  CHECK(summary.id_offset == 1);  // the packing numbers from 0, LAMMPS from 1
  CHECK_FALSE(fs::exists(summary.data_file.string() + ".tmp"));

  const LammpsData back = read_lammps_data(summary.data_file.string(), 2);
  CHECK(back.box.length_x == scene.box.length_x);
  CHECK(back.box.length_y == scene.box.length_y);
  CHECK(back.frozen == 64);
  CHECK(back.frozen_with_velocity == 0);
  const ParticleColumns<3>& q = back.particles;
  REQUIRE(q.size() == p.size());
  bool crossed = false;
  for (std::size_t i = 0; i < p.size(); ++i) {
    // read_lammps_data keeps the file's order, which is id order; the packing's slots are too,
    // but the 200 steps reordered them, so look each id up.
    std::size_t j = 0;
    while (q.id[j].value != p.id[i].value + 1) ++j;
    INFO("particle id " << p.id[i].value);
    CHECK(q.pos_x[j] == p.pos_x[i]);
    CHECK(q.pos_y[j] == p.pos_y[i]);
    CHECK(q.pos_z[j] == p.pos_z[i]);
    CHECK(q.image_x[j] == p.image_x[i]);
    CHECK(q.image_y[j] == p.image_y[i]);
    CHECK(q.vel_x[j] == p.vel_x[i]);
    CHECK(q.omega_z[j] == p.omega_z[i]);
    CHECK(q.radius[j] == p.radius[i]);
    CHECK(q.mass[j] == doctest::Approx(p.mass[i]).epsilon(1e-15));
    CHECK(q.frozen[j] == p.frozen[i]);
    crossed = crossed || p.image_x[i] != 0 || p.image_y[i] != 0;
  }
  CHECK(crossed);

  const std::string in = slurp(summary.input_file);
  CHECK(in.find("pair_style    " + summary.mapping.pair_style() + "\n") != std::string::npos);
  CHECK(in.find("fix           hold base freeze\n") != std::string::npos);
  CHECK(in.find("fix           gravity all gravity 1 chute 24\n") != std::string::npos);
  CHECK(in.find("boundary      p p m\n") != std::string::npos);
  CHECK(in.find("comm_modify   vel yes\n") != std::string::npos);
  CHECK(in.find("variable      newton index off\n") != std::string::npos);  // -var newton on changes it
  CHECK(in.find("newton        ${newton}\n") != std::string::npos);
  CHECK(in.find("variable      skin index 0.1\n") != std::string::npos);
  CHECK(in.find("neighbor      ${skin} bin\n") != std::string::npos);
  CHECK(in.find("timestep      0.0001\n") != std::string::npos);

  // The paper's law holds the base without fix freeze and writes it with the mobile mass.
  const LammpsExportSummary paper =
      export_lammps_scene(dir.path, p, scene.box, contact_preset("3d-hertz"), 24.0, 1e-4);
  CHECK(slurp(paper.input_file).find("fix           hold base freeze") == std::string::npos);
  CHECK(slurp(paper.input_file).find("spin lever") != std::string::npos);

  CHECK_THROWS_AS(export_lammps_scene(dir.path, ParticleColumns<3>{}, scene.box, contact, 24.0, 1e-4),
                  std::invalid_argument);
  CHECK_THROWS_AS(export_lammps_scene(dir.path, p, scene.box, contact, 24.0, 0.0), std::invalid_argument);
}

// The tilt goes to LAMMPS as the config gives it, in degrees. The double just above 20.9 makes
// the same gravity vector as 20.9 itself (sin and cos of the angle in radians round alike), so a
// tilt recovered from the vector would come out as 20.9, not as the run was configured.
TEST_CASE("in.scene says the configured tilt in degrees, every digit of it") {
  const ContactModel contact = contact_preset("lammps-chute-hooke");
  const Scene3 scene = running_scene(contact, 24.0);
  TempDir dir;
  const double tilt = std::nextafter(20.9, 90.0);
  REQUIRE(BodyForce::chute(tilt).g_x == BodyForce::chute(20.9).g_x);
  REQUIRE(BodyForce::chute(tilt).g_z == BodyForce::chute(20.9).g_z);
  const std::string in = slurp(export_lammps_scene(dir.path, scene.particles, scene.box, contact, tilt, 1e-4).input_file);
  CHECK(in.find("fix           gravity all gravity 1 chute 20.900000000000002\n") != std::string::npos);
  CHECK(slurp(export_lammps_scene(dir.path, scene.particles, scene.box, contact, 23.7, 1e-4).input_file)
            .find("fix           gravity all gravity 1 chute 23.7\n") != std::string::npos);
  CHECK(slurp(export_lammps_scene(dir.path, scene.particles, scene.box, contact, 0.0, 1e-4).input_file)
            .find("fix           gravity all gravity 1 chute 0\n") != std::string::npos);

  // 2D: LAMMPS's plane has no chute style; the comment names the tilt, the vector is the gravity.
  const PeriodicBox box(10.0, 1.0);
  const ParticleColumns<2> disks = scenes::jittered_lattice<2>(10, 1, 3, 1.0, 0.01, true, 5);
  const std::string in2 = slurp(export_lammps_scene(dir.path, disks, box, contact, tilt, 1e-4).input_file);
  CHECK(in2.find("# gravity 1 tilted 20.900000000000002 degrees from -y towards +x\n") != std::string::npos);
  const BodyForce g = BodyForce::chute(tilt);
  std::istringstream vector(in2.substr(in2.find("gravity 1 vector ") + 17));
  double lammps_x = 0.0, lammps_y = 0.0, lammps_z = 1.0;
  vector >> lammps_x >> lammps_y >> lammps_z;
  CHECK(lammps_x == g.g_x);
  CHECK(lammps_y == g.g_z);  // our z is LAMMPS's y in 2D
  CHECK(lammps_z == 0.0);

  for (double bad : {-1.0, 90.0, std::nan("")})
    CHECK_THROWS_WITH_AS(export_lammps_scene(dir.path, scene.particles, scene.box, contact, bad, 1e-4),
                         doctest::Contains("LAMMPS export: the tilt must be in [0, 90) degrees"), std::invalid_argument);
}

TEST_CASE("LAMMPS runs the exported scene of its own law to the same kinetic energy as ours") {
  if (!have_lammps()) {
    MESSAGE("lmp is not on PATH: the LAMMPS comparison is skipped");
    return;
  }
  const double tilt = 24.0;
  for (const char* preset : {"lammps-chute-hooke", "lammps-chute-hertz"}) {
    const ContactModel contact = contact_preset(preset);
    const Agreement a = compare_3d(running_scene(contact, tilt), contact, tilt);
    // Forces agree to ~1e-12 per step (tests/regression/test_data_chute.cpp); 100 steps of a
    // colliding packing amplify rounding a little (measured 1e-15), far from 1e-9.
    CHECK(a.translational < 1e-9);
    CHECK(a.rotational < 1e-9);
  }
}

TEST_CASE("LAMMPS runs the paper's law mapped: exact without friction, close with it") {
  if (!have_lammps()) {
    MESSAGE("lmp is not on PATH: the LAMMPS comparison is skipped");
    return;
  }
  const double tilt = 24.0;
  for (const char* preset : {"3d-hertz", "3d-linear"}) {
    ContactModel frictionless = contact_preset(preset);
    frictionless.mu = 0.0;
    const Agreement a = compare_3d(running_scene(frictionless, tilt), frictionless, tilt);
    CHECK(a.translational < 1e-9);  // the normal law, its damping and the base's m_eff map exactly
    CHECK(a.rotational < 1e-12);    // no torque at all: the spins stay as exported
  }
  for (const char* preset : {"3d-hertz", "3d-linear"}) {
    const ContactModel contact = contact_preset(preset);
    const Agreement a = compare_3d(running_scene(contact, tilt), contact, tilt);
    check_lever_sized(a);
  }
}

TEST_CASE("a 2D scene runs in LAMMPS's x-y plane with disc inertia") {
  if (!have_lammps()) {
    MESSAGE("lmp is not on PATH: the LAMMPS comparison is skipped");
    return;
  }
  const double tilt = 20.0;
  for (const char* preset : {"lammps-chute-hooke", "2d-linear"}) {
    const ContactModel contact = contact_preset(preset);
    const int nx = 40, nz = 12;
    const double spacing = 1.0;
    const PeriodicBox box(nx * spacing, 1.0);
    Simulation<2> warm(scenes::jittered_lattice<2>(nx, 1, nz, spacing, 0.01, true, 5), box, settings_for(contact, tilt));
    warm.run(200);
    TempDir dir;
    export_lammps_scene(dir.path, warm.particles(), box, contact, tilt, 1e-4);
    const Energies lammps = run_lammps(dir.path, 100);
    Simulation<2> ours(warm.particles(), box, settings_for(contact, tilt));  // zero history, like LAMMPS
    const double overlap = mean_overlap(ours);
    ours.run(100);
    const KineticEnergy e = kinetic_energy(ours.particles());
    const Agreement a{relative(e.translational, lammps.translational), relative(e.rotational, lammps.rotational),
                      overlap};
    MESSAGE("2D " << std::string(preset) << ": relative KE difference after 100 steps " << a.translational
                  << " (translational), " << a.rotational << " (rotational); mean overlap " << overlap << " d");
    if (contact.parametrization == Parametrization::lammps) {
      CHECK(a.translational < 1e-9);
      CHECK(a.rotational < 1e-9);
    } else {
      check_lever_sized(a);
    }
  }
}

TEST_CASE("the paper's scenes run with their LAMMPS-parametrised law give LAMMPS's kinetic energy, 3D and 2D") {
  // lammps_parametrised_model turns the paper's law into the LAMMPS law of its mapping: exported
  // exactly (fix freeze, nothing inexact), read back (read_lammps_data, read_lammps_data_2d) and
  // run by our kernel, it is LAMMPS's run, as bench/side_by_side.py --scene paper3d/paper2d needs.
  ParticleColumns<3> unit;
  unit.add(ParticleId{1}, 0, 0, 0, 1.0, 1.0);
  const ContactModel hertz = lammps_parametrised_model(contact_preset("3d-hertz"), unit);
  const LammpsContactMapping mapped = map_contact_model_to_lammps(contact_preset("3d-hertz"), unit);
  CHECK(hertz.parametrization == Parametrization::lammps);
  CHECK(hertz.k_n == mapped.k_n);
  CHECK(hertz.k_t == mapped.k_t);
  CHECK(hertz.damping_n == mapped.gamma_n);
  CHECK(hertz.damping_t == 0.0);
  CHECK(hertz.mu == 0.5);
  const LammpsContactMapping again = map_contact_model_to_lammps(hertz, unit);
  CHECK(again.freeze_base);
  CHECK(again.inexact.empty());
  CHECK(again.pair_style() == mapped.pair_style());
  if (!have_lammps()) {
    MESSAGE("lmp is not on PATH: the LAMMPS comparison is skipped");
    return;
  }
  const Agreement a = compare_3d(running_scene(contact_preset("3d-hertz"), 24.0), hertz, 24.0);
  CHECK(a.translational < 1e-9);
  CHECK(a.rotational < 1e-9);

  const ContactModel paper2 = contact_preset("2d-linear");
  const PeriodicBox box(40.0, 1.0);
  Simulation<2> warm(scenes::jittered_lattice<2>(40, 1, 12, 1.0, 0.01, true, 5), box, settings_for(paper2, 20.0));
  warm.run(200);
  const ContactModel linear = lammps_parametrised_model(paper2, warm.particles());
  TempDir dir;
  const LammpsExportSummary summary = export_lammps_scene(dir.path, warm.particles(), box, linear, 20.0, 1e-4);
  CHECK(summary.mapping.inexact.empty());
  const Energies lammps = run_lammps(dir.path, 100);
  LammpsPlaneData back = read_lammps_data_2d(summary.data_file.string(), 2);
  CHECK(back.frozen == summary.frozen);
  Simulation<2> ours(std::move(back.particles), back.box, settings_for(linear, 20.0));
  ours.run(100);
  const KineticEnergy e = kinetic_energy(ours.particles());
  MESSAGE("2D 2d-linear as its LAMMPS law: relative KE difference after 100 steps "
          << relative(e.translational, lammps.translational) << " (translational), "
          << relative(e.rotational, lammps.rotational) << " (rotational)");
  CHECK(relative(e.translational, lammps.translational) < 1e-9);
  CHECK(relative(e.rotational, lammps.rotational) < 1e-9);
}
