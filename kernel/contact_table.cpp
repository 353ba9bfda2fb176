#include "contact_table.hpp"

#include <algorithm>

namespace dem {

std::size_t restore_history(ContactTable& table, const std::vector<ParticleIndex>& slot_of_id,
                            const std::vector<CarriedHistory>& carried) {
  std::size_t lost = 0;
  // Each carried contact writes one distinct row entry: no race between iterations.
#pragma omp parallel for schedule(static) reduction(+ : lost)
  for (std::size_t k = 0; k < carried.size(); ++k) {
    const CarriedHistory& h = carried[k];
    const ParticleIndex a = slot_of_id[h.first.value];
    const ParticleIndex b = slot_of_id[h.second.value];
    const ParticleIndex lo = std::min(a, b), hi = std::max(a, b);
    const double sign = a == lo ? 1.0 : -1.0;  // u_t of the swapped orientation is -u_t
    bool found = false;
    for (std::uint32_t c = table.row_start[lo]; c < table.row_start[lo + 1]; ++c) {
      if (table.pair_j[c] != hi) continue;
      table.shear_x[c] = sign * h.shear_x;
      table.shear_y[c] = sign * h.shear_y;
      table.shear_z[c] = sign * h.shear_z;
      table.touching[c] = 1;
      found = true;
      break;
    }
    if (!found) ++lost;
  }
  return lost;
}

void balance_chunks(ContactTable& table, int threads, double contact_weight) {
  const std::size_t pairs = table.size();
  table.chunk_start.assign(static_cast<std::size_t>(threads) + 1, pairs);
  table.chunk_start[0] = 0;
  double total = static_cast<double>(pairs) + contact_weight * static_cast<double>(table.touching_count());
  double cost = 0.0;
  int next = 1;
  for (std::size_t c = 0; c < pairs && next < threads; ++c) {
    cost += 1.0 + contact_weight * table.touching[c];
    if (cost >= total * next / threads && c % 8 == 7) table.chunk_start[next++] = c + 1;
  }
}

}  // namespace dem
