#include "elbowcal/sim/random.hpp"

#include <cmath>

#include "elbowcal/portable_math.hpp"
#include "elbowcal/sim/scalar_linalg.hpp"

namespace elbowcal::sim {

uint64_t mix_seed(uint64_t seed, uint64_t stream) {
  uint64_t z = seed + 0x9E3779B97F4A7C15ULL * (stream + 1);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

double Rng::uniform01() {
  // 53 random mantissa bits: exactly representable, never 1.0.
  return static_cast<double>(engine_() >> 11) * 0x1.0p-53;
}

double Rng::normal() {
  if (has_spare_) {
    has_spare_ = false;
    return spare_;
  }
  double u = 0.0;
  double v = 0.0;
  double s = 0.0;
  do {
    u = 2.0 * uniform01() - 1.0;
    v = 2.0 * uniform01() - 1.0;
    s = u * u + v * v;
  } while (s >= 1.0 || s == 0.0);
  const double factor = std::sqrt(-2.0 * portable_log(s) / s);
  spare_ = v * factor;
  has_spare_ = true;
  return u * factor;
}

Vec3 Rng::normal3(double sigma) {
  const double x = normal();
  const double y = normal();
  const double z = normal();
  return Vec3(x, y, z) * sigma;
}

Vec3 Rng::unit_vector() {
  // Normalised Gaussian vector: isotropic. Rejects the (practically impossible) tiny vectors.
  for (;;) {
    const Vec3 v = normal3(1.0);
    const double n = scalar::norm(v);
    if (n > 1e-6) return v / n;
  }
}

Quat Rng::rotation() {
  const double u1 = uniform01();
  const double u2 = uniform01();
  const double u3 = uniform01();
  const double r1 = std::sqrt(1.0 - u1);
  const double r2 = std::sqrt(u1);
  const double a2 = 2.0 * kPi * u2;
  const double a3 = 2.0 * kPi * u3;
  double s2 = 0.0, c2 = 0.0, s3 = 0.0, c3 = 0.0;
  portable_sincos_sim(a2, s2, c2);
  portable_sincos_sim(a3, s3, c3);
  Quat q(r2 * c3, r1 * s2, r1 * c2, r2 * s3);
  return scalar::normalized(q);
}

Vec3 Rng::tilted(const Vec3& axis, double max_angle_rad) {
  const Vec3 n = scalar::normalized(axis);
  // Any unit vector perpendicular to n, then a random direction around n.
  const Vec3 helper = std::abs(n.x()) < 0.9 ? Vec3::UnitX() : Vec3::UnitY();
  const Vec3 p1 = scalar::normalized(scalar::cross(n, helper));
  const Vec3 p2 = scalar::cross(n, p1);
  const double around = 2.0 * kPi * uniform01();
  const double tilt = max_angle_rad * std::sqrt(uniform01());
  const Vec3 dir = portable_cos_sim(around) * p1 + portable_sin_sim(around) * p2;
  return scalar::normalized(Vec3(portable_cos_sim(tilt) * n + portable_sin_sim(tilt) * dir));
}

}  // namespace elbowcal::sim
