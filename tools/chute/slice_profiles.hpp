// Depth profiles in slices of constant z, averaged over samples in time, each with a standard error
// from block averages (the samples of a block are correlated; blocks much longer than the
// correlation time are not).
//
// Per slice: packing fraction (each sphere's volume inside the slice, not a count of centres),
// mass-weighted velocity, granular temperature per component, coordination number (contacts per
// particle, weighted like the mass), the stress tensor (kinetic part from velocity fluctuations plus
// contact part, each contact's branch line split across the slices it crosses), and the shear rate
// dv_x/dz. Stress sign: compressive normal stresses positive, and sigma_xz positive for the shear
// stress the material above exerts down the slope, so that steady flow has sigma_xz = tan(theta)
// sigma_zz (docs/chute.md).
#pragma once

#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "kernel/contact_probe.hpp"
#include "kernel/primitives/periodic_box.hpp"
#include "soa/particle_columns.hpp"
#include "tools/chute/particle_volume.hpp"

namespace dem {

struct SliceLayout {
  double z_min = 0.0, width = 0.5;
  std::size_t count = 0;
  double area = 1.0;  // L_x L_y in 3D, L_x in 2D: the slice volume is area * width
  double volume() const { return area * width; }
  double centre(std::size_t s) const { return z_min + (static_cast<double>(s) + 0.5) * width; }
};

// One profile with its standard error per slice.
struct ProfileColumn {
  std::string name, unit;
  std::vector<double> mean, error;
  std::vector<std::vector<double>> per_block;  // [block][slice]: what mean and error come from
};

// The mean of a profile over the slices with centres in [z_lo, z_hi], and its standard error from
// the per-block means of that range. NaN when no slice lies there.
struct BulkValue {
  double mean, error;
  std::size_t slices;
};

struct Profiles {
  std::vector<double> z;  // slice centres
  std::vector<ProfileColumn> columns;
  std::size_t blocks = 0;
  std::uint64_t samples = 0;
  const ProfileColumn& column(const std::string& name) const;
  BulkValue bulk(const std::string& name, double z_lo, double z_hi) const;
  // The ratio of two profiles' sums over the slices in [z_lo, z_hi], formed block by block.
  BulkValue bulk_ratio(const std::string& numerator, const std::string& denominator, double z_lo, double z_hi) const;
};

// Fraction of a sphere (Dim 3) or disk (Dim 2) of radius r centred at height zc that lies in [a, b).
template <int Dim>
double fraction_between(double zc, double r, double a, double b) {
  const double lo = std::max(a - zc, -r), hi = std::min(b - zc, r);
  if (hi <= lo) return 0.0;
  if constexpr (Dim == 3) {
    auto cap = [r](double u) { return r * r * u - u * u * u / 3.0; };
    return (cap(hi) - cap(lo)) / (4.0 / 3.0 * r * r * r);
  } else {
    auto segment = [r](double u) { return u * std::sqrt(std::max(r * r - u * u, 0.0)) + r * r * std::asin(std::clamp(u / r, -1.0, 1.0)); };
    return (segment(hi) - segment(lo)) / (3.14159265358979323846 * r * r);
  }
}

class SliceAverager {
 public:
  // Sums over the samples of one block, per slice.
  struct Sums {
    std::vector<double> volume, mass, mom_x, mom_y, mom_z, mvv_xx, mvv_yy, mvv_zz, mvv_xz, contacts, weight;
    std::vector<double> contact_xx, contact_yy, contact_zz, contact_xz;
    std::uint64_t samples = 0;
    template <class F>
    void for_each(F&& f) {
      f(volume); f(mass); f(mom_x); f(mom_y); f(mom_z); f(mvv_xx); f(mvv_yy); f(mvv_zz); f(mvv_xz);
      f(contacts); f(weight); f(contact_xx); f(contact_yy); f(contact_zz); f(contact_xz);
    }
  };

  SliceAverager() = default;
  SliceAverager(SliceLayout layout, std::size_t blocks, std::uint64_t samples_per_block);

  const SliceLayout& layout() const { return layout_; }
  // An averager that was never laid out (no averaging window) has nothing to report.
  bool complete() const { return blocks_ > 0 && finished_.size() == blocks_; }
  std::uint64_t samples() const;

  // Adds the current state as one sample to the open block.
  template <int Dim, class Law>
  void sample(const ParticleColumns<Dim>& p, const PeriodicBox& box, const ContactTable& table, const Law& law);

  // Means over the finished blocks and their standard errors (std / sqrt(blocks - 1) of block values).
  Profiles result() const;

  // Exact state, for checkpoints: the doubles' bits in text form.
  std::string serialize() const;
  static SliceAverager deserialize(const std::string& text);

 private:
  Sums empty_sums() const;
  void close_block_if_full();

  SliceLayout layout_;
  std::size_t blocks_ = 0;
  std::uint64_t samples_per_block_ = 0;
  Sums open_;
  std::vector<Sums> finished_;
  std::vector<double> scratch_contacts_;  // contacts per slot in the current sample
};

template <int Dim, class Law>
void SliceAverager::sample(const ParticleColumns<Dim>& p, const PeriodicBox& box, const ContactTable& table,
                           const Law& law) {
  if (complete()) return;
  const std::size_t n = p.size();
  scratch_contacts_.assign(n, 0.0);
  const double w = layout_.width;
  auto slice_range = [&](double lo, double hi) {
    const double first = std::floor((lo - layout_.z_min) / w), last = std::floor((hi - layout_.z_min) / w);
    const double top = static_cast<double>(layout_.count) - 1.0;
    return std::pair<std::ptrdiff_t, std::ptrdiff_t>{static_cast<std::ptrdiff_t>(std::max(first, 0.0)),
                                                     static_cast<std::ptrdiff_t>(std::min(last, top))};
  };
  // Contacts: the stress of each branch line, split by the length of it in each slice.
  for_each_contact(p, box, table, law, [&](std::size_t i, std::size_t j, const ContactKinematics& k, const ContactResult& r) {
    scratch_contacts_[i] += 1.0;
    scratch_contacts_[j] += 1.0;
    const double zi = p.pos_z[i], zj = zi - k.r12.z;
    const double lo = std::min(zi, zj), hi = std::max(zi, zj);
    const auto [first, last] = slice_range(lo, hi);
    const Vec3 f = r.force_i, b = k.r12;
    for (std::ptrdiff_t s = first; s <= last; ++s) {
      const double a = layout_.z_min + static_cast<double>(s) * w;
      const double share = hi > lo ? (std::min(hi, a + w) - std::max(lo, a)) / (hi - lo) : 1.0;
      if (share <= 0.0) continue;
      open_.contact_xx[s] += share * f.x * b.x;
      open_.contact_yy[s] += share * f.y * b.y;
      open_.contact_zz[s] += share * f.z * b.z;
      open_.contact_xz[s] += share * f.x * b.z;
    }
  });
  // Particles: their volume (and mass, momentum, contacts) shared among the slices they overlap.
  for (std::size_t i = 0; i < n; ++i) {
    if (p.frozen[i]) continue;
    const double zc = p.pos_z[i], r = p.radius[i];
    const auto [first, last] = slice_range(zc - r, zc + r);
    const double full = particle_volume<Dim>(r);
    const double m = p.mass[i], vx = p.vel_x[i], vy = p.vel_y[i], vz = p.vel_z[i];
    for (std::ptrdiff_t s = first; s <= last; ++s) {
      const double a = layout_.z_min + static_cast<double>(s) * w;
      const double f = fraction_between<Dim>(zc, r, a, a + w);
      if (f <= 0.0) continue;
      open_.weight[s] += f;
      open_.volume[s] += f * full;
      open_.mass[s] += f * m;
      open_.mom_x[s] += f * m * vx;
      open_.mom_y[s] += f * m * vy;
      open_.mom_z[s] += f * m * vz;
      open_.mvv_xx[s] += f * m * vx * vx;
      open_.mvv_yy[s] += f * m * vy * vy;
      open_.mvv_zz[s] += f * m * vz * vz;
      open_.mvv_xz[s] += f * m * vx * vz;
      open_.contacts[s] += f * scratch_contacts_[i];
    }
  }
  ++open_.samples;
  close_block_if_full();
}

}  // namespace dem
