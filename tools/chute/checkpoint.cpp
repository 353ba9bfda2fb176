#include "tools/chute/checkpoint.hpp"

#include <zlib.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iterator>
#include <sstream>
#include <limits>
#include <type_traits>

#include "io/atomic_file.hpp"

namespace dem {
namespace {

// Numbers are stored as the writer's memory holds them; the byte-order mark and the value 1.0 in
// the header let a reader with another byte order or floating-point format refuse the file
// rather than misread it.
static_assert(std::numeric_limits<double>::is_iec559, "checkpoints store IEEE 754 doubles");
static_assert(sizeof(ParticleId) == 4 && std::is_trivially_copyable_v<ParticleId>);

constexpr std::string_view k_magic{"DEM-CKPT", 8};
constexpr std::string_view k_xz_magic{"\xFD" "7zXZ\0", 6};
constexpr std::uint32_t k_byte_order_mark = 0x01020304;
constexpr double k_float_check = 1.0;
// Header offsets (docs/checkpoint.md).
constexpr std::size_t k_at_byte_order = 8, k_at_version = 12, k_at_float_check = 16, k_at_dimension = 24,
                      k_at_payload_bytes = 28, k_at_checksum = 36, k_header_bytes = 40;

template <class T>
T load(std::string_view bytes, std::size_t at) {
  T value;
  std::memcpy(&value, bytes.data() + at, sizeof(T));
  return value;
}

template <class T>
void store(std::string& bytes, std::size_t at, const T& value) {
  std::memcpy(bytes.data() + at, &value, sizeof(T));
}

// The CRC covers the header before the checksum field and the whole payload, so that a dimension
// flipped between 2 and 3 is caught like a flipped particle position (any other dimension, and a
// length that does not match the file's size, are refused before the sum).
std::uint32_t file_checksum(std::string_view file_bytes) {
  return crc32(file_bytes.substr(k_header_bytes), crc32(file_bytes.substr(0, k_at_checksum)));
}

class ByteWriter {
 public:
  template <class T>
  void put(const T& value) {
    static_assert(std::is_trivially_copyable_v<T>);
    bytes_.append(reinterpret_cast<const char*>(&value), sizeof(T));
  }
  void put_bytes(const void* data, std::size_t size) { bytes_.append(static_cast<const char*>(data), size); }

  // A section is a 4-character tag, its body length (u64) and its body, written by `body`.
  template <class F>
  void section(std::string_view tag, F&& body) {
    put_bytes(tag.data(), 4);
    const std::size_t length_at = bytes_.size();
    put<std::uint64_t>(0);
    body();
    store<std::uint64_t>(bytes_, length_at, bytes_.size() - length_at - sizeof(std::uint64_t));
  }

  std::string& bytes() { return bytes_; }

 private:
  std::string bytes_;
};

// Reads what ByteWriter wrote. Past the checksum a malformed layout means a writer bug or a forged
// file, not disk damage; it is still reported, never read out of bounds.
class ByteReader {
 public:
  ByteReader(std::string_view bytes, const std::filesystem::path& file, std::string where)
      : rest_(bytes), file_(file), where_(std::move(where)) {}

  template <class T>
  T take() {
    return load<T>(take_bytes(sizeof(T)), 0);
  }
  std::string_view take_bytes(std::uint64_t size) {
    if (size > rest_.size())
      throw CheckpointError(file_, "malformed: " + where_ + " needs " + std::to_string(size) + " more bytes, has " +
                                       std::to_string(rest_.size()));
    const std::string_view taken = rest_.substr(0, static_cast<std::size_t>(size));
    rest_.remove_prefix(static_cast<std::size_t>(size));
    return taken;
  }
  std::string_view take_rest() { return take_bytes(rest_.size()); }
  // `count` items of `item_bytes` each; the count is checked before it is multiplied.
  std::string_view take_items(std::uint64_t count, std::size_t item_bytes) {
    if (count > rest_.size() / item_bytes)
      throw CheckpointError(file_, "malformed: " + where_ + " claims " + std::to_string(count) + " items of " +
                                       std::to_string(item_bytes) + " bytes, has " + std::to_string(rest_.size()) +
                                       " bytes");
    return take_bytes(count * item_bytes);
  }
  ByteReader section(std::string_view tag) {
    const std::string_view found = take_bytes(4);
    if (found != tag)
      throw CheckpointError(file_, "malformed: expected section '" + std::string(tag) + "', found '" +
                                       std::string(found) + "'");
    const auto length = take<std::uint64_t>();
    return ByteReader(take_bytes(length), file_, "section '" + std::string(tag) + "'");
  }
  void expect_end() const {
    if (!rest_.empty())
      throw CheckpointError(file_, "malformed: " + where_ + " has " + std::to_string(rest_.size()) + " unread bytes");
  }

 private:
  std::string_view rest_;
  const std::filesystem::path& file_;
  std::string where_;
};

template <class Columns>
std::uint32_t column_count() {
  std::uint32_t count = 0;
  Columns{}.for_each_column([&](const auto&) { ++count; });
  return count;
}

// A set of columns (particles, Gear derivatives): u32 column count, then per column u32 value
// size, u64 entries, the values.
template <class Columns>
void put_columns(ByteWriter& out, const Columns& columns) {
  out.put(column_count<Columns>());
  columns.for_each_column([&](const auto& values) {
    using Value = typename std::decay_t<decltype(values)>::value_type;
    static_assert(std::is_trivially_copyable_v<Value>);
    out.put(static_cast<std::uint32_t>(sizeof(Value)));
    out.put(static_cast<std::uint64_t>(values.size()));
    out.put_bytes(values.data(), values.size() * sizeof(Value));
  });
}

template <class Columns>
void take_columns(ByteReader in, Columns& columns, const std::string& kind, const std::filesystem::path& file) {
  if (const auto count = in.take<std::uint32_t>(); count != column_count<Columns>())
    throw CheckpointError(file, "holds " + std::to_string(count) + " " + kind + " columns, this build has " +
                                    std::to_string(column_count<Columns>()));
  std::size_t column = 0;
  columns.for_each_column([&](auto& values) {
    using Value = typename std::decay_t<decltype(values)>::value_type;
    if (const auto value_bytes = in.take<std::uint32_t>(); value_bytes != sizeof(Value))
      throw CheckpointError(file, kind + " column " + std::to_string(column) + " holds " + std::to_string(value_bytes) +
                                      "-byte values, this build reads " + std::to_string(sizeof(Value)) + "-byte ones");
    const auto entries = in.take<std::uint64_t>();
    const std::string_view data = in.take_items(entries, sizeof(Value));
    values.resize(static_cast<std::size_t>(entries));
    if (!data.empty()) std::memcpy(values.data(), data.data(), data.size());  // an empty column may have no storage
    ++column;
  });
  in.expect_end();
}

// Values no run can hold, refused like an out-of-range config value (a checksum only says the file
// is as written, not that what was written makes sense): non-finite state, a radius or mass that is
// not positive, a mobile particle whose inverse mass is not 1 / mass, a frozen particle that moves
// or carries an inverse mass, a frozen flag other than 0 or 1, a disk with a value out of its
// plane, image counts beyond 2^30 (an increment must not overflow).
template <int Dim>
void check_particle_values(const std::filesystem::path& file, const ParticleColumns<Dim>& p) {
  constexpr std::int32_t k_max_image = 1 << 30;
  for (std::size_t i = 0; i < p.size(); ++i) {
    auto refuse = [&](const std::string& what) {
      throw CheckpointError(file, "particle id " + std::to_string(p.id[i].value) + " (slot " + std::to_string(i) +
                                      ") " + what);
    };
    const double state[] = {p.pos_x[i],   p.pos_y[i],   p.pos_z[i],   p.vel_x[i],    p.vel_y[i],    p.vel_z[i],
                            p.omega_x[i], p.omega_y[i], p.omega_z[i], p.force_x[i],  p.force_y[i],  p.force_z[i],
                            p.torque_x[i], p.torque_y[i], p.torque_z[i], p.inv_mass[i], p.inv_inertia[i]};
    for (const double v : state)
      if (!std::isfinite(v)) refuse("has a non-finite position, velocity, spin, force or inverse mass");
    if (!(p.radius[i] > 0.0 && std::isfinite(p.radius[i])))
      refuse("has radius " + std::to_string(p.radius[i]) + " (must be positive)");
    if (!(p.mass[i] > 0.0 && std::isfinite(p.mass[i]))) refuse("has mass " + std::to_string(p.mass[i]) + " (must be positive)");
    if (p.frozen[i] > 1) refuse("has frozen flag " + std::to_string(p.frozen[i]) + " (0 or 1)");
    if (p.frozen[i] == 1 && (p.inv_mass[i] != 0.0 || p.inv_inertia[i] != 0.0))
      refuse("is frozen but has a non-zero inverse mass or inertia");
    if (p.frozen[i] == 0 && !(std::fabs(p.inv_mass[i] * p.mass[i] - 1.0) < 1e-12 && p.inv_inertia[i] > 0.0))
      refuse("is mobile but its inverse mass is not 1 / mass, or its inverse inertia is not positive");
    // Disks move in x-z and spin about y; their other columns stay zero, and the 2D step never
    // writes them (a value there would stay in every output).
    if (Dim == 2 && (p.pos_y[i] != 0.0 || p.vel_y[i] != 0.0 || p.omega_x[i] != 0.0 || p.omega_z[i] != 0.0 ||
                     p.force_y[i] != 0.0 || p.torque_x[i] != 0.0 || p.torque_z[i] != 0.0))
      refuse("is a disk with a value out of its plane (a y position, velocity or force, or a spin or torque "
             "about x or z)");
    if (std::abs(p.image_x[i]) > k_max_image || std::abs(p.image_y[i]) > k_max_image)
      refuse("has image counts (" + std::to_string(p.image_x[i]) + ", " + std::to_string(p.image_y[i]) +
             ") beyond 2^30");
  }
}

// What both the writer and the reader refuse: a checkpoint that could not be resumed from.
template <int Dim>
void check_consistency(const std::filesystem::path& file, const ParticleColumns<Dim>& p,
                       const typename Simulation<Dim>::Resumed& resumed) {
  std::size_t column = 0;
  p.for_each_column([&](const auto& values) {
    if (values.size() != p.size())
      throw CheckpointError(file, "inconsistent column lengths: column " + std::to_string(column) + " has " +
                                      std::to_string(values.size()) + " entries, column 0 (pos_x) has " +
                                      std::to_string(p.size()));
    ++column;
  });
  // Gear columns: none (a velocity Verlet run) or one row per particle.
  column = 0;
  resumed.gear.for_each_column([&](const auto& values) {
    if (values.size() != resumed.gear.size() || (!resumed.gear.empty() && values.size() != p.size()))
      throw CheckpointError(file, "inconsistent column lengths: Gear column " + std::to_string(column) + " has " +
                                      std::to_string(values.size()) + " entries, for " + std::to_string(p.size()) +
                                      " particles");
    ++column;
  });
  check_particle_values<Dim>(file, p);
  const std::vector<CarriedHistory>& history = resumed.history;
  std::vector<ParticleId> ids = p.id;
  std::sort(ids.begin(), ids.end());
  if (const auto twice = std::adjacent_find(ids.begin(), ids.end()); twice != ids.end())
    throw CheckpointError(file, "particle id " + std::to_string(twice->value) + " appears twice");
  for (std::size_t c = 0; c < history.size(); ++c) {
    for (const ParticleId id : {history[c].first, history[c].second})
      if (!std::binary_search(ids.begin(), ids.end(), id))
        throw CheckpointError(file, "history contact " + std::to_string(c) + " names particle id " +
                                        std::to_string(id.value) + ", which is not a particle");
    if (Dim == 2 && history[c].shear.y != 0.0)  // a disk contact's u_t lies in x-z, as its force does
      throw CheckpointError(file, "history contact " + std::to_string(c) + " of disks has u_t out of their plane (y " +
                                      std::to_string(history[c].shear.y) + ")");
  }
}

// Up to `at_most` bytes of the file.
std::string read_bytes(const std::filesystem::path& file, std::uintmax_t at_most) {
  std::error_code error;
  const std::uintmax_t size = std::filesystem::file_size(file, error);
  if (error) throw CheckpointError(file, "cannot be read: " + error.message());
  std::string bytes(static_cast<std::size_t>(std::min(size, at_most)), '\0');
  std::ifstream in(file, std::ios::binary);
  if (!in.read(bytes.data(), static_cast<std::streamsize>(bytes.size())))
    throw CheckpointError(file, "cannot be read (" + std::to_string(bytes.size()) + " bytes expected)");
  return bytes;
}

struct Header {
  std::uint32_t dimension;
  std::uint64_t payload_bytes;
  std::uint32_t checksum;
};

// Magic, byte order and version: what must hold before any other field means anything.
Header parse_header(const std::filesystem::path& file, std::string_view bytes) {
  // The study keeps its checkpoints xz-compressed (checkpoint.bin.xz): say so rather than "foreign".
  if (bytes.substr(0, k_xz_magic.size()) == k_xz_magic)
    throw CheckpointError(file, "an xz-compressed file (the study's saved form of a checkpoint): decompress it first, "
                                "xz -dk " + file.string());
  // A file shorter than the magic that starts like it is a cut checkpoint, not a foreign file.
  if (bytes.substr(0, k_magic.size()) != k_magic.substr(0, std::min(bytes.size(), k_magic.size())))
    throw CheckpointError(file, "not a checkpoint (a foreign file: it does not start with the magic bytes \"" +
                                    std::string(k_magic) + "\")");
  if (bytes.size() < k_header_bytes)
    throw CheckpointError(file, "truncated: expected at least " + std::to_string(k_header_bytes) +
                                    " bytes (the header), found " + std::to_string(bytes.size()));
  if (load<std::uint32_t>(bytes, k_at_byte_order) != k_byte_order_mark ||
      load<double>(bytes, k_at_float_check) != k_float_check)
    throw CheckpointError(file, "written on a machine with another byte order or floating-point format");
  const auto version = load<std::uint32_t>(bytes, k_at_version);
  if (version != k_checkpoint_version)
    throw CheckpointError(file, "unsupported format version " + std::to_string(version) + " (this build reads version " +
                                    std::to_string(k_checkpoint_version) + ")");
  return {load<std::uint32_t>(bytes, k_at_dimension), load<std::uint64_t>(bytes, k_at_payload_bytes),
          load<std::uint32_t>(bytes, k_at_checksum)};
}

void check_dimension_known(const std::filesystem::path& file, std::uint32_t dimension) {
  if (dimension != 2 && dimension != 3)
    throw CheckpointError(file, "unsupported dimension " + std::to_string(dimension) + " (2 or 3)");
}

std::string hex(std::uint32_t v) {
  char text[11];
  std::snprintf(text, sizeof text, "0x%08x", v);
  return text;
}

}  // namespace

std::uint32_t crc32(std::string_view bytes, std::uint32_t crc) {
  // zlib's crc32 takes a uInt length: feed a checkpoint of several GB in pieces.
  constexpr std::size_t k_piece = std::size_t{1} << 30;
  uLong c = crc;
  for (std::size_t at = 0; at < bytes.size(); at += k_piece) {
    const std::size_t length = std::min(k_piece, bytes.size() - at);
    c = ::crc32(c, reinterpret_cast<const Bytef*>(bytes.data() + at), static_cast<uInt>(length));
  }
  return static_cast<std::uint32_t>(c);
}

template <int Dim>
void write_checkpoint(const std::filesystem::path& file, const CheckpointContents<Dim>& contents) {
  check_consistency<Dim>(file, contents.particles, contents.resumed);
  ByteWriter out;
  out.put_bytes(k_magic.data(), k_magic.size());
  out.put(k_byte_order_mark);
  out.put(k_checkpoint_version);
  out.put(k_float_check);
  out.put(static_cast<std::uint32_t>(Dim));
  out.put<std::uint64_t>(0);  // payload length and checksum: filled in below
  out.put<std::uint32_t>(0);

  out.section("CONF", [&] { out.put_bytes(contents.config_toml.data(), contents.config_toml.size()); });
  out.section("BOX ", [&] {
    out.put(contents.box.length_x);
    out.put(contents.box.length_y);
  });
  out.section("PART", [&] { put_columns(out, contents.particles); });
  out.section("RESU", [&] {
    const auto& resumed = contents.resumed;
    out.put(resumed.step);
    out.put(static_cast<std::uint64_t>(resumed.builds));
    out.put(static_cast<std::uint64_t>(resumed.history.size()));
    for (const CarriedHistory& h : resumed.history) {
      out.put(h.first.value);
      out.put(h.second.value);
      out.put(h.shear.x);
      out.put(h.shear.y);
      out.put(h.shear.z);
    }
  });
  out.section("GEAR", [&] { put_columns(out, contents.resumed.gear); });
  out.section("DRVR", [&] { out.put_bytes(contents.driver_state.data(), contents.driver_state.size()); });
  out.section("RNG ", [&] { out.put_bytes(contents.rng_state.data(), contents.rng_state.size()); });

  std::string& bytes = out.bytes();
  store<std::uint64_t>(bytes, k_at_payload_bytes, bytes.size() - k_header_bytes);
  store<std::uint32_t>(bytes, k_at_checksum, file_checksum(bytes));
  write_file_atomically(file, bytes);
}

bool looks_like_checkpoint(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary);
  char head[k_magic.size()] = {};
  in.read(head, static_cast<std::streamsize>(sizeof head));
  const std::string_view read(head, static_cast<std::size_t>(in.gcount()));
  // The magic, or the start of it (a file cut inside it), or a compressed checkpoint: the reader
  // names each (parse_header).
  const bool magic = !read.empty() && k_magic.substr(0, read.size()) == read;
  return magic || read.substr(0, k_xz_magic.size()) == k_xz_magic;
}

int checkpoint_dimension(const std::filesystem::path& file) {
  const Header header = parse_header(file, read_bytes(file, k_header_bytes));
  check_dimension_known(file, header.dimension);
  return static_cast<int>(header.dimension);
}

template <int Dim>
CheckpointContents<Dim> read_checkpoint(const std::filesystem::path& file) {
  const std::string bytes = read_bytes(file, std::numeric_limits<std::uintmax_t>::max());
  const Header header = parse_header(file, bytes);
  const std::uint64_t found = bytes.size() - k_header_bytes;
  if (header.payload_bytes > found)
    throw CheckpointError(file, "truncated: expected " + std::to_string(k_header_bytes + header.payload_bytes) +
                                    " bytes, found " + std::to_string(bytes.size()));
  if (header.payload_bytes < found)
    throw CheckpointError(file, "corrupt: expected " + std::to_string(k_header_bytes + header.payload_bytes) +
                                    " bytes, found " + std::to_string(bytes.size()) + " (trailing bytes)");
  if (const std::uint32_t computed = file_checksum(bytes); computed != header.checksum)
    throw CheckpointError(file, "corrupt: checksum mismatch (stored CRC-32 " + hex(header.checksum) + ", computed " +
                                    hex(computed) + ")");
  check_dimension_known(file, header.dimension);
  if (header.dimension != Dim)
    throw CheckpointError(file, "wrong dimension: holds a " + std::to_string(header.dimension) + "D state, not the " +
                                    std::to_string(Dim) + "D state asked for");

  CheckpointContents<Dim> contents;
  ByteReader payload(std::string_view(bytes).substr(k_header_bytes), file, "the payload");
  contents.config_toml = std::string(payload.section("CONF").take_rest());
  {
    ByteReader in = payload.section("BOX ");
    contents.box.length_x = in.take<double>();
    contents.box.length_y = in.take<double>();
    in.expect_end();
    if (!(contents.box.length_x > 0.0 && std::isfinite(contents.box.length_x) && contents.box.length_y > 0.0 &&
          std::isfinite(contents.box.length_y)))
      throw CheckpointError(file, "box lengths must be positive and finite");
  }
  take_columns(payload.section("PART"), contents.particles, "particle", file);
  {
    ByteReader in = payload.section("RESU");
    auto& resumed = contents.resumed;
    resumed.step = in.take<std::uint64_t>();
    resumed.builds = static_cast<std::size_t>(in.take<std::uint64_t>());
    const auto contacts = in.take<std::uint64_t>();
    constexpr std::size_t k_contact_bytes = 2 * sizeof(std::uint32_t) + 3 * sizeof(double);
    ByteReader entries(in.take_items(contacts, k_contact_bytes), file, "the history");
    resumed.history.resize(static_cast<std::size_t>(contacts));
    for (CarriedHistory& h : resumed.history) {
      h.first.value = entries.take<std::uint32_t>();
      h.second.value = entries.take<std::uint32_t>();
      h.shear.x = entries.take<double>();
      h.shear.y = entries.take<double>();
      h.shear.z = entries.take<double>();
    }
    in.expect_end();
  }
  take_columns(payload.section("GEAR"), contents.resumed.gear, "Gear", file);
  contents.driver_state = std::string(payload.section("DRVR").take_rest());
  contents.rng_state = std::string(payload.section("RNG ").take_rest());
  payload.expect_end();
  check_consistency<Dim>(file, contents.particles, contents.resumed);
  return contents;
}

std::string encode_driver_state(const DriverState& d) {
  std::ostringstream o;
  o << std::hexfloat << "phase " << static_cast<int>(d.phase) << " steady_at " << d.steady_at << " averaging_from "
    << d.averaging_from << " flux " << d.averaged_flux.size();
  for (double f : d.averaged_flux) o << ' ' << f;
  o << '\n' << d.detector.serialize() << (d.phase == RunPhase::developing ? std::string("none\n") : d.averager.serialize());
  return o.str();
}

DriverState decode_driver_state(const std::string& text) {
  DriverState d;
  std::istringstream in(text);
  std::string tag, line;
  int phase = 0;
  std::size_t fluxes = 0;
  in >> tag >> phase >> tag >> d.steady_at >> tag >> d.averaging_from >> tag >> fluxes;
  // Each flux takes at least two characters of the text: a larger count is not a driver state.
  if (!in || phase < 0 || phase > 2 || fluxes > text.size() / 2)
    throw std::runtime_error("checkpoint: the driver state is unreadable");
  d.phase = static_cast<RunPhase>(phase);
  d.averaged_flux.resize(fluxes);
  for (double& f : d.averaged_flux) {
    std::string word;
    in >> word;
    f = std::strtod(word.c_str(), nullptr);
  }
  std::getline(in, line);
  std::getline(in, line);
  d.detector = SteadyStateDetector::deserialize(line);
  std::string rest((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (d.phase != RunPhase::developing) d.averager = SliceAverager::deserialize(rest);
  return d;
}

template void write_checkpoint<2>(const std::filesystem::path&, const CheckpointContents<2>&);
template void write_checkpoint<3>(const std::filesystem::path&, const CheckpointContents<3>&);
template CheckpointContents<2> read_checkpoint<2>(const std::filesystem::path&);
template CheckpointContents<3> read_checkpoint<3>(const std::filesystem::path&);

}  // namespace dem
