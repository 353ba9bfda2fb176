// The contact-pair table: every candidate pair (closer than R_i + R_j + skin at the last build)
// once, grouped by pair_i in slot order (CSR rows), with the tangential history of each pair.
// History is zero for pairs that do not touch; a pair that stops touching has its history reset
// by the force loop, so a fresh contact always starts from u_t = 0 (the paper's rule).
//
// Across a rebuild or reorder, history moves by stable particle ids: carry_history() records the
// touching pairs as (id, id, u_t) before, restore_history() finds each in the new table after.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "soa/particle_columns.hpp"

namespace dem {

struct ContactTable {
  std::vector<ParticleIndex> pair_i, pair_j;  // pair_i < pair_j
  std::vector<double> shear_x, shear_y, shear_z;
  std::vector<std::uint8_t> touching;         // 1 if the pair touched at the last force evaluation
  std::vector<std::uint32_t> row_start;       // pairs of i: [row_start[i], row_start[i + 1])
  // Thread t's pairs in the force loop: [chunk_start[t], chunk_start[t + 1]), set at each build
  // so that every thread gets the same estimated cost (see balance_chunks).
  std::vector<std::size_t> chunk_start;

  std::size_t size() const { return pair_i.size(); }
  std::size_t touching_count() const {
    std::size_t n = 0;
    for (std::uint8_t t : touching) n += t;
    return n;
  }

  std::size_t bytes() const {
    return (pair_i.capacity() + pair_j.capacity()) * sizeof(ParticleIndex) +
           (shear_x.capacity() + shear_y.capacity() + shear_z.capacity()) * sizeof(double) +
           touching.capacity() + row_start.capacity() * sizeof(std::uint32_t);
  }
};

// Cuts the pairs into `threads` contiguous chunks of equal estimated cost: 1 per listed pair (the
// touch test) plus `contact_weight` per pair touching now (the contact law). Contacts crowd the
// dense bottom of a chute, so equal pair counts would leave the thread with the bottom slower.
void balance_chunks(ContactTable& table, int threads, double contact_weight = 7.0);

// One touching contact named by ids, oriented as stored (u_t belongs to particle `first`).
struct CarriedHistory {
  ParticleId first, second;
  double shear_x, shear_y, shear_z;
};

template <int Dim>
std::vector<CarriedHistory> carry_history(const ContactTable& table, const ParticleColumns<Dim>& p) {
  std::vector<CarriedHistory> carried;
  for (std::size_t c = 0; c < table.size(); ++c) {
    if (table.shear_x[c] == 0.0 && table.shear_y[c] == 0.0 && table.shear_z[c] == 0.0) continue;
    carried.push_back({p.id[table.pair_i[c]], p.id[table.pair_j[c]], table.shear_x[c], table.shear_y[c],
                       table.shear_z[c]});
  }
  return carried;
}

// slot_of_id[id] is the current slot of each id. A carried contact missing from the new table
// cannot be touching (the skin guarantees it), so it is dropped; the count is returned so tests
// can assert that it is zero.
std::size_t restore_history(ContactTable& table, const std::vector<ParticleIndex>& slot_of_id,
                            const std::vector<CarriedHistory>& carried);

}  // namespace dem
