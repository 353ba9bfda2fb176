// A hash of the whole particle state and contact history, independent of storage order (particles
// are visited by id, contacts by id pair), for bitwise repeatability checks across reruns and
// thread counts.
#pragma once

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <tuple>
#include <vector>

#include "kernel/contact_table.hpp"

namespace dem {

class Fnv1a {
 public:
  void add_bytes(const void* data, std::size_t size) {
    const auto* b = static_cast<const unsigned char*>(data);
    for (std::size_t k = 0; k < size; ++k) hash_ = (hash_ ^ b[k]) * 0x100000001b3ULL;
  }
  template <class T>
  void add(const T& v) { add_bytes(&v, sizeof(T)); }
  std::uint64_t value() const { return hash_; }

 private:
  std::uint64_t hash_ = 0xcbf29ce484222325ULL;
};

template <int Dim>
std::uint64_t state_hash(const ParticleColumns<Dim>& p, const ContactTable& table) {
  std::vector<ParticleIndex> by_id(p.size());
  for (std::size_t s = 0; s < p.size(); ++s) by_id[s] = static_cast<ParticleIndex>(s);
  std::sort(by_id.begin(), by_id.end(), [&](ParticleIndex a, ParticleIndex b) { return p.id[a] < p.id[b]; });
  Fnv1a h;
  for (ParticleIndex i : by_id) {
    p.for_each_column([&](const auto& column) { h.add(column[i]); });
  }
  std::vector<std::tuple<std::uint32_t, std::uint32_t, double, double, double>> contacts;
  for (std::size_t c = 0; c < table.size(); ++c) {
    std::uint32_t a = p.id[table.pair_i[c]].value, b = p.id[table.pair_j[c]].value;
    double sign = 1.0;
    if (a > b) {
      std::swap(a, b);
      sign = -1.0;
    }
    if (table.touching(c)) {
      const Vec3 u = table.shear(c);
      contacts.emplace_back(a, b, sign * u.x, sign * u.y, sign * u.z);
    }
  }
  std::sort(contacts.begin(), contacts.end());
  for (const auto& c : contacts) h.add(c);
  return h.value();
}

}  // namespace dem
