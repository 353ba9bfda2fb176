// Morton codes: encode and decode are inverse, and the code keeps each axis's order.
#include <doctest/doctest.h>

#include <random>

#include "soa/morton.hpp"

using namespace dem;

TEST_CASE("Morton codes round-trip in 3D and 2D over the whole coordinate range") {
  std::mt19937_64 rng(3);
  std::uniform_int_distribution<std::uint32_t> coord3(0, (1u << 21) - 1), coord2(0, 0xffffffffu);
  for (int k = 0; k < 100000; ++k) {
    const std::uint32_t x = coord3(rng), y = coord3(rng), z = coord3(rng);
    const MortonCell3 c = morton_decode_3(morton_encode_3(x, y, z));
    REQUIRE(c.x == x);
    REQUIRE(c.y == y);
    REQUIRE(c.z == z);
    const std::uint32_t a = coord2(rng), b = coord2(rng);
    const MortonCell2 d = morton_decode_2(morton_encode_2(a, b));
    REQUIRE(d.x == a);
    REQUIRE(d.z == b);
  }
  CHECK(morton_encode_3(1, 0, 0) == 1);
  CHECK(morton_encode_3(0, 1, 0) == 2);
  CHECK(morton_encode_3(0, 0, 1) == 4);
  CHECK(morton_encode_3((1u << 21) - 1, (1u << 21) - 1, (1u << 21) - 1) == (1ULL << 63) - 1);
}

TEST_CASE("a Morton code grows with each coordinate when the others are fixed") {
  for (std::uint32_t x = 0; x < 200; ++x) {
    CHECK(morton_encode_3(x + 1, 7, 9) > morton_encode_3(x, 7, 9));
    CHECK(morton_encode_2(5, x + 1) > morton_encode_2(5, x));
  }
}
