// Uniform doubles from a 64-bit generator's bits, for the scenes and the driver's kicks.
#pragma once

#include <random>

namespace dem {

// Bits of the generator straight into [0, 1): the same doubles with every standard library,
// where std::uniform_real_distribution's algorithm is the library's own.
inline double unit_interval(std::mt19937_64& rng) { return static_cast<double>(rng() >> 11) * 0x1.0p-53; }

}  // namespace dem
