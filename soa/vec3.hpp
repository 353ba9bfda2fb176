// A 3-vector over a number type R: double in scalar code, an 8-lane SIMD double in the vector
// contact loop (kernel/simd_double8.hpp). The operators are hidden friends so that a double
// constant converts to R. The particle columns stay plain arrays; Eigen is used for set-up maths.
#pragma once

#include <cmath>

namespace dem {

template <class R>
struct Vec3T {
  R x{}, y{}, z{};

  constexpr Vec3T& operator+=(const Vec3T& o) { x = x + o.x; y = y + o.y; z = z + o.z; return *this; }
  constexpr Vec3T& operator-=(const Vec3T& o) { x = x - o.x; y = y - o.y; z = z - o.z; return *this; }
  constexpr Vec3T& operator*=(R s) { x = x * s; y = y * s; z = z * s; return *this; }

  friend constexpr Vec3T operator+(Vec3T a, const Vec3T& b) { return a += b; }
  friend constexpr Vec3T operator-(Vec3T a, const Vec3T& b) { return a -= b; }
  friend constexpr Vec3T operator-(const Vec3T& a) { return {-a.x, -a.y, -a.z}; }
  friend constexpr Vec3T operator*(R s, Vec3T a) { return a *= s; }
  friend constexpr Vec3T operator*(Vec3T a, R s) { return a *= s; }
  friend constexpr R dot(const Vec3T& a, const Vec3T& b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
  friend constexpr Vec3T cross(const Vec3T& a, const Vec3T& b) {
    return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
  }
};

using Vec3 = Vec3T<double>;

inline double norm(const Vec3& a) { return std::sqrt(dot(a, a)); }

// Lane-wise choice, so that a law can be written once for scalar and vector numbers.
constexpr double select(bool m, double a, double b) { return m ? a : b; }
template <class M, class R>
constexpr Vec3T<R> select(M m, const Vec3T<R>& a, const Vec3T<R>& b) {
  return {select(m, a.x, b.x), select(m, a.y, b.y), select(m, a.z, b.z)};
}

}  // namespace dem
