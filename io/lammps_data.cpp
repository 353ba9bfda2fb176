#include "io/lammps_data.hpp"

#include "io/atomic_file.hpp"
#include "io/memory_budget.hpp"


#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <numbers>
#include <numeric>
#include <stdexcept>
#include <string_view>
#include <unordered_map>
#include <vector>

namespace dem {
namespace {

// Reads a file line by line, dropping a trailing '\r' (data.chute has CRLF line ends), and names
// the file and line in every error.
class LineReader {
 public:
  explicit LineReader(const std::string& path) : path_(path), in_(path) {
    if (!in_) throw std::runtime_error(path + ": cannot open: " + std::strerror(errno));
  }

  bool next() {
    if (!std::getline(in_, raw_)) {
      if (in_.bad()) fail("read error");
      return false;
    }
    ++line_;
    if (!raw_.empty() && raw_.back() == '\r') raw_.pop_back();
    const std::size_t hash = raw_.find('#');
    content_ = std::string_view(raw_).substr(0, hash);
    comment_ = hash == std::string::npos ? std::string_view{} : std::string_view(raw_).substr(hash + 1);
    split();
    return true;
  }

  const std::vector<std::string_view>& tokens() const { return tokens_; }
  bool blank() const { return tokens_.empty(); }
  std::string_view comment() const { return comment_; }
  std::size_t line() const { return line_; }

  [[noreturn]] void fail(const std::string& what) const { fail_at(line_, what); }
  [[noreturn]] void fail_at(std::size_t line, const std::string& what) const {
    throw std::runtime_error(path_ + ":" + std::to_string(line) + ": " + what);
  }

 private:
  void split() {
    tokens_.clear();
    std::size_t i = 0;
    while (i < content_.size()) {
      while (i < content_.size() && (content_[i] == ' ' || content_[i] == '\t')) ++i;
      const std::size_t start = i;
      while (i < content_.size() && content_[i] != ' ' && content_[i] != '\t') ++i;
      if (i > start) tokens_.push_back(content_.substr(start, i - start));
    }
  }

  std::string path_;
  std::ifstream in_;
  std::string raw_;
  std::string_view content_, comment_;
  std::vector<std::string_view> tokens_;
  std::size_t line_ = 0;
};

template <class T>
bool parse_whole(std::string_view token, T& out) {
  const char* end = token.data() + token.size();
  const auto [ptr, ec] = std::from_chars(token.data(), end, out);
  return ec == std::errc{} && ptr == end;
}

std::string in_quotes(std::string_view s) {
  std::string q(1, '\'');
  q.append(s);
  q.push_back('\'');
  return q;
}

// The i-th token as a finite double, or an error naming the column.
double real_at(const LineReader& r, std::size_t i, const char* column) {
  double v = 0.0;
  if (!parse_whole(r.tokens()[i], v) || !std::isfinite(v))
    r.fail(std::string("expected a finite number for ") + column + ", got " + in_quotes(r.tokens()[i]));
  return v;
}

std::int64_t integer_at(const LineReader& r, std::size_t i, const char* column) {
  std::int64_t v = 0;
  if (!parse_whole(r.tokens()[i], v))
    r.fail(std::string("expected an integer for ") + column + ", got " + in_quotes(r.tokens()[i]));
  return v;
}

// LAMMPS's default atom id type is a 32-bit signed integer with ids >= 1.
std::uint32_t atom_id_at(const LineReader& r, std::size_t i) {
  const std::int64_t id = integer_at(r, i, "atom id");
  if (id < 1 || id > std::numeric_limits<std::int32_t>::max())
    r.fail("atom id must be in [1, 2^31 - 1], got " + std::to_string(id));
  return static_cast<std::uint32_t>(id);
}

// Shifts a periodic coordinate by the box origin and brings it into [0, length), counting wraps.
void wrap_periodic(const LineReader& r, double& x, std::int32_t& image, double origin, double length,
                   const char* axis) {
  x -= origin;
  const double k = std::floor(x / length);
  if (std::fabs(k) > 1e6) r.fail(std::string(axis) + " lies more than 10^6 box lengths outside the box");
  x -= k * length;
  image += static_cast<std::int32_t>(k);
  if (x >= length) {
    x -= length;
    ++image;
  }
  if (x < 0.0) {
    x += length;
    --image;
    if (x >= length) x = 0.0;  // -tiny + L rounds to L
  }
}

struct Header {
  std::int64_t atoms = -1;
  int atom_types = -1;
  bool has_x = false, has_y = false, has_z = false;
  double x_lo = 0, x_hi = 0, y_lo = 0, y_hi = 0, z_lo = 0, z_hi = 0;
};

// One header line (its first token is a number). Returns false if it is not a header line.
void parse_header_line(const LineReader& r, Header& h) {
  const auto& t = r.tokens();
  auto bounds = [&](double& lo, double& hi, bool& seen, const char* name) {
    if (seen) r.fail(std::string("second '") + name + "' line");
    lo = real_at(r, 0, name);
    hi = real_at(r, 1, name);
    if (!(hi > lo)) r.fail(std::string("expected lo < hi in '") + name + "'");
    seen = true;
  };
  if (t.size() == 2 && t[1] == "atoms") {
    if (h.atoms >= 0) r.fail("second 'atoms' line");
    h.atoms = integer_at(r, 0, "the atom count");
    if (h.atoms < 1 || h.atoms > std::numeric_limits<std::int32_t>::max())
      r.fail("expected a positive atom count below 2^31, got " + std::to_string(h.atoms));
  } else if (t.size() == 3 && t[1] == "atom" && t[2] == "types") {
    if (h.atom_types >= 0) r.fail("second 'atom types' line");
    const std::int64_t n = integer_at(r, 0, "the number of atom types");
    if (n < 1 || n > 1000000) r.fail("expected a positive number of atom types, got " + std::to_string(n));
    h.atom_types = static_cast<int>(n);
  } else if (t.size() == 4 && t[2] == "xlo" && t[3] == "xhi") {
    bounds(h.x_lo, h.x_hi, h.has_x, "xlo xhi");
  } else if (t.size() == 4 && t[2] == "ylo" && t[3] == "yhi") {
    bounds(h.y_lo, h.y_hi, h.has_y, "ylo yhi");
  } else if (t.size() == 4 && t[2] == "zlo" && t[3] == "zhi") {
    bounds(h.z_lo, h.z_hi, h.has_z, "zlo zhi");
  } else if (t.size() == 6 && t[3] == "xy" && t[4] == "xz" && t[5] == "yz") {
    r.fail("triclinic boxes (xy xz yz) are not supported: the chute box is orthogonal");
  } else {
    r.fail("unsupported header line (expected 'N atoms', 'N atom types' or 'lo hi xlo xhi' and the like for y, z)");
  }
}

// The reader of both dimensions, in LAMMPS's frame. plane: a `dimension 2` file, whose y is open
// (kept as written, its image flag ignored) and whose box is L_x by 1.
LammpsData read_data_file(const std::string& path, int frozen_type, bool plane) {
  LineReader r(path);
  if (!r.next()) throw std::runtime_error(path + ":1: expected a title line, the file is empty");

  // Header: every non-blank line up to the first section keyword starts with a number.
  Header h;
  bool in_body = false;
  while (r.next()) {
    if (r.blank()) continue;
    double number = 0.0;
    if (!parse_whole(r.tokens()[0], number)) {
      in_body = true;
      break;
    }
    parse_header_line(r, h);
  }
  const std::size_t header_end = r.line();
  if (h.atoms < 0) r.fail_at(header_end, "expected an 'N atoms' line in the header");
  if (h.atom_types < 0) r.fail_at(header_end, "expected an 'N atom types' line in the header");
  if (!h.has_x || !h.has_y) r.fail_at(header_end, "expected 'xlo xhi' and 'ylo yhi' lines in the header");
  if (frozen_type < 0 || frozen_type > h.atom_types)
    throw std::invalid_argument("frozen type " + std::to_string(frozen_type) + " is not among the " +
                                std::to_string(h.atom_types) + " atom types of " + path + " (0: none)");

  // A header may claim any count: before reserving for it, the file must be long enough to hold
  // that many Atoms lines (7 numbers, at least 14 bytes each) and the memory must be there.
  std::error_code size_error;
  const auto file_bytes = std::filesystem::file_size(path, size_error);
  constexpr double k_min_atom_line_bytes = 14.0;
  if (!size_error && static_cast<double>(h.atoms) * k_min_atom_line_bytes > static_cast<double>(file_bytes))
    r.fail_at(header_end, "the header declares " + std::to_string(h.atoms) + " atoms, which need at least " +
                              std::to_string(static_cast<std::uint64_t>(h.atoms * k_min_atom_line_bytes)) +
                              " bytes of Atoms lines; the file has " + std::to_string(file_bytes) + " bytes");
  check_memory_for(static_cast<double>(h.atoms), k_simulation_bytes_per_particle,
                   path + ": a simulation of its " + std::to_string(h.atoms) + " atoms");

  LammpsData out;
  out.box = PeriodicBox(h.x_hi - h.x_lo, plane ? 1.0 : h.y_hi - h.y_lo);
  out.origin_x = h.x_lo;
  out.origin_y = h.y_lo;
  out.z_lo = h.z_lo;
  out.z_hi = h.z_hi;
  out.atom_types = h.atom_types;
  const std::size_t n = static_cast<std::size_t>(h.atoms);
  ParticleColumns<3>& p = out.particles;
  std::vector<int> type;
  std::vector<std::size_t> line_of_slot;
  std::unordered_map<std::uint32_t, ParticleIndex> slot_of_id;
  slot_of_id.reserve(n);
  bool seen_atoms = false, seen_velocities = false;
  std::string last_section;

  // Reads the `count` lines of a section: blank lines may follow the keyword, then the lines must
  // come without a gap.
  auto read_section_lines = [&](const char* name, auto&& per_line) {
    std::size_t done = 0;
    while (done < n) {
      auto short_by = [&](const char* where) {
        return std::string(where) + ": the " + name + " section ends after " + std::to_string(done) +
               " lines, the header declares " + std::to_string(n) + " atoms";
      };
      if (!r.next()) r.fail(short_by("end of file"));
      if (r.blank()) {
        if (done == 0) continue;
        r.fail(short_by("blank line"));
      }
      per_line();
      ++done;
    }
  };

  while (in_body) {
    const std::string_view keyword = r.tokens()[0];
    double number = 0.0;
    if (!last_section.empty() && parse_whole(keyword, number))
      r.fail("more lines in the " + last_section + " section than the " + std::to_string(n) +
             " atoms the header declares");
    if (r.tokens().size() != 1) r.fail("expected a section keyword alone on its line, got " + in_quotes(keyword) + " and more");
    last_section = std::string(keyword);
    if (keyword == "Atoms") {
      if (seen_atoms) r.fail("second Atoms section");
      seen_atoms = true;
      std::string style(r.comment());
      style.erase(0, style.find_first_not_of(" \t"));
      style.erase(style.find_last_not_of(" \t") + 1);
      if (!style.empty() && style != "sphere")
        r.fail("Atoms section is for atom style " + in_quotes(style) + ", this reader reads atom style sphere");
      std::size_t columns = 0;
      p.for_each_column([&](auto& column) { column.reserve(n); });
      type.reserve(n);
      line_of_slot.reserve(n);
      read_section_lines("Atoms", [&] {
        const auto& t = r.tokens();
        if (columns == 0) {
          if (t.size() != 7 && t.size() != 10)
            r.fail("expected 10 columns in Atoms (id type diameter density x y z ix iy iz, image flags optional), got " +
                   std::to_string(t.size()));
          columns = t.size();
        } else if (t.size() != columns) {
          r.fail("expected " + std::to_string(columns) + " columns in Atoms, got " + std::to_string(t.size()));
        }
        const std::uint32_t id = atom_id_at(r, 0);
        const std::int64_t ty = integer_at(r, 1, "atom type");
        if (ty < 1 || ty > h.atom_types)
          r.fail("expected an atom type in [1, " + std::to_string(h.atom_types) + "], got " + std::to_string(ty));
        const double diameter = real_at(r, 2, "diameter");
        const double density = real_at(r, 3, "density");
        if (!(diameter > 0.0)) r.fail("expected a diameter > 0 (point particles are not supported), got " + in_quotes(t[2]));
        if (!(density > 0.0)) r.fail("expected a density > 0, got " + in_quotes(t[3]));
        double x = real_at(r, 4, "x"), y = real_at(r, 5, "y");
        const double z = real_at(r, 6, "z");
        std::int32_t ix = 0, iy = 0;
        if (columns == 10) {
          const std::int64_t jx = integer_at(r, 7, "image flag ix"), jy = integer_at(r, 8, "image flag iy");
          integer_at(r, 9, "image flag iz");  // z is not periodic: checked for form, not used
          constexpr std::int64_t k_image_limit = std::numeric_limits<std::int32_t>::max() / 2;
          if (std::llabs(jx) > k_image_limit || std::llabs(jy) > k_image_limit) r.fail("image flag out of range");
          ix = static_cast<std::int32_t>(jx);
          iy = static_cast<std::int32_t>(jy);
        }
        wrap_periodic(r, x, ix, h.x_lo, out.box.length_x, "x");
        if (plane)
          iy = 0;
        else
          wrap_periodic(r, y, iy, h.y_lo, out.box.length_y, "y");
        const auto [it, fresh] = slot_of_id.try_emplace(id, static_cast<ParticleIndex>(p.size()));
        if (!fresh)
          r.fail("duplicate atom id " + std::to_string(id) + " (first on line " +
                 std::to_string(line_of_slot[it->second]) + ")");
        const double mass = density * std::numbers::pi * diameter * diameter * diameter / 6.0;
        const ParticleIndex i = p.add(ParticleId{id}, x, y, z, diameter, mass);
        p.image_x[i] = ix;
        p.image_y[i] = iy;
        type.push_back(static_cast<int>(ty));
        line_of_slot.push_back(r.line());
      });
    } else if (keyword == "Velocities") {
      if (!seen_atoms) r.fail("Velocities section before the Atoms section");
      if (seen_velocities) r.fail("second Velocities section");
      seen_velocities = true;
      std::vector<std::size_t> velocity_line(n, 0);
      read_section_lines("Velocities", [&] {
        const auto& t = r.tokens();
        if (t.size() != 7)
          r.fail("expected 7 columns in Velocities (id vx vy vz wx wy wz), got " + std::to_string(t.size()));
        const std::uint32_t id = atom_id_at(r, 0);
        const auto it = slot_of_id.find(id);
        if (it == slot_of_id.end()) r.fail("atom id " + std::to_string(id) + " in Velocities is not in Atoms");
        const ParticleIndex i = it->second;
        if (velocity_line[i] != 0)
          r.fail("duplicate atom id " + std::to_string(id) + " in Velocities (first on line " +
                 std::to_string(velocity_line[i]) + ")");
        velocity_line[i] = r.line();
        p.vel_x[i] = real_at(r, 1, "vx");
        p.vel_y[i] = real_at(r, 2, "vy");
        p.vel_z[i] = real_at(r, 3, "vz");
        p.omega_x[i] = real_at(r, 4, "wx");
        p.omega_y[i] = real_at(r, 5, "wy");
        p.omega_z[i] = real_at(r, 6, "wz");
      });
    } else {
      r.fail("unknown section " + in_quotes(keyword) + " (this reader knows Atoms and Velocities)");
    }
    in_body = false;
    while (r.next()) {
      if (r.blank()) continue;
      in_body = true;
      break;
    }
  }
  if (!seen_atoms) r.fail_at(r.line(), "expected an Atoms section with " + std::to_string(n) + " atoms");

  for (std::size_t i = 0; i < p.size(); ++i) {
    if (frozen_type == 0 || type[i] != frozen_type) continue;
    const bool moving = p.vel_x[i] != 0.0 || p.vel_y[i] != 0.0 || p.vel_z[i] != 0.0 || p.omega_x[i] != 0.0 ||
                        p.omega_y[i] != 0.0 || p.omega_z[i] != 0.0;
    if (moving) ++out.frozen_with_velocity;
    p.freeze(static_cast<ParticleIndex>(i));
    ++out.frozen;
  }
  return out;
}

// LAMMPS's 2D frame from ours: our (a, b, c) is LAMMPS's (a, c, -b); in 3D the frames are one.
template <int Dim>
Vec3 to_lammps_frame(double a, double b, double c) {
  if constexpr (Dim == 3) return {a, b, c};
  return {a, c, 0.0 - b};  // not -b: a zero y must stay +0, not print as "-0"
}

template <int Dim>
void write_dump(const std::string& path, const ParticleColumns<Dim>& p, const PeriodicBox& box, std::uint64_t step) {
  const std::size_t n = p.size();
  std::vector<ParticleIndex> by_id(n);
  std::iota(by_id.begin(), by_id.end(), ParticleIndex{0});
  std::sort(by_id.begin(), by_id.end(), [&](ParticleIndex a, ParticleIndex b) { return p.id[a] < p.id[b]; });
  double z_min = 0.0, z_max = 0.0;
  if (n > 0) {
    const auto [lo, hi] = std::minmax_element(p.pos_z.begin(), p.pos_z.end());
    z_min = *lo;
    z_max = *hi;
  }

  std::string text;
  text.reserve(512 + n * 17 * 25);
  char buf[1024];
  auto emit = [&](int len) {
    if (len < 0 || static_cast<std::size_t>(len) >= sizeof buf) throw std::runtime_error(path + ": formatting failed");
    text.append(buf, static_cast<std::size_t>(len));
  };
  // LAMMPS atom ids start at 1: a scene numbered from 0 is written shifted by one, as the export does.
  const std::uint32_t id_offset = n > 0 && p.id[by_id.front()].value == 0 ? 1 : 0;
  emit(std::snprintf(buf, sizeof buf, "ITEM: TIMESTEP\n%llu\nITEM: NUMBER OF ATOMS\n%zu\n",
                     static_cast<unsigned long long>(step), n));
  if constexpr (Dim == 3)
    emit(std::snprintf(buf, sizeof buf, "ITEM: BOX BOUNDS pp pp ss\n%.17g %.17g\n%.17g %.17g\n%.17g %.17g\n", 0.0,
                       box.length_x, 0.0, box.length_y, z_min, z_max));
  else
    emit(std::snprintf(buf, sizeof buf, "ITEM: BOX BOUNDS pp ss pp\n%.17g %.17g\n%.17g %.17g\n%.17g %.17g\n", 0.0,
                       box.length_x, z_min, z_max, -0.5, 0.5));
  text += "ITEM: ATOMS id type x y z vx vy vz omegax omegay omegaz fx fy fz tqx tqy tqz radius ix iy iz\n";
  for (const ParticleIndex i : by_id) {
    const Vec3 x = to_lammps_frame<Dim>(p.pos_x[i], p.pos_y[i], p.pos_z[i]);
    const Vec3 v = to_lammps_frame<Dim>(p.vel_x[i], p.vel_y[i], p.vel_z[i]);
    const Vec3 w = to_lammps_frame<Dim>(p.omega_x[i], p.omega_y[i], p.omega_z[i]);
    const Vec3 f = to_lammps_frame<Dim>(p.force_x[i], p.force_y[i], p.force_z[i]);
    const Vec3 t = to_lammps_frame<Dim>(p.torque_x[i], p.torque_y[i], p.torque_z[i]);
    emit(std::snprintf(buf, sizeof buf,
                       "%u %d %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g "
                       "%.17g %.17g %d %d 0\n",
                       p.id[i].value + id_offset, p.frozen[i] ? 2 : 1, x.x, x.y, x.z, v.x, v.y, v.z, w.x, w.y, w.z, f.x,
                       f.y, f.z, t.x, t.y, t.z, p.radius[i], p.image_x[i], Dim == 3 ? p.image_y[i] : 0));
  }
  write_file_atomically(path, text);
}

}  // namespace

LammpsData read_lammps_data(const std::string& path, int frozen_type) { return read_data_file(path, frozen_type, false); }

LammpsPlaneData read_lammps_data_2d(const std::string& path, int frozen_type) {
  LammpsData d = read_data_file(path, frozen_type, true);
  const ParticleColumns<3>& q = d.particles;
  LammpsPlaneData out;
  out.box = d.box;
  out.origin_x = d.origin_x;
  out.atom_types = d.atom_types;
  out.frozen = d.frozen;
  out.frozen_with_velocity = d.frozen_with_velocity;
  ParticleColumns<2>& p = out.particles;
  p.for_each_column([&](auto& column) { column.reserve(q.size()); });
  for (std::size_t k = 0; k < q.size(); ++k) {
    const std::string atom = path + ": atom " + std::to_string(q.id[k].value);
    if (q.pos_z[k] != 0.0) throw std::runtime_error(atom + " has z = " + std::to_string(q.pos_z[k]) + ", off the 2D plane");
    if (q.vel_z[k] != 0.0 || q.omega_x[k] != 0.0 || q.omega_y[k] != 0.0)
      throw std::runtime_error(atom + " moves out of the 2D plane (vz, wx or wy is not 0)");
    // LAMMPS (x, y, z) is our (x, z, -y): our y position and velocity are 0, our omega_y is -wz.
    const ParticleIndex i = p.add(q.id[k], q.pos_x[k], 0.0, q.pos_y[k], 2.0 * q.radius[k], q.mass[k]);
    p.image_x[i] = q.image_x[k];
    p.vel_x[i] = q.vel_x[k];
    p.vel_z[i] = q.vel_y[k];
    p.omega_y[i] = 0.0 - q.omega_z[k];
    if (q.frozen[k]) p.freeze(i);
  }
  return out;
}

void write_lammps_dump(const std::string& path, const ParticleColumns<3>& p, const PeriodicBox& box,
                       std::uint64_t step) {
  write_dump(path, p, box, step);
}

void write_lammps_dump(const std::string& path, const ParticleColumns<2>& p, const PeriodicBox& box,
                       std::uint64_t step) {
  write_dump(path, p, box, step);
}

}  // namespace dem
