#include "tools/chute/slice_profiles.hpp"

#include "tools/chute/block_statistics.hpp"

#include <cstdlib>
#include <limits>
#include <sstream>
#include <stdexcept>

namespace dem {
namespace {

constexpr double k_nan = std::numeric_limits<double>::quiet_NaN();

void mean_and_error(const std::vector<double>& values, double& mean, double& error) {
  const MeanAndError m = dem::mean_and_error(values);
  mean = m.mean;
  error = m.error;
}

double ratio(double a, double b) { return b > 0.0 ? a / b : k_nan; }

}  // namespace

const ProfileColumn& Profiles::column(const std::string& name) const {
  for (const ProfileColumn& c : columns)
    if (c.name == name) return c;
  throw std::out_of_range("no profile column '" + name + "'");
}

BulkValue Profiles::bulk(const std::string& name, double z_lo, double z_hi) const {
  const ProfileColumn& c = column(name);
  std::vector<double> block_means;
  std::size_t slices = 0;
  for (const std::vector<double>& values : c.per_block) {
    double sum = 0.0;
    slices = 0;
    for (std::size_t s = 0; s < z.size(); ++s)
      if (z[s] >= z_lo && z[s] <= z_hi && std::isfinite(values[s])) {
        sum += values[s];
        ++slices;
      }
    block_means.push_back(slices ? sum / static_cast<double>(slices) : k_nan);
  }
  BulkValue out{k_nan, k_nan, slices};
  mean_and_error(block_means, out.mean, out.error);
  return out;
}

BulkValue Profiles::bulk_ratio(const std::string& numerator, const std::string& denominator, double z_lo,
                               double z_hi) const {
  const ProfileColumn &a = column(numerator), &b = column(denominator);
  std::vector<double> ratios;
  std::size_t slices = 0;
  for (std::size_t k = 0; k < a.per_block.size(); ++k) {
    double top = 0.0, bottom = 0.0;
    slices = 0;
    for (std::size_t s = 0; s < z.size(); ++s)
      if (z[s] >= z_lo && z[s] <= z_hi && std::isfinite(a.per_block[k][s]) && std::isfinite(b.per_block[k][s])) {
        top += a.per_block[k][s];
        bottom += b.per_block[k][s];
        ++slices;
      }
    ratios.push_back(slices && bottom != 0.0 ? top / bottom : k_nan);
  }
  BulkValue out{k_nan, k_nan, slices};
  mean_and_error(ratios, out.mean, out.error);
  return out;
}

SliceAverager::SliceAverager(SliceLayout layout, std::size_t blocks, std::uint64_t samples_per_block)
    : layout_(layout), blocks_(blocks), samples_per_block_(samples_per_block) {
  if (layout.count == 0 || !(layout.width > 0.0) || !(layout.area > 0.0))
    throw std::invalid_argument("slice profiles need at least one slice of positive width and area");
  if (blocks < 2 || samples_per_block == 0)
    throw std::invalid_argument("slice profiles need at least 2 blocks of at least 1 sample each");
  open_ = empty_sums();
}

SliceAverager::Sums SliceAverager::empty_sums() const {
  Sums s;
  s.for_each([&](std::vector<double>& v) { v.assign(layout_.count, 0.0); });
  return s;
}

std::uint64_t SliceAverager::samples() const {
  std::uint64_t total = open_.samples;
  for (const Sums& s : finished_) total += s.samples;
  return total;
}

void SliceAverager::close_block_if_full() {
  if (open_.samples < samples_per_block_) return;
  finished_.push_back(std::move(open_));
  open_ = empty_sums();
}

Profiles SliceAverager::result() const {
  const std::size_t n = layout_.count, blocks = finished_.size();
  Profiles out;
  out.blocks = blocks;
  out.samples = 0;
  for (const Sums& b : finished_) out.samples += b.samples;
  for (std::size_t s = 0; s < n; ++s) out.z.push_back(layout_.centre(s));
  struct Derived {
    const char* name;
    const char* unit;
    double (*value)(const Sums&, std::size_t, double);
  };
  // Each value is computed per block, then averaged over blocks. `volume` is samples * slice volume.
  static const Derived derived[] = {
      {"phi", "1", [](const Sums& b, std::size_t s, double volume) { return b.volume[s] / volume; }},
      {"v_x", "sqrt(g d)", [](const Sums& b, std::size_t s, double) { return ratio(b.mom_x[s], b.mass[s]); }},
      {"v_y", "sqrt(g d)", [](const Sums& b, std::size_t s, double) { return ratio(b.mom_y[s], b.mass[s]); }},
      {"v_z", "sqrt(g d)", [](const Sums& b, std::size_t s, double) { return ratio(b.mom_z[s], b.mass[s]); }},
      {"T_x", "g d", [](const Sums& b, std::size_t s, double) {
         const double v = ratio(b.mom_x[s], b.mass[s]);
         return ratio(b.mvv_xx[s], b.mass[s]) - v * v;
       }},
      {"T_y", "g d", [](const Sums& b, std::size_t s, double) {
         const double v = ratio(b.mom_y[s], b.mass[s]);
         return ratio(b.mvv_yy[s], b.mass[s]) - v * v;
       }},
      {"T_z", "g d", [](const Sums& b, std::size_t s, double) {
         const double v = ratio(b.mom_z[s], b.mass[s]);
         return ratio(b.mvv_zz[s], b.mass[s]) - v * v;
       }},
      {"coordination", "1", [](const Sums& b, std::size_t s, double) { return ratio(b.contacts[s], b.weight[s]); }},
      {"sigma_xx", "m g / d^2", [](const Sums& b, std::size_t s, double volume) {
         const double kinetic = b.mass[s] > 0.0 ? b.mvv_xx[s] - b.mom_x[s] * b.mom_x[s] / b.mass[s] : 0.0;
         return (b.contact_xx[s] + kinetic) / volume;
       }},
      {"sigma_yy", "m g / d^2", [](const Sums& b, std::size_t s, double volume) {
         const double kinetic = b.mass[s] > 0.0 ? b.mvv_yy[s] - b.mom_y[s] * b.mom_y[s] / b.mass[s] : 0.0;
         return (b.contact_yy[s] + kinetic) / volume;
       }},
      {"sigma_zz", "m g / d^2", [](const Sums& b, std::size_t s, double volume) {
         const double kinetic = b.mass[s] > 0.0 ? b.mvv_zz[s] - b.mom_z[s] * b.mom_z[s] / b.mass[s] : 0.0;
         return (b.contact_zz[s] + kinetic) / volume;
       }},
      {"sigma_xz", "m g / d^2", [](const Sums& b, std::size_t s, double volume) {
         const double kinetic = b.mass[s] > 0.0 ? b.mvv_xz[s] - b.mom_x[s] * b.mom_z[s] / b.mass[s] : 0.0;
         return -(b.contact_xz[s] + kinetic) / volume;
       }},
      {"sigma_zz_kinetic", "m g / d^2", [](const Sums& b, std::size_t s, double volume) {
         return b.mass[s] > 0.0 ? (b.mvv_zz[s] - b.mom_z[s] * b.mom_z[s] / b.mass[s]) / volume : 0.0;
       }},
  };
  std::vector<std::vector<double>> per_block_vx(blocks, std::vector<double>(n));
  for (const Derived& d : derived) {
    ProfileColumn column{d.name, d.unit, std::vector<double>(n), std::vector<double>(n),
                         std::vector<std::vector<double>>(blocks, std::vector<double>(n))};
    std::vector<double> values(blocks);
    for (std::size_t s = 0; s < n; ++s) {
      for (std::size_t b = 0; b < blocks; ++b)
        values[b] = column.per_block[b][s] =
            d.value(finished_[b], s, static_cast<double>(finished_[b].samples) * layout_.volume());
      mean_and_error(values, column.mean[s], column.error[s]);
    }
    if (column.name == "v_x") per_block_vx = column.per_block;
    out.columns.push_back(std::move(column));
  }
  // Shear rate: central differences of each block's v_x profile (one-sided at the ends).
  ProfileColumn shear{"shear_rate", "1 / sqrt(d / g)", std::vector<double>(n), std::vector<double>(n),
                      std::vector<std::vector<double>>(blocks, std::vector<double>(n))};
  std::vector<double> values(blocks);
  for (std::size_t s = 0; s < n; ++s) {
    const std::size_t lo = s > 0 ? s - 1 : s, hi = s + 1 < n ? s + 1 : s;
    for (std::size_t b = 0; b < blocks; ++b)
      values[b] = shear.per_block[b][s] = hi > lo ? (per_block_vx[b][hi] - per_block_vx[b][lo]) / (out.z[hi] - out.z[lo]) : k_nan;
    mean_and_error(values, shear.mean[s], shear.error[s]);
  }
  out.columns.push_back(std::move(shear));
  return out;
}

std::string SliceAverager::serialize() const {
  std::ostringstream o;
  o << std::hexfloat << "slices " << layout_.z_min << ' ' << layout_.width << ' ' << layout_.count << ' '
    << layout_.area << ' ' << blocks_ << ' ' << samples_per_block_ << ' ' << finished_.size() << '\n';
  auto write = [&](Sums s) {
    o << s.samples;
    s.for_each([&](const std::vector<double>& v) {
      for (double x : v) o << ' ' << x;
    });
    o << '\n';
  };
  for (const Sums& s : finished_) write(s);
  write(open_);
  return o.str();
}

SliceAverager SliceAverager::deserialize(const std::string& text) {
  std::istringstream in(text);
  std::string tag;
  std::size_t finished = 0;
  SliceAverager a;
  auto number = [&]() {
    std::string word;
    if (!(in >> word)) throw std::runtime_error("slice profile state is truncated");
    char* end = nullptr;
    const double v = std::strtod(word.c_str(), &end);
    if (end == word.c_str() || *end != '\0') throw std::runtime_error("slice profile state has a bad number '" + word + "'");
    return v;
  };
  in >> tag;
  if (tag != "slices") throw std::runtime_error("not a slice profile state");
  a.layout_.z_min = number();
  a.layout_.width = number();
  a.layout_.count = static_cast<std::size_t>(number());
  a.layout_.area = number();
  a.blocks_ = static_cast<std::size_t>(number());
  a.samples_per_block_ = static_cast<std::uint64_t>(number());
  finished = static_cast<std::size_t>(number());
  auto read = [&]() {
    Sums s = a.empty_sums();
    s.samples = static_cast<std::uint64_t>(number());
    s.for_each([&](std::vector<double>& v) {
      for (double& x : v) x = number();
    });
    return s;
  };
  for (std::size_t b = 0; b < finished; ++b) a.finished_.push_back(read());
  a.open_ = read();
  return a;
}

}  // namespace dem
