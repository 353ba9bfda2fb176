// Morton (Z-order) codes: interleaved bits of cell coordinates, so that cells close on the curve
// are close in space and particles stored in curve order share cache lines with their neighbours.
#pragma once

#include <cstdint>

namespace dem {

// Spreads the low 21 bits of v so that bit k moves to bit 3k.
constexpr std::uint64_t spread_bits_3(std::uint64_t v) {
  v &= 0x1fffffULL;
  v = (v | (v << 32)) & 0x1f00000000ffffULL;
  v = (v | (v << 16)) & 0x1f0000ff0000ffULL;
  v = (v | (v << 8)) & 0x100f00f00f00f00fULL;
  v = (v | (v << 4)) & 0x10c30c30c30c30c3ULL;
  v = (v | (v << 2)) & 0x1249249249249249ULL;
  return v;
}

constexpr std::uint64_t compact_bits_3(std::uint64_t v) {
  v &= 0x1249249249249249ULL;
  v = (v | (v >> 2)) & 0x10c30c30c30c30c3ULL;
  v = (v | (v >> 4)) & 0x100f00f00f00f00fULL;
  v = (v | (v >> 8)) & 0x1f0000ff0000ffULL;
  v = (v | (v >> 16)) & 0x1f00000000ffffULL;
  v = (v | (v >> 32)) & 0x1fffffULL;
  return v;
}

// Spreads the low 32 bits of v so that bit k moves to bit 2k.
constexpr std::uint64_t spread_bits_2(std::uint64_t v) {
  v &= 0xffffffffULL;
  v = (v | (v << 16)) & 0x0000ffff0000ffffULL;
  v = (v | (v << 8)) & 0x00ff00ff00ff00ffULL;
  v = (v | (v << 4)) & 0x0f0f0f0f0f0f0f0fULL;
  v = (v | (v << 2)) & 0x3333333333333333ULL;
  v = (v | (v << 1)) & 0x5555555555555555ULL;
  return v;
}

constexpr std::uint64_t compact_bits_2(std::uint64_t v) {
  v &= 0x5555555555555555ULL;
  v = (v | (v >> 1)) & 0x3333333333333333ULL;
  v = (v | (v >> 2)) & 0x0f0f0f0f0f0f0f0fULL;
  v = (v | (v >> 4)) & 0x00ff00ff00ff00ffULL;
  v = (v | (v >> 8)) & 0x0000ffff0000ffffULL;
  v = (v | (v >> 16)) & 0x00000000ffffffffULL;
  return v;
}

constexpr std::uint64_t morton_encode_3(std::uint32_t x, std::uint32_t y, std::uint32_t z) {
  return spread_bits_3(x) | (spread_bits_3(y) << 1) | (spread_bits_3(z) << 2);
}
constexpr std::uint64_t morton_encode_2(std::uint32_t x, std::uint32_t z) {
  return spread_bits_2(x) | (spread_bits_2(z) << 1);
}

struct MortonCell3 { std::uint32_t x, y, z; };
constexpr MortonCell3 morton_decode_3(std::uint64_t code) {
  return {static_cast<std::uint32_t>(compact_bits_3(code)), static_cast<std::uint32_t>(compact_bits_3(code >> 1)),
          static_cast<std::uint32_t>(compact_bits_3(code >> 2))};
}
struct MortonCell2 { std::uint32_t x, z; };
constexpr MortonCell2 morton_decode_2(std::uint64_t code) {
  return {static_cast<std::uint32_t>(compact_bits_2(code)), static_cast<std::uint32_t>(compact_bits_2(code >> 1))};
}

}  // namespace dem
