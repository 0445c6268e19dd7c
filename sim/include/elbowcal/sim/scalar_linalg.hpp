// Small 3-D linear algebra written out in scalar code with a fixed evaluation order. Eigen vectorises
// fixed-size products and reductions differently on x86-64 (SSE2, separate multiply and add), aarch64
// (NEON, fused multiply-add in pmadd whatever -ffp-contract says) and armhf (scalar), so its results
// differ in the last bits between the three. The simulator uses these instead for every product, cross
// product and norm, so a seed gives the same bytes on each (elementwise Eigen operations such as v * s
// or v + w are exact per lane and stay).
#pragma once

#include <cmath>

#include "elbowcal/types.hpp"

namespace elbowcal::sim::scalar {

inline double dot(const Vec3& a, const Vec3& b) { return (a[0] * b[0] + a[1] * b[1]) + a[2] * b[2]; }

inline Vec3 cross(const Vec3& a, const Vec3& b) {
  return Vec3(a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]);
}

inline double norm(const Vec3& v) { return std::sqrt(dot(v, v)); }

inline Vec3 normalized(const Vec3& v) {
  const double n = norm(v);
  return n > 0.0 ? Vec3(v[0] / n, v[1] / n, v[2] / n) : v;
}

/// m v
inline Vec3 mul(const Mat3& m, const Vec3& v) {
  return Vec3((m(0, 0) * v[0] + m(0, 1) * v[1]) + m(0, 2) * v[2],
              (m(1, 0) * v[0] + m(1, 1) * v[1]) + m(1, 2) * v[2],
              (m(2, 0) * v[0] + m(2, 1) * v[1]) + m(2, 2) * v[2]);
}

/// m^T v
inline Vec3 mul_transposed(const Mat3& m, const Vec3& v) {
  return Vec3((m(0, 0) * v[0] + m(1, 0) * v[1]) + m(2, 0) * v[2],
              (m(0, 1) * v[0] + m(1, 1) * v[1]) + m(2, 1) * v[2],
              (m(0, 2) * v[0] + m(1, 2) * v[1]) + m(2, 2) * v[2]);
}

/// a b
inline Mat3 mul(const Mat3& a, const Mat3& b) {
  Mat3 r;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) r(i, j) = (a(i, 0) * b(0, j) + a(i, 1) * b(1, j)) + a(i, 2) * b(2, j);
  }
  return r;
}

/// Rotation matrix of a unit quaternion (w, x, y, z).
inline Mat3 to_matrix(const Quat& q) {
  const double w = q.w(), x = q.x(), y = q.y(), z = q.z();
  Mat3 r;
  r << 1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y),
      2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x),
      2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y);
  return r;
}

inline Quat normalized(const Quat& q) {
  const double n = std::sqrt(((q.w() * q.w() + q.x() * q.x()) + q.y() * q.y()) + q.z() * q.z());
  return Quat(q.w() / n, q.x() / n, q.y() / n, q.z() / n);
}

/// Unit quaternion of a rotation matrix (Shepperd: the largest of w, x, y, z first, for accuracy),
/// with w >= 0.
inline Quat to_quat(const Mat3& m) {
  const double trace = (m(0, 0) + m(1, 1)) + m(2, 2);
  double w, x, y, z;
  if (trace >= m(0, 0) && trace >= m(1, 1) && trace >= m(2, 2)) {
    const double s = 2.0 * std::sqrt(1.0 + trace);  // 4 w
    w = 0.25 * s;
    x = (m(2, 1) - m(1, 2)) / s;
    y = (m(0, 2) - m(2, 0)) / s;
    z = (m(1, 0) - m(0, 1)) / s;
  } else if (m(0, 0) >= m(1, 1) && m(0, 0) >= m(2, 2)) {
    const double s = 2.0 * std::sqrt(((1.0 + m(0, 0)) - m(1, 1)) - m(2, 2));  // 4 x
    w = (m(2, 1) - m(1, 2)) / s;
    x = 0.25 * s;
    y = (m(0, 1) + m(1, 0)) / s;
    z = (m(0, 2) + m(2, 0)) / s;
  } else if (m(1, 1) >= m(2, 2)) {
    const double s = 2.0 * std::sqrt(((1.0 + m(1, 1)) - m(0, 0)) - m(2, 2));  // 4 y
    w = (m(0, 2) - m(2, 0)) / s;
    x = (m(0, 1) + m(1, 0)) / s;
    y = 0.25 * s;
    z = (m(1, 2) + m(2, 1)) / s;
  } else {
    const double s = 2.0 * std::sqrt(((1.0 + m(2, 2)) - m(0, 0)) - m(1, 1));  // 4 z
    w = (m(1, 0) - m(0, 1)) / s;
    x = (m(0, 2) + m(2, 0)) / s;
    y = (m(1, 2) + m(2, 1)) / s;
    z = 0.25 * s;
  }
  if (w < 0.0) {
    w = -w;
    x = -x;
    y = -y;
    z = -z;
  }
  return normalized(Quat(w, x, y, z));
}

}  // namespace elbowcal::sim::scalar
