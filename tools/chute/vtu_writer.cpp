#include "tools/chute/vtu_writer.hpp"

#include <algorithm>
#include <bit>
#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <numeric>
#include <stdexcept>
#include <string>
#include <system_error>
#include <type_traits>
#include <vector>

#include "io/atomic_file.hpp"

namespace dem {
namespace {

// Standard base64 (RFC 4648, with padding), as VTK's inline binary data expects.
void append_base64(std::string& out, const std::vector<unsigned char>& bytes) {
  static constexpr char k_alphabet[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  const std::size_t n = bytes.size();
  out.reserve(out.size() + (n + 2) / 3 * 4);
  std::size_t i = 0;
  for (; i + 3 <= n; i += 3) {
    const std::uint32_t w = std::uint32_t{bytes[i]} << 16 | std::uint32_t{bytes[i + 1]} << 8 | bytes[i + 2];
    out += k_alphabet[w >> 18 & 63];
    out += k_alphabet[w >> 12 & 63];
    out += k_alphabet[w >> 6 & 63];
    out += k_alphabet[w & 63];
  }
  if (i < n) {
    const bool two = i + 2 == n;
    const std::uint32_t w = std::uint32_t{bytes[i]} << 16 | (two ? std::uint32_t{bytes[i + 1]} << 8 : 0u);
    out += k_alphabet[w >> 18 & 63];
    out += k_alphabet[w >> 12 & 63];
    out += two ? k_alphabet[w >> 6 & 63] : '=';
    out += '=';
  }
}

template <class T>
constexpr const char* vtk_type_name() {
  if constexpr (std::is_same_v<T, double>) return "Float64";
  else if constexpr (std::is_same_v<T, std::uint32_t>) return "UInt32";
  else if constexpr (std::is_same_v<T, std::int64_t>) return "Int64";
  else return "UInt8";
}

// Builds the document in memory: one DataArray per call, its values given as a flat vector in
// point order (components interleaved).
class VtuText {
 public:
  explicit VtuText(VtuEncoding encoding) : encoding_(encoding) {}

  template <class T>
  void data_array(const char* name, int components, const std::vector<T>& values, const char* indent,
                  const char* extra_attributes = "") {
    text_ += indent;
    text_ += "<DataArray type=\"";
    text_ += vtk_type_name<T>();
    text_ += '"';
    if (name) {
      text_ += " Name=\"";
      text_ += name;
      text_ += '"';
    }
    if (components > 1) text_ += " NumberOfComponents=\"" + std::to_string(components) + '"';
    text_ += extra_attributes;
    text_ += encoding_ == VtuEncoding::ascii ? " format=\"ascii\">\n" : " format=\"binary\">\n";
    text_ += indent;
    text_ += "  ";
    if (encoding_ == VtuEncoding::ascii) {
      append_ascii(values, components);
    } else {
      // One base64 stream of the byte count (UInt64, the header_type) and then the values.
      const std::uint64_t byte_count = values.size() * sizeof(T);
      std::vector<unsigned char> bytes(sizeof byte_count);
      std::memcpy(bytes.data(), &byte_count, sizeof byte_count);
      const auto* raw = reinterpret_cast<const unsigned char*>(values.data());
      bytes.insert(bytes.end(), raw, raw + byte_count);
      append_base64(text_, bytes);
    }
    text_ += '\n';
    text_ += indent;
    text_ += "</DataArray>\n";
  }

  void line(const std::string& s) {
    text_ += s;
    text_ += '\n';
  }
  const std::string& text() const { return text_; }

 private:
  template <class T>
  void append_ascii(const std::vector<T>& values, int components) {
    char buf[32];
    for (std::size_t k = 0; k < values.size(); ++k) {
      int len = 0;
      if constexpr (std::is_same_v<T, double>) len = std::snprintf(buf, sizeof buf, "%.17g", values[k]);
      else if constexpr (std::is_same_v<T, std::int64_t>) len = std::snprintf(buf, sizeof buf, "%lld", static_cast<long long>(values[k]));
      else len = std::snprintf(buf, sizeof buf, "%u", static_cast<unsigned>(values[k]));
      text_.append(buf, static_cast<std::size_t>(len));
      // A line per point keeps the file readable and its lines short.
      const bool end_of_point = (k + 1) % static_cast<std::size_t>(components) == 0;
      text_ += end_of_point && (k + 1) % (8 * static_cast<std::size_t>(components)) == 0 ? '\n' : ' ';
    }
  }

  VtuEncoding encoding_;
  std::string text_;
};

// value_of(i) for the slots i in `order`.
template <class T, class F>
std::vector<T> in_order(const std::vector<ParticleIndex>& order, F&& value_of) {
  std::vector<T> out;
  out.reserve(order.size());
  for (const ParticleIndex i : order) out.push_back(static_cast<T>(value_of(i)));
  return out;
}

}  // namespace

template <int Dim>
void write_vtu(const std::filesystem::path& path, const ParticleColumns<Dim>& p, double time, VtuEncoding encoding) {
  const std::size_t n = p.size();
  std::vector<ParticleIndex> order(n);
  std::iota(order.begin(), order.end(), ParticleIndex{0});
  std::sort(order.begin(), order.end(), [&](ParticleIndex a, ParticleIndex b) { return p.id[a] < p.id[b]; });

  auto vectors = [&](const Column<double>& x, const Column<double>& y, const Column<double>& z) {
    std::vector<double> out;
    out.reserve(3 * n);
    for (const ParticleIndex i : order) {
      out.push_back(x[i]);
      out.push_back(y[i]);  // 2D: pos_y and vel_y are 0, omega_y is the spin
      out.push_back(z[i]);
    }
    return out;
  };

  VtuText v(encoding);
  v.line("<?xml version=\"1.0\"?>");
  v.line(std::string("<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"") +
         (std::endian::native == std::endian::little ? "LittleEndian" : "BigEndian") + "\" header_type=\"UInt64\">");
  v.line("  <UnstructuredGrid>");
  v.line("    <FieldData>");
  v.data_array("TimeValue", 1, std::vector<double>{time}, "      ", " NumberOfTuples=\"1\"");  // VTK needs the count here
  v.line("    </FieldData>");
  v.line("    <Piece NumberOfPoints=\"" + std::to_string(n) + "\" NumberOfCells=\"" + std::to_string(n) + "\">");
  v.line("      <PointData Scalars=\"radius\" Vectors=\"velocity\">");
  const char* in_data = "        ";
  v.data_array("id", 1, in_order<std::uint32_t>(order, [&](ParticleIndex i) { return p.id[i].value; }), in_data);
  v.data_array("radius", 1, in_order<double>(order, [&](ParticleIndex i) { return p.radius[i]; }), in_data);
  v.data_array("frozen", 1, in_order<std::uint8_t>(order, [&](ParticleIndex i) { return p.frozen[i]; }), in_data);
  v.data_array("velocity", 3, vectors(p.vel_x, p.vel_y, p.vel_z), in_data);
  v.data_array("omega", 3, vectors(p.omega_x, p.omega_y, p.omega_z), in_data);
  v.data_array("force", 3, vectors(p.force_x, p.force_y, p.force_z), in_data);
  v.line("      </PointData>");
  v.line("      <Points>");
  v.data_array(nullptr, 3, vectors(p.pos_x, p.pos_y, p.pos_z), in_data);
  v.line("      </Points>");
  v.line("      <Cells>");
  // Vertex cells: cell k is point k (VTK_VERTEX = 1).
  std::vector<std::int64_t> connectivity(n), offsets(n);
  std::iota(connectivity.begin(), connectivity.end(), std::int64_t{0});
  std::iota(offsets.begin(), offsets.end(), std::int64_t{1});
  v.data_array("connectivity", 1, connectivity, in_data);
  v.data_array("offsets", 1, offsets, in_data);
  v.data_array("types", 1, std::vector<std::uint8_t>(n, 1), in_data);
  v.line("      </Cells>");
  v.line("    </Piece>");
  v.line("  </UnstructuredGrid>");
  v.line("</VTKFile>");
  write_file_atomically(path, v.text());
}

template void write_vtu<2>(const std::filesystem::path&, const ParticleColumns<2>&, double, VtuEncoding);
template void write_vtu<3>(const std::filesystem::path&, const ParticleColumns<3>&, double, VtuEncoding);

void write_pvd_series(const std::filesystem::path& directory, double dt) {
  std::vector<std::pair<unsigned long long, std::string>> snapshots;
  for (const auto& entry : std::filesystem::directory_iterator(directory)) {
    const std::string name = entry.path().filename().string();
    unsigned long long step = 0;
    char tail = 0;
    if (entry.path().extension() == ".vtu" && std::sscanf(name.c_str(), "step_%llu.vt%c", &step, &tail) == 2)
      snapshots.emplace_back(step, name);
  }
  std::sort(snapshots.begin(), snapshots.end());
  std::string text = "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\">\n  <Collection>\n";
  char line[256];
  for (const auto& [step, name] : snapshots) {
    std::snprintf(line, sizeof line, "    <DataSet timestep=\"%.17g\" part=\"0\" file=\"%s\"/>\n",
                  static_cast<double>(step) * dt, name.c_str());
    text += line;
  }
  text += "  </Collection>\n</VTKFile>\n";
  write_file_atomically(directory / "series.pvd", text);
}

}  // namespace dem
