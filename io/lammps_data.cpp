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

// Moves to the next non-blank line; false at the end of the file.
bool skip_blank_lines(LineReader& r) {
  while (r.next()) {
    if (!r.blank()) return true;
  }
  return false;
}

// Header: every non-blank line up to the first section keyword starts with a number. Returns
// whether a section keyword follows (false: the file ends in the header).
bool read_header(LineReader& r, Header& h) {
  while (skip_blank_lines(r)) {
    double number = 0.0;
    if (!parse_whole(r.tokens()[0], number)) return true;
    parse_header_line(r, h);
  }
  return false;
}

void check_header_complete(const LineReader& r, const Header& h, std::size_t header_end) {
  if (h.atoms < 0) r.fail_at(header_end, "expected an 'N atoms' line in the header");
  if (h.atom_types < 0) r.fail_at(header_end, "expected an 'N atom types' line in the header");
  if (!h.has_x || !h.has_y) r.fail_at(header_end, "expected 'xlo xhi' and 'ylo yhi' lines in the header");
}

void check_frozen_type(int frozen_type, const Header& h, const std::string& path) {
  if (frozen_type < 0 || frozen_type > h.atom_types)
    throw std::invalid_argument("frozen type " + std::to_string(frozen_type) + " is not among the " +
                                std::to_string(h.atom_types) + " atom types of " + path + " (0: none)");
}

// A header may claim any count: before reserving for it, the file must be long enough to hold
// that many Atoms lines (7 numbers, at least 14 bytes each) and the memory must be there.
void check_room_for_atoms(const LineReader& r, const Header& h, std::size_t header_end, const std::string& path) {
  std::error_code size_error;
  const auto file_bytes = std::filesystem::file_size(path, size_error);
  constexpr double k_min_atom_line_bytes = 14.0;
  if (!size_error && static_cast<double>(h.atoms) * k_min_atom_line_bytes > static_cast<double>(file_bytes))
    r.fail_at(header_end, "the header declares " + std::to_string(h.atoms) + " atoms, which need at least " +
                              std::to_string(static_cast<std::uint64_t>(static_cast<double>(h.atoms) * k_min_atom_line_bytes)) +
                              " bytes of Atoms lines; the file has " + std::to_string(file_bytes) + " bytes");
  check_memory_for(static_cast<double>(h.atoms), k_simulation_bytes_per_particle,
                   path + ": a simulation of its " + std::to_string(h.atoms) + " atoms");
}

// The box, origin and atom types the header gives, and no particles yet.
LammpsData data_of_header(const Header& h, bool plane) {
  LammpsData out;
  out.box = PeriodicBox(h.x_hi - h.x_lo, plane ? 1.0 : h.y_hi - h.y_lo);
  out.origin_x = h.x_lo;
  out.origin_y = h.y_lo;
  out.z_lo = h.z_lo;
  out.z_hi = h.z_hi;
  out.atom_types = h.atom_types;
  return out;
}

void check_atom_style(const LineReader& r) {
  std::string style(r.comment());
  style.erase(0, style.find_first_not_of(" \t"));
  style.erase(style.find_last_not_of(" \t") + 1);
  if (!style.empty() && style != "sphere")
    r.fail("Atoms section is for atom style " + in_quotes(style) + ", this reader reads atom style sphere");
}

// The first Atoms line sets the number of columns (7, or 10 with image flags); every other line
// must have as many.
void check_atom_columns(const LineReader& r, std::size_t& columns) {
  const auto& t = r.tokens();
  if (columns == 0) {
    if (t.size() != 7 && t.size() != 10)
      r.fail("expected 10 columns in Atoms (id type diameter density x y z ix iy iz, image flags optional), got " +
             std::to_string(t.size()));
    columns = t.size();
  } else if (t.size() != columns) {
    r.fail("expected " + std::to_string(columns) + " columns in Atoms, got " + std::to_string(t.size()));
  }
}

// One Atoms line as written, before wrapping into the box.
struct AtomLine {
  std::uint32_t id = 0;
  int type = 0;
  double diameter = 0.0, density = 0.0, x = 0.0, y = 0.0, z = 0.0;
  std::int32_t ix = 0, iy = 0;
};

void read_image_flags(const LineReader& r, AtomLine& a) {
  const std::int64_t jx = integer_at(r, 7, "image flag ix"), jy = integer_at(r, 8, "image flag iy");
  integer_at(r, 9, "image flag iz");  // z is not periodic: checked for form, not used
  constexpr std::int64_t k_image_limit = std::numeric_limits<std::int32_t>::max() / 2;
  if (std::llabs(jx) > k_image_limit || std::llabs(jy) > k_image_limit) r.fail("image flag out of range");
  a.ix = static_cast<std::int32_t>(jx);
  a.iy = static_cast<std::int32_t>(jy);
}

AtomLine parse_atom_line(const LineReader& r, std::size_t columns, int atom_types) {
  const auto& t = r.tokens();
  AtomLine a;
  a.id = atom_id_at(r, 0);
  const std::int64_t ty = integer_at(r, 1, "atom type");
  if (ty < 1 || ty > atom_types)
    r.fail("expected an atom type in [1, " + std::to_string(atom_types) + "], got " + std::to_string(ty));
  a.type = static_cast<int>(ty);
  a.diameter = real_at(r, 2, "diameter");
  a.density = real_at(r, 3, "density");
  if (!(a.diameter > 0.0)) r.fail("expected a diameter > 0 (point particles are not supported), got " + in_quotes(t[2]));
  if (!(a.density > 0.0)) r.fail("expected a density > 0, got " + in_quotes(t[3]));
  a.x = real_at(r, 4, "x");
  a.y = real_at(r, 5, "y");
  a.z = real_at(r, 6, "z");
  if (columns == 10) read_image_flags(r, a);
  return a;
}

// Reads the sections after the header (Atoms, and Velocities after it) into `out`, keeping each
// atom's type for the freezing that follows.
class SectionReader {
 public:
  SectionReader(LineReader& r, const Header& h, bool plane, LammpsData& out)
      : r_(r), h_(h), plane_(plane), out_(out), n_(static_cast<std::size_t>(h.atoms)) {
    slot_of_id_.reserve(n_);
  }

  // at_keyword: the current line is the first section keyword (false: the file has no sections).
  void read(bool at_keyword) {
    while (at_keyword) {
      read_section();
      at_keyword = skip_blank_lines(r_);
    }
    if (!seen_atoms_) r_.fail_at(r_.line(), "expected an Atoms section with " + std::to_string(n_) + " atoms");
  }

  const std::vector<int>& types() const { return type_; }

 private:
  void read_section() {
    const std::string_view keyword = r_.tokens()[0];
    double number = 0.0;
    if (!last_section_.empty() && parse_whole(keyword, number))
      r_.fail("more lines in the " + last_section_ + " section than the " + std::to_string(n_) +
              " atoms the header declares");
    if (r_.tokens().size() != 1) r_.fail("expected a section keyword alone on its line, got " + in_quotes(keyword) + " and more");
    last_section_ = std::string(keyword);
    if (keyword == "Atoms")
      read_atoms();
    else if (keyword == "Velocities")
      read_velocities();
    else
      r_.fail("unknown section " + in_quotes(keyword) + " (this reader knows Atoms and Velocities)");
  }

  // Reads the `count` lines of a section: blank lines may follow the keyword, then the lines must
  // come without a gap.
  template <class PerLine>
  void read_section_lines(const char* name, PerLine&& per_line) {
    std::size_t done = 0;
    while (done < n_) {
      auto short_by = [&](const char* where) {
        return std::string(where) + ": the " + name + " section ends after " + std::to_string(done) +
               " lines, the header declares " + std::to_string(n_) + " atoms";
      };
      if (!r_.next()) r_.fail(short_by("end of file"));
      if (r_.blank()) {
        if (done == 0) continue;
        r_.fail(short_by("blank line"));
      }
      per_line();
      ++done;
    }
  }

  void read_atoms() {
    if (seen_atoms_) r_.fail("second Atoms section");
    seen_atoms_ = true;
    check_atom_style(r_);
    std::size_t columns = 0;
    out_.particles.for_each_column([&](auto& column) { column.reserve(n_); });
    type_.reserve(n_);
    line_of_slot_.reserve(n_);
    read_section_lines("Atoms", [&] { read_atom(columns); });
  }

  void read_atom(std::size_t& columns) {
    check_atom_columns(r_, columns);
    AtomLine a = parse_atom_line(r_, columns, h_.atom_types);
    wrap_periodic(r_, a.x, a.ix, h_.x_lo, out_.box.length_x, "x");
    if (plane_)
      a.iy = 0;
    else
      wrap_periodic(r_, a.y, a.iy, h_.y_lo, out_.box.length_y, "y");
    add_atom(a);
  }

  void add_atom(const AtomLine& a) {
    ParticleColumns<3>& p = out_.particles;
    const auto [it, fresh] = slot_of_id_.try_emplace(a.id, static_cast<ParticleIndex>(p.size()));
    if (!fresh)
      r_.fail("duplicate atom id " + std::to_string(a.id) + " (first on line " +
              std::to_string(line_of_slot_[it->second]) + ")");
    const double mass = a.density * std::numbers::pi * a.diameter * a.diameter * a.diameter / 6.0;
    const ParticleIndex i = p.add(ParticleId{a.id}, a.x, a.y, a.z, a.diameter, mass);
    p.image_x[i] = a.ix;
    p.image_y[i] = a.iy;
    type_.push_back(a.type);
    line_of_slot_.push_back(r_.line());
  }

  void read_velocities() {
    if (!seen_atoms_) r_.fail("Velocities section before the Atoms section");
    if (seen_velocities_) r_.fail("second Velocities section");
    seen_velocities_ = true;
    std::vector<std::size_t> velocity_line(n_, 0);
    read_section_lines("Velocities", [&] { read_velocity(velocity_line); });
  }

  // velocity_line: the line each slot's velocity was read from (0: none yet).
  void read_velocity(std::vector<std::size_t>& velocity_line) {
    const auto& t = r_.tokens();
    if (t.size() != 7)
      r_.fail("expected 7 columns in Velocities (id vx vy vz wx wy wz), got " + std::to_string(t.size()));
    const std::uint32_t id = atom_id_at(r_, 0);
    const auto it = slot_of_id_.find(id);
    if (it == slot_of_id_.end()) r_.fail("atom id " + std::to_string(id) + " in Velocities is not in Atoms");
    const ParticleIndex i = it->second;
    if (velocity_line[i] != 0)
      r_.fail("duplicate atom id " + std::to_string(id) + " in Velocities (first on line " +
              std::to_string(velocity_line[i]) + ")");
    velocity_line[i] = r_.line();
    ParticleColumns<3>& p = out_.particles;
    p.vel_x[i] = real_at(r_, 1, "vx");
    p.vel_y[i] = real_at(r_, 2, "vy");
    p.vel_z[i] = real_at(r_, 3, "vz");
    p.omega_x[i] = real_at(r_, 4, "wx");
    p.omega_y[i] = real_at(r_, 5, "wy");
    p.omega_z[i] = real_at(r_, 6, "wz");
  }

  LineReader& r_;
  const Header& h_;
  bool plane_;
  LammpsData& out_;
  std::size_t n_;
  std::vector<int> type_;
  std::vector<std::size_t> line_of_slot_;
  std::unordered_map<std::uint32_t, ParticleIndex> slot_of_id_;
  bool seen_atoms_ = false, seen_velocities_ = false;
  std::string last_section_;
};

void freeze_type(LammpsData& out, const std::vector<int>& type, int frozen_type) {
  ParticleColumns<3>& p = out.particles;
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (frozen_type == 0 || type[i] != frozen_type) continue;
    const bool moving = p.vel_x[i] != 0.0 || p.vel_y[i] != 0.0 || p.vel_z[i] != 0.0 || p.omega_x[i] != 0.0 ||
                        p.omega_y[i] != 0.0 || p.omega_z[i] != 0.0;
    if (moving) ++out.frozen_with_velocity;
    p.freeze(static_cast<ParticleIndex>(i));
    ++out.frozen;
  }
}

// The reader of both dimensions, in LAMMPS's frame. plane: a `dimension 2` file, whose y is open
// (kept as written, its image flag ignored) and whose box is L_x by 1.
LammpsData read_data_file(const std::string& path, int frozen_type, bool plane) {
  LineReader r(path);
  if (!r.next()) throw std::runtime_error(path + ":1: expected a title line, the file is empty");
  Header h;
  const bool at_keyword = read_header(r, h);
  const std::size_t header_end = r.line();
  check_header_complete(r, h, header_end);
  check_frozen_type(frozen_type, h, path);
  check_room_for_atoms(r, h, header_end, path);
  LammpsData out = data_of_header(h, plane);
  SectionReader sections(r, h, plane, out);
  sections.read(at_keyword);
  freeze_type(out, sections.types(), frozen_type);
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
