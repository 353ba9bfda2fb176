// VTU snapshots: the file is well-formed XML with the VTK UnstructuredGrid layout, every array has
// one value (or 3-vector) per particle, points come in id order, and every value reads back bit
// for bit, in both encodings. Python's XML parser, when python3 is on PATH, checks the XML again.
#include <doctest/doctest.h>

#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "tools/chute/vtu_writer.hpp"

using namespace dem;

namespace {

struct XmlElement {
  std::string name;
  std::map<std::string, std::string> attributes;
  std::string text;  // character data directly inside (all of it, for a DataArray)
  std::vector<XmlElement> children;

  const XmlElement* child(const std::string& n) const {
    for (const auto& c : children)
      if (c.name == n) return &c;
    return nullptr;
  }
};

// A small XML reader for what the writer emits: a declaration, elements, attributes in double
// quotes, character data; no comments, CDATA or entities. Throws on anything malformed, so a
// successful parse means the tags nest and close properly.
class XmlReader {
 public:
  explicit XmlReader(std::string text) : s_(std::move(text)) {}

  XmlElement document() {
    skip_space();
    if (s_.compare(pos_, 5, "<?xml") == 0) {
      pos_ = s_.find("?>", pos_);
      if (pos_ == std::string::npos) fail("unterminated declaration");
      pos_ += 2;
    }
    skip_space();
    XmlElement root = element();
    skip_space();
    if (pos_ != s_.size()) fail("content after the root element");
    return root;
  }

 private:
  XmlElement element() {
    expect('<');
    XmlElement e;
    e.name = name();
    for (;;) {
      skip_space();
      if (peek() == '/') {
        ++pos_;
        expect('>');
        return e;
      }
      if (peek() == '>') {
        ++pos_;
        break;
      }
      const std::string key = name();
      expect('=');
      expect('"');
      const std::size_t end = s_.find('"', pos_);
      if (end == std::string::npos) fail("unterminated attribute");
      if (!e.attributes.emplace(key, s_.substr(pos_, end - pos_)).second) fail("duplicate attribute " + key);
      pos_ = end + 1;
    }
    for (;;) {
      const std::size_t lt = s_.find('<', pos_);
      if (lt == std::string::npos) fail("unterminated element " + e.name);
      e.text += s_.substr(pos_, lt - pos_);
      pos_ = lt;
      if (s_.compare(pos_, 2, "</") == 0) {
        pos_ += 2;
        if (name() != e.name) fail("mismatched closing tag for " + e.name);
        skip_space();
        expect('>');
        return e;
      }
      e.children.push_back(element());
    }
  }

  std::string name() {
    const std::size_t start = pos_;
    while (pos_ < s_.size() && (std::isalnum(static_cast<unsigned char>(s_[pos_])) || s_[pos_] == '_' || s_[pos_] == ':'))
      ++pos_;
    if (pos_ == start) fail("expected a name");
    return s_.substr(start, pos_ - start);
  }
  char peek() const { return pos_ < s_.size() ? s_[pos_] : '\0'; }
  void expect(char c) {
    if (peek() != c) fail(std::string("expected '") + c + "'");
    ++pos_;
  }
  void skip_space() {
    while (pos_ < s_.size() && std::isspace(static_cast<unsigned char>(s_[pos_]))) ++pos_;
  }
  [[noreturn]] void fail(const std::string& what) const {
    throw std::runtime_error("XML: " + what + " at byte " + std::to_string(pos_));
  }

  std::string s_;
  std::size_t pos_ = 0;
};

std::vector<unsigned char> base64_decode(const std::string& text) {
  auto value = [](char c) -> int {
    if (c >= 'A' && c <= 'Z') return c - 'A';
    if (c >= 'a' && c <= 'z') return c - 'a' + 26;
    if (c >= '0' && c <= '9') return c - '0' + 52;
    if (c == '+') return 62;
    if (c == '/') return 63;
    return -1;
  };
  std::vector<unsigned char> out;
  std::uint32_t bits = 0;
  int count = 0;
  for (const char c : text) {
    if (std::isspace(static_cast<unsigned char>(c)) || c == '=') continue;
    const int v = value(c);
    REQUIRE(v >= 0);
    bits = bits << 6 | static_cast<std::uint32_t>(v);
    count += 6;
    if (count >= 8) {
      count -= 8;
      out.push_back(static_cast<unsigned char>(bits >> count & 0xff));
    }
  }
  return out;
}

// The values of one DataArray as doubles (every integer type the writer uses fits exactly).
std::vector<double> values_of(const XmlElement& array) {
  const std::string type = array.attributes.at("type");
  const std::string format = array.attributes.at("format");
  std::vector<double> out;
  if (format == "ascii") {
    std::istringstream in(array.text);
    std::string token;
    while (in >> token) {
      double v = 0.0;
      const auto [ptr, ec] = std::from_chars(token.data(), token.data() + token.size(), v);
      REQUIRE(ec == std::errc{});
      REQUIRE(ptr == token.data() + token.size());
      out.push_back(v);
    }
    return out;
  }
  REQUIRE(format == "binary");
  const std::vector<unsigned char> bytes = base64_decode(array.text);
  REQUIRE(bytes.size() >= 8);
  std::uint64_t byte_count = 0;
  std::memcpy(&byte_count, bytes.data(), 8);
  REQUIRE(bytes.size() == 8 + byte_count);
  const unsigned char* data = bytes.data() + 8;
  auto read = [&]<class T>() {
    REQUIRE(byte_count % sizeof(T) == 0);
    for (std::size_t k = 0; k < byte_count / sizeof(T); ++k) {
      T v;
      std::memcpy(&v, data + k * sizeof(T), sizeof(T));
      out.push_back(static_cast<double>(v));
    }
  };
  if (type == "Float64") read.template operator()<double>();
  else if (type == "UInt32") read.template operator()<std::uint32_t>();
  else if (type == "Int64") read.template operator()<std::int64_t>();
  else if (type == "UInt8") read.template operator()<std::uint8_t>();
  else FAIL("unexpected DataArray type " << type);
  return out;
}

std::string slurp(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// Particles in shuffled id order with values that need all 17 digits.
ParticleColumns<3> awkward_particles(std::size_t n) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<std::uint32_t> ids(n);
  for (std::size_t k = 0; k < n; ++k) ids[k] = static_cast<std::uint32_t>(3 * k + 1);
  std::shuffle(ids.begin(), ids.end(), rng);
  ParticleColumns<3> p;
  for (std::size_t k = 0; k < n; ++k) {
    const ParticleIndex i = p.add(ParticleId{ids[k]}, 10.0 * u(rng) / 3.0, u(rng) * 1e-7, 1.0 / 3.0 + u(rng), 1.0 + 0.1 * u(rng), 1.0);
    p.vel_x[i] = u(rng) * 1e300;
    p.vel_y[i] = u(rng) * 1e-300;
    p.vel_z[i] = u(rng);
    p.omega_x[i] = u(rng);
    p.omega_y[i] = std::numeric_limits<double>::denorm_min() * static_cast<double>(k);
    p.omega_z[i] = -u(rng);
    p.force_x[i] = u(rng) * 2e5;
    p.force_y[i] = -0.0;
    p.force_z[i] = u(rng) / 7.0;
    if (k % 5 == 0) p.freeze(i);
  }
  return p;
}

void check_file(const std::filesystem::path& path, const ParticleColumns<3>& p, double time, VtuEncoding encoding) {
  const XmlElement root = XmlReader(slurp(path)).document();
  REQUIRE(root.name == "VTKFile");
  CHECK(root.attributes.at("type") == "UnstructuredGrid");
  CHECK(root.attributes.at("header_type") == "UInt64");
  const XmlElement* grid = root.child("UnstructuredGrid");
  REQUIRE(grid);
  const XmlElement* field = grid->child("FieldData");
  REQUIRE(field);
  REQUIRE(field->children.size() == 1);
  CHECK(field->children[0].attributes.at("Name") == "TimeValue");
  CHECK(values_of(field->children[0]) == std::vector<double>{time});
  const XmlElement* piece = grid->child("Piece");
  REQUIRE(piece);
  const std::size_t n = p.size();
  CHECK(piece->attributes.at("NumberOfPoints") == std::to_string(n));
  CHECK(piece->attributes.at("NumberOfCells") == std::to_string(n));
  const std::string format = encoding == VtuEncoding::ascii ? "ascii" : "binary";

  // Expected values in id order.
  std::vector<ParticleIndex> order(n);
  for (std::size_t i = 0; i < n; ++i) order[i] = static_cast<ParticleIndex>(i);
  std::sort(order.begin(), order.end(), [&](ParticleIndex a, ParticleIndex b) { return p.id[a] < p.id[b]; });
  auto expect_vectors = [&](const Column<double>& x, const Column<double>& y, const Column<double>& z) {
    std::vector<double> out;
    for (const ParticleIndex i : order) out.insert(out.end(), {x[i], y[i], z[i]});
    return out;
  };
  auto expect_scalars = [&](auto&& f) {
    std::vector<double> out;
    for (const ParticleIndex i : order) out.push_back(static_cast<double>(f(i)));
    return out;
  };
  // Bitwise: -0.0 and denormals must survive too.
  auto same_bits = [](const std::vector<double>& a, const std::vector<double>& b) {
    return a.size() == b.size() && (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0);
  };

  const XmlElement* point_data = piece->child("PointData");
  REQUIRE(point_data);
  std::map<std::string, std::vector<double>> expected = {
      {"id", expect_scalars([&](ParticleIndex i) { return p.id[i].value; })},
      {"radius", expect_scalars([&](ParticleIndex i) { return p.radius[i]; })},
      {"frozen", expect_scalars([&](ParticleIndex i) { return p.frozen[i]; })},
      {"velocity", expect_vectors(p.vel_x, p.vel_y, p.vel_z)},
      {"omega", expect_vectors(p.omega_x, p.omega_y, p.omega_z)},
      {"force", expect_vectors(p.force_x, p.force_y, p.force_z)},
  };
  CHECK(point_data->children.size() == expected.size());
  for (const XmlElement& array : point_data->children) {
    const std::string name = array.attributes.at("Name");
    INFO("array " << name);
    REQUIRE(expected.count(name) == 1);
    CHECK(array.attributes.at("format") == format);
    const std::vector<double> got = values_of(array);
    const std::size_t components = expected[name].size() / std::max<std::size_t>(n, 1);
    CHECK(got.size() == components * n);
    if (components == 3) CHECK(array.attributes.at("NumberOfComponents") == "3");
    CHECK(same_bits(got, expected[name]));
  }
  const XmlElement* points = piece->child("Points");
  REQUIRE(points);
  REQUIRE(points->children.size() == 1);
  CHECK(same_bits(values_of(points->children[0]), expect_vectors(p.pos_x, p.pos_y, p.pos_z)));
  const XmlElement* cells = piece->child("Cells");
  REQUIRE(cells);
  REQUIRE(cells->children.size() == 3);
  std::vector<double> connectivity(n), offsets(n);
  for (std::size_t k = 0; k < n; ++k) {
    connectivity[k] = static_cast<double>(k);
    offsets[k] = static_cast<double>(k + 1);
  }
  CHECK(values_of(cells->children[0]) == connectivity);
  CHECK(values_of(cells->children[1]) == offsets);
  CHECK(values_of(cells->children[2]) == std::vector<double>(n, 1.0));
}

// A fresh directory, removed with everything in it at the end of the test.
struct TempDir {
  std::filesystem::path path;
  TempDir() {
    std::string pattern = (std::filesystem::temp_directory_path() / "dem_test_vtu.XXXXXX").string();
    REQUIRE(::mkdtemp(pattern.data()) != nullptr);
    path = pattern;
  }
  ~TempDir() { std::filesystem::remove_all(path); }
};

}  // namespace

TEST_CASE("a VTU snapshot is well-formed XML whose arrays round-trip every value, in both encodings") {
  const TempDir temp;
  const std::filesystem::path& dir = temp.path;
  const ParticleColumns<3> p = awkward_particles(203);
  for (const VtuEncoding encoding : {VtuEncoding::ascii, VtuEncoding::binary}) {
    const std::filesystem::path path = dir / (encoding == VtuEncoding::ascii ? "ascii.vtu" : "binary.vtu");
    write_vtu(path, p, 12.345678901234567, encoding);
    check_file(path, p, 12.345678901234567, encoding);
    CHECK_FALSE(std::filesystem::exists(path.string() + ".tmp"));
  }
  // Binary is the compact one (ParaView reads both).
  CHECK(std::filesystem::file_size(dir / "binary.vtu") < std::filesystem::file_size(dir / "ascii.vtu"));
  // A second write replaces the first.
  ParticleColumns<3> fewer = awkward_particles(5);
  write_vtu(dir / "binary.vtu", fewer, 1.0);
  check_file(dir / "binary.vtu", fewer, 1.0, VtuEncoding::binary);

  // An independent XML parser agrees that the files are well-formed, when there is one.
  if (std::system("python3 -c 'import xml.etree.ElementTree' > /dev/null 2>&1") == 0) {
    for (const char* file : {"ascii.vtu", "binary.vtu"}) {
      const std::string cmd = "python3 -c \"import sys, xml.etree.ElementTree as E; "
                              "p = E.parse(sys.argv[1]).getroot().find('UnstructuredGrid/Piece'); "
                              "sys.exit(0 if int(p.get('NumberOfPoints')) > 0 else 1)\" '" +
                              (dir / file).string() + "'";
      CHECK_MESSAGE(std::system(cmd.c_str()) == 0, "python3 could not parse " << file);
    }
  } else {
    MESSAGE("python3 not found: the second XML check is skipped");
  }
}

TEST_CASE("an empty scene and a 2D scene write valid files") {
  const TempDir temp;
  const std::filesystem::path& dir = temp.path;
  write_vtu(dir / "empty.vtu", ParticleColumns<3>{}, 0.0);
  check_file(dir / "empty.vtu", ParticleColumns<3>{}, 0.0, VtuEncoding::binary);

  ParticleColumns<2> disks;
  disks.add(ParticleId{4}, 1.5, 0.0, 2.5, 1.0, 1.0);
  disks.add(ParticleId{2}, 0.25, 0.0, 0.75, 2.0, 4.0);
  disks.omega_y[0] = 0.125;
  write_vtu(dir / "disks.vtu", disks, 3.0, VtuEncoding::ascii);
  const XmlElement root = XmlReader(slurp(dir / "disks.vtu")).document();
  const XmlElement* piece = root.child("UnstructuredGrid")->child("Piece");
  REQUIRE(piece);
  CHECK(piece->attributes.at("NumberOfPoints") == "2");
  // Id order: id 2 first; disks sit at y = 0.
  CHECK(values_of(piece->child("Points")->children[0]) == std::vector<double>{0.25, 0.0, 0.75, 1.5, 0.0, 2.5});
  CHECK(values_of(piece->child("PointData")->children[4]) == std::vector<double>{0.0, 0.0, 0.0, 0.0, 0.125, 0.0});
}

TEST_CASE("a snapshot that cannot be written throws, naming the file") {
  const TempDir temp;
  const std::filesystem::path missing = temp.path / "no_such_dir" / "x.vtu";
  CHECK_THROWS_WITH_AS(write_vtu(missing, awkward_particles(3), 0.0), doctest::Contains("x.vtu"), std::runtime_error);
}
