// LAMMPS data reader and dump writer (io/lammps_data.hpp): a small hand-written data file in
// the layout of data.chute (CRLF line ends, comments, image flags, Velocities), every error the
// reader promises to name by file and line, and the dump's round trip and atomic replacement.
#include <doctest/doctest.h>

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <numbers>
#include <sstream>
#include <string>
#include <vector>

#include "io/lammps_data.hpp"

using namespace dem;
namespace fs = std::filesystem;

namespace {

struct TempDir {
  fs::path path;
  TempDir() {
    std::string pattern = (fs::temp_directory_path() / "dem_lammps_data.XXXXXX").string();
    REQUIRE(::mkdtemp(pattern.data()) != nullptr);
    path = pattern;
  }
  ~TempDir() { fs::remove_all(path); }
  std::string write(const std::string& name, const std::string& text) const {
    const fs::path p = path / name;
    std::ofstream(p, std::ios::binary) << text;
    return p.string();
  }
};

// Three atoms; atom 3 (type 2) sits at rest in the base; atom 2 lies just left of the box.
const char* const k_good =
    "LAMMPS data file for the reader test\r\n"
    "\r\n"
    "3 atoms  # comment after a header line\r\n"
    "2 atom types\r\n"
    "\r\n"
    "-1 9 xlo xhi\r\n"
    "0 4 ylo yhi\r\n"
    "0 12.5 zlo zhi\r\n"
    "\r\n"
    "Atoms # sphere\r\n"
    "\r\n"
    "2 1 1 2 -1.5 1 5 0 3 0\r\n"
    "1 1 0.5 1 0 3.5 6 2 -1 0\r\n"
    "3 2 1 1 4 2 0.5 0 0 0\r\n"
    "\r\n"
    "Velocities\r\n"
    "\r\n"
    "1 1 2 3 4 5 6\r\n"
    "3 0 0 0 0 0 0\r\n"
    "2 -1 -2 -3 -4 -5 -6\r\n";

std::string replace_line(std::string text, int line, const std::string& with) {
  std::size_t at = 0;
  for (int k = 1; k < line; ++k) at = text.find('\n', at) + 1;
  const std::size_t end = text.find('\n', at);
  return text.replace(at, end - at, with + "\r");
}

// Reading `text` throws std::runtime_error whose message starts "path:line:" and contains `what`.
void check_error(const TempDir& dir, const std::string& text, int line, const std::string& what) {
  const std::string path = dir.write("bad.data", text);
  std::string message;
  try {
    read_lammps_data(path, 2);
  } catch (const std::runtime_error& e) {
    message = e.what();
  }
  INFO("message: ", message);
  CHECK(message.rfind(path + ":" + std::to_string(line) + ": ", 0) == 0);
  CHECK(message.find(what) != std::string::npos);
}

}  // namespace

TEST_CASE("read_lammps_data reads atoms, box, image flags and velocities, and freezes the base type") {
  TempDir dir;
  const LammpsData d = read_lammps_data(dir.write("good.data", k_good), 2);
  const ParticleColumns<3>& p = d.particles;
  REQUIRE(p.size() == 3);
  CHECK(d.box.length_x == 10.0);
  CHECK(d.box.length_y == 4.0);
  CHECK(d.origin_x == -1.0);
  CHECK(d.z_hi == 12.5);
  CHECK(d.atom_types == 2);
  CHECK(d.frozen == 1);
  CHECK(d.frozen_with_velocity == 0);
  // Slots follow the file order; ids are LAMMPS's.
  CHECK(p.id[0] == ParticleId{2});
  CHECK(p.id[1] == ParticleId{1});
  CHECK(p.id[2] == ParticleId{3});
  // Atom 2: x = -1.5 is left of xlo = -1: shifted to -0.5, wrapped to 9.5 with one more negative crossing.
  CHECK(p.pos_x[0] == 9.5);
  CHECK(p.image_x[0] == -1);
  CHECK(p.pos_y[0] == 1.0);
  CHECK(p.image_y[0] == 3);
  CHECK(p.pos_z[0] == 5.0);
  CHECK(p.radius[0] == 0.5);
  CHECK(p.mass[0] == doctest::Approx(2.0 * std::numbers::pi / 6.0).epsilon(1e-15));
  CHECK(p.vel_z[0] == -3.0);
  CHECK(p.omega_x[0] == -4.0);
  // Atom 1: shifted by +1; y = 3.5 inside; diameter 0.5.
  CHECK(p.pos_x[1] == 1.0);
  CHECK(p.image_x[1] == 2);
  CHECK(p.image_y[1] == -1);
  CHECK(p.radius[1] == 0.25);
  CHECK(p.mass[1] == doctest::Approx(std::numbers::pi * 0.125 / 6.0).epsilon(1e-15));
  CHECK(p.vel_x[1] == 1.0);
  CHECK(p.omega_z[1] == 6.0);
  CHECK(!p.frozen[1]);
  // Atom 3 is frozen: no inverse mass, at rest.
  CHECK(p.frozen[2]);
  CHECK(p.inv_mass[2] == 0.0);
  CHECK(p.inv_inertia[2] == 0.0);
}

TEST_CASE("read_lammps_data counts frozen atoms that the file sets in motion, and frozen type 0 freezes none") {
  TempDir dir;
  const std::string moving_base = replace_line(k_good, 19, "3 0 0 0.5 0 0 0");
  const LammpsData d = read_lammps_data(dir.write("moving.data", moving_base), 2);
  CHECK(d.frozen == 1);
  CHECK(d.frozen_with_velocity == 1);
  CHECK(d.particles.vel_z[2] == 0.0);
  const LammpsData none = read_lammps_data(dir.write("none.data", k_good), 0);
  CHECK(none.frozen == 0);
  CHECK_THROWS_AS(read_lammps_data(dir.write("types.data", k_good), 3), std::invalid_argument);
}

TEST_CASE("read_lammps_data names the file, the line and what it expected") {
  TempDir dir;
  const std::string good = k_good;
  check_error(dir, replace_line(good, 13, "1 1 0.5 1 0 3.5 6"), 13, "expected 10 columns in Atoms, got 7");
  check_error(dir, replace_line(good, 12, "2 1 1 2 -1.5 1 5"), 13, "expected 7 columns in Atoms, got 10");
  check_error(dir, replace_line(good, 13, "2 1 0.5 1 0 3.5 6 2 -1 0"), 13, "duplicate atom id 2 (first on line 12)");
  check_error(dir, replace_line(good, 13, "1 1 0.5 1 0 3.x5 6 2 -1 0"), 13, "expected a finite number for y");
  check_error(dir, replace_line(good, 13, "1 3 0.5 1 0 3.5 6 2 -1 0"), 13, "expected an atom type in [1, 2]");
  check_error(dir, replace_line(good, 13, "1 1 0 1 0 3.5 6 2 -1 0"), 13, "expected a diameter > 0");
  check_error(dir, replace_line(good, 13, "0 1 0.5 1 0 3.5 6 2 -1 0"), 13, "atom id must be in [1, 2^31 - 1]");
  check_error(dir, replace_line(good, 3, "4 atoms"), 15, "the Atoms section ends after 3 lines, the header declares 4");
  check_error(dir, replace_line(good, 3, "2 atoms"), 14, "more lines in the Atoms section than the 2 atoms");
  check_error(dir, good.substr(0, good.find("3 2 1 1")), 13, "end of file: the Atoms section ends after 2 lines");
  check_error(dir, replace_line(good, 16, "Masses"), 16, "unknown section 'Masses'");
  check_error(dir, replace_line(good, 10, "Atoms # atomic"), 10, "atom style 'atomic'");
  check_error(dir, replace_line(good, 18, "7 1 2 3 4 5 6"), 18, "atom id 7 in Velocities is not in Atoms");
  check_error(dir, replace_line(good, 19, "1 0 0 0 0 0 0"), 19, "duplicate atom id 1 in Velocities (first on line 18)");
  check_error(dir, replace_line(good, 19, "3 0 0 0 0 0"), 19, "expected 7 columns in Velocities");
  check_error(dir, replace_line(good, 7, "0 4 1 xy xz yz"), 7, "triclinic");
  check_error(dir, replace_line(good, 7, "4 0 ylo yhi"), 7, "expected lo < hi");
  check_error(dir, replace_line(good, 7, "5 bonds"), 7, "unsupported header line");
  check_error(dir, replace_line(good, 4, ""), 10, "expected an 'N atom types' line");
  check_error(dir, good.substr(0, good.find("Atoms #")), 9, "expected an Atoms section with 3 atoms");
  check_error(dir, "", 1, "the file is empty");
}

TEST_CASE("write_lammps_dump writes every column sorted by id, exactly, with radius and images, and replaces a file atomically") {
  TempDir dir;
  LammpsData d = read_lammps_data(dir.write("good.data", k_good), 2);
  ParticleColumns<3>& p = d.particles;
  p.force_x[1] = 0.1;
  p.force_z[0] = -1.0 / 3.0;
  p.torque_y[1] = std::nextafter(1.0, 2.0);
  const std::string path = (dir.path / "state.dump").string();
  write_lammps_dump(path, p, d.box, 42);
  CHECK(!fs::exists(path + ".tmp"));

  std::ifstream in(path);
  std::string line;
  std::getline(in, line);
  CHECK(line == "ITEM: TIMESTEP");
  std::getline(in, line);
  CHECK(line == "42");
  std::getline(in, line);
  std::getline(in, line);
  CHECK(line == "3");
  std::getline(in, line);
  CHECK(line == "ITEM: BOX BOUNDS pp pp ss");
  std::getline(in, line);
  CHECK(line == "0 10");
  std::getline(in, line);
  std::getline(in, line);
  CHECK(line == "0.5 6");
  std::getline(in, line);
  CHECK(line == "ITEM: ATOMS id type x y z vx vy vz omegax omegay omegaz fx fy fz tqx tqy tqz radius ix iy iz");
  for (std::uint32_t want_id = 1; want_id <= 3; ++want_id) {
    REQUIRE(std::getline(in, line));
    std::istringstream row(line);
    std::uint32_t id = 0;
    int type = 0;
    row >> id >> type;
    CHECK(id == want_id);
    const ParticleIndex i = want_id == 1 ? 1 : (want_id == 2 ? 0 : 2);
    CHECK(type == (p.frozen[i] ? 2 : 1));
    const Column<double>* columns[] = {&p.pos_x,   &p.pos_y,   &p.pos_z,   &p.vel_x,    &p.vel_y,
                                            &p.vel_z,   &p.omega_x, &p.omega_y, &p.omega_z,  &p.force_x,
                                            &p.force_y, &p.force_z, &p.torque_x, &p.torque_y, &p.torque_z};
    for (const auto* column : columns) {
      std::string token;
      row >> token;
      CHECK(std::strtod(token.c_str(), nullptr) == (*column)[i]);  // %.17g round-trips exactly
    }
    double radius = 0.0;
    int ix = 7, iy = 7, iz = 7;
    row >> radius >> ix >> iy >> iz;
    CHECK(radius == p.radius[i]);
    CHECK(ix == p.image_x[i]);
    CHECK(iy == p.image_y[i]);
    CHECK(iz == 0);
  }
  CHECK(!std::getline(in, line));

  // A write that cannot complete leaves the good file as it was: here the temporary file's name
  // (the target's, plus ".tmp.<pid>.<n>") is longer than a file name may be.
  const std::string long_path = (dir.path / std::string(250, 'd')).string();
  const std::string good_text = "a good file\n";
  std::ofstream(long_path) << good_text;
  p.force_x[1] = 7.0;
  CHECK_THROWS_AS(write_lammps_dump(long_path, p, d.box, 43), std::runtime_error);
  {
    std::ifstream f(long_path);
    CHECK(std::string(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()) == good_text);
  }
  write_lammps_dump(path, p, d.box, 43);
  std::ifstream again(path);
  std::getline(again, line);
  std::getline(again, line);
  CHECK(line == "43");
}

TEST_CASE("a header claiming more atoms than the file can hold is refused before anything is allocated") {
  TempDir dir;
  std::string hostile = k_good;
  hostile.replace(hostile.find("3 atoms"), 7, "2000000000 atoms");
  // The header ends at line 9 (its last line before the Atoms keyword).
  check_error(dir, hostile, 10, "the header declares 2000000000 atoms, which need at least 28000000000 bytes");
}

TEST_CASE("a dump of particles numbered from 0 starts its atom ids at 1, as LAMMPS requires") {
  TempDir dir;
  ParticleColumns<3> p;
  p.add(ParticleId{1}, 1.0, 1.0, 1.0, 1.0, 1.0);
  p.add(ParticleId{0}, 2.0, 1.0, 1.0, 1.0, 1.0);
  const std::string path = (dir.path / "zero.dump").string();
  write_lammps_dump(path, p, PeriodicBox(4.0, 4.0), 0);
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line) && line.rfind("ITEM: ATOMS", 0) != 0) {
  }
  std::vector<std::uint32_t> ids;
  while (std::getline(in, line)) ids.push_back(static_cast<std::uint32_t>(std::stoul(line.substr(0, line.find(' ')))));
  CHECK(ids == std::vector<std::uint32_t>{1, 2});
}

// Two disks in LAMMPS's x-y plane (as `chute export` writes a 2D scene) and a base disk.
const char* const k_plane =
    "LAMMPS data file, dimension 2\n\n3 atoms\n2 atom types\n\n"
    "0 10 xlo xhi\n-2 30 ylo yhi\n-0.5 0.5 zlo zhi\n\n"
    "Atoms # sphere\n\n"
    "1 1 1 1.9098593171027443 11.5 3.25 0 0 0 0\n"
    "2 1 1 1.9098593171027443 2 -1.5 0 -1 0 0\n"
    "3 2 2 1 5 0.5 0 0 0 0\n\n"
    "Velocities\n\n"
    "1 0.5 -0.25 0 0 0 2\n"
    "2 -1 3 0 0 0 -0.5\n"
    "3 0 0 0 0 0 0\n";

TEST_CASE("read_lammps_data_2d puts LAMMPS's x-y plane into our x-z plane; the 2D dump maps it back") {
  TempDir dir;
  LammpsPlaneData d = read_lammps_data_2d(dir.write("plane.data", k_plane), 2);
  ParticleColumns<2>& p = d.particles;
  REQUIRE(p.size() == 3);
  CHECK(d.box.length_x == 10.0);
  CHECK(d.frozen == 1);
  // Atom 1: x wraps into the box (image +1), LAMMPS y is our z as written (the open axis is not
  // shifted by ylo), LAMMPS (vx, vy) is our (vx, vz), its omega_z our -omega_y.
  CHECK(p.id[0].value == 1);
  CHECK(p.pos_x[0] == 1.5);
  CHECK(p.image_x[0] == 1);
  CHECK(p.pos_y[0] == 0.0);
  CHECK(p.pos_z[0] == 3.25);
  CHECK(p.vel_x[0] == 0.5);
  CHECK(p.vel_z[0] == -0.25);
  CHECK(p.omega_y[0] == -2.0);
  CHECK(p.mass[0] == doctest::Approx(1.0).epsilon(1e-15));  // density 6/pi, the sphere volume's mass
  CHECK(1.0 / p.inv_inertia[1] == doctest::Approx(0.5 * 0.25).epsilon(1e-15));  // a disk: m r^2 / 2
  CHECK(p.image_x[1] == -1);
  CHECK(p.omega_y[1] == 0.5);
  CHECK(p.frozen[2]);

  p.force_x[0] = 3.0;
  p.force_z[0] = -7.0;
  p.torque_y[0] = 0.25;
  const std::string path = (dir.path / "plane.dump").string();
  write_lammps_dump(path, p, d.box, 5);
  std::ifstream in(path);
  std::string line;
  for (int k = 0; k < 5; ++k) std::getline(in, line);
  CHECK(line == "ITEM: BOX BOUNDS pp ss pp");
  std::getline(in, line);
  std::getline(in, line);
  CHECK(line == "-1.5 3.25");  // the z extent of the disk centres, as LAMMPS's y bounds
  std::getline(in, line);
  CHECK(line == "-0.5 0.5");
  std::getline(in, line);
  std::getline(in, line);
  CHECK(line == "1 1 1.5 3.25 0 0.5 -0.25 0 0 0 2 3 -7 0 0 0 -0.25 0.5 1 0 0");

  // Off the plane: a z or an out-of-plane motion is refused, naming the atom.
  std::string lifted = k_plane;
  lifted.replace(lifted.find("5 0.5 0 0 0 0"), 13, "5 0.5 0.1 0 0 0");
  CHECK_THROWS_WITH_AS(read_lammps_data_2d(dir.write("lifted.data", lifted), 2),
                       doctest::Contains("atom 3 has z = 0.1"), std::runtime_error);
  std::string tumbling = k_plane;
  tumbling.replace(tumbling.find("2 -1 3 0 0 0 -0.5"), 17, "2 -1 3 0 1 0 -0.5");
  CHECK_THROWS_WITH_AS(read_lammps_data_2d(dir.write("tumbling.data", tumbling), 2),
                       doctest::Contains("atom 2 moves out of the 2D plane"), std::runtime_error);
}
