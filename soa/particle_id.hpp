// Stable particle identity versus storage slot.
//
// A Morton reorder moves particles between slots; contacts and files name particles by id. Two
// distinct types make it a compile error to index a column with an id or to match contacts by slot.
#pragma once

#include <cstdint>

namespace dem {

// Stable identity of a particle for its whole life (LAMMPS atom id, checkpoint key).
struct ParticleId {
  std::uint32_t value = 0;
  friend constexpr bool operator==(ParticleId, ParticleId) = default;
  friend constexpr auto operator<=>(ParticleId, ParticleId) = default;
};

// Storage slot of a particle in the columns; valid until the next reorder.
using ParticleIndex = std::uint32_t;

}  // namespace dem
