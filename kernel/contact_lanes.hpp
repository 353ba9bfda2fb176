// The lane type of the contact loop on this build: Double8 where AVX-512 is, Double4 where only
// AVX2 is, none elsewhere (the scalar loop then runs alone). DEM_CONTACT_LANES says which.
#pragma once

#include "kernel/simd_double4.hpp"
#include "kernel/simd_double8.hpp"

namespace dem {

#if defined(DEM_SIMD_DOUBLE8)
#define DEM_CONTACT_LANES 8
using ContactLanes = Double8;
#elif defined(DEM_SIMD_DOUBLE4)
#define DEM_CONTACT_LANES 4
using ContactLanes = Double4;
#endif

}  // namespace dem
