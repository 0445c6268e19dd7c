// Building blocks for synthetic test inputs that are the same bits on every architecture (docs/cross.md).
//
// A test whose input is built with libm (std::sin, std::exp, std::log, Eigen::AngleAxis, which calls
// std::sin/std::cos/std::atan2) or with std::normal_distribution (std::log inside) gets a slightly
// different input on x86-64 (glibc picks FMA variants at run time) and on aarch64/armhf; a test that
// sits near one of its thresholds then passes on one and fails on the other, which says nothing about
// the code under test. These use only + - * / sqrt and the simulator's portable sin/cos/log
// (elbowcal/portable_math.hpp), so with -ffp-contract=off and EIGEN_DONT_VECTORIZE (top-level
// CMakeLists.txt) a seed gives the same input everywhere.
//
// Normal and Uniform are drop-ins for std::normal_distribution<double> / std::uniform_real_distribution
// <double> with the same algorithm as libstdc++ (Marsaglia's polar method over generate_canonical): on
// x86-64 they give the values the standard distributions gave, except where glibc's log and
// portable_log differ in the last bit, so the tests' figures hardly move.
#pragma once

#include <cmath>
#include <cstdint>
#include <limits>
#include <type_traits>

#include "elbowcal/portable_math.hpp"
#include "elbowcal/types.hpp"

namespace elbowcal::test {

// The simulator's sin and cos (portable_sin_sim, portable_cos_sim) under the names the tests use.
inline double portable_sin(double x) { return portable_sin_sim(x); }
inline double portable_cos(double x) { return portable_cos_sim(x); }

/// Uniform in [0, 1) from a 32- or 64-bit engine (std::mt19937, std::mt19937_64): libstdc++'s
/// generate_canonical<double, 53>, i.e. ceil(53 / bits) draws, sum(x_i 2^(bits i)) / 2^(bits m).
template <class Engine>
double canonical(Engine& engine) {
  static_assert(Engine::min() == 0, "engine must start at 0");
  constexpr bool k32 = Engine::max() == 0xFFFFFFFFull;
  constexpr bool k64 = Engine::max() == std::numeric_limits<uint64_t>::max();
  static_assert(k32 || k64, "a 32- or 64-bit engine");
  constexpr double range = k32 ? 4294967296.0 : 18446744073709551616.0;
  constexpr int draws = k32 ? 2 : 1;
  double sum = 0.0;
  double scale = 1.0;
  for (int k = 0; k < draws; ++k) {
    sum += static_cast<double>(engine()) * scale;
    scale *= range;
  }
  const double r = sum / scale;
  return r >= 1.0 ? 0x1.fffffffffffffp-1 : r;
}

/// std::uniform_real_distribution<double>(a, b), portable.
class Uniform {
 public:
  explicit Uniform(double a = 0.0, double b = 1.0) : a_(a), b_(b) {}
  template <class Engine>
  double operator()(Engine& engine) {
    return canonical(engine) * (b_ - a_) + a_;
  }

 private:
  double a_;
  double b_;
};

/// std::normal_distribution<double>(mean, stddev), portable: normals are made in pairs, the second
/// one waits in the object (as in libstdc++), so a new object per draw site gives the same stream.
class Normal {
 public:
  explicit Normal(double mean = 0.0, double stddev = 1.0) : mean_(mean), stddev_(stddev) {}
  template <class Engine>
  double operator()(Engine& engine) {
    double r = 0.0;
    if (saved_available_) {
      saved_available_ = false;
      r = saved_;
    } else {
      double x = 0.0;
      double y = 0.0;
      double r2 = 0.0;
      do {
        x = 2.0 * canonical(engine) - 1.0;
        y = 2.0 * canonical(engine) - 1.0;
        r2 = x * x + y * y;
      } while (r2 > 1.0 || r2 == 0.0);
      const double mult = std::sqrt(-2.0 * portable_log(r2) / r2);
      saved_ = x * mult;
      saved_available_ = true;
      r = y * mult;
    }
    return r * stddev_ + mean_;
  }

 private:
  double mean_;
  double stddev_;
  bool saved_available_ = false;
  double saved_ = 0.0;
};

// Several draws in one expression: C++ leaves the order in which function (and constructor) arguments
// are evaluated unspecified, and GCC evaluates them right to left on x86-64 but left to right on
// aarch64 and armhf, so `Vec3(g(rng), g(rng), g(rng))` is (z, y, x) of one architecture's stream on
// the other. These draw in sequence, in x86-64's order (the last component first), so the x86-64
// inputs, and the figures measured with them, stay what they were.

/// Vec3(d(e), d(e), d(e)), sequenced: z, then y, then x.
template <class Dist, class Engine>
Vec3 draw3(Dist& d, Engine& e) {
  const double z = d(e);
  const double y = d(e);
  const double x = d(e);
  return Vec3(x, y, z);
}

/// Eigen::Vector4d(d(e), d(e), d(e), d(e)), sequenced: the last component first.
template <class Dist, class Engine>
Eigen::Vector4d draw4(Dist& d, Engine& e) {
  const double c3 = d(e);
  const double c2 = d(e);
  const double c1 = d(e);
  const double c0 = d(e);
  return Eigen::Vector4d(c0, c1, c2, c3);
}

/// Quat(d(e), d(e), d(e), d(e)) (w, x, y, z), sequenced: z, y, x, then w.
template <class Dist, class Engine>
Quat draw_quat(Dist& d, Engine& e) {
  const Eigen::Vector4d c = draw4(d, e);
  return Quat(c[0], c[1], c[2], c[3]);
}

/// e^x, portable (Cody-Waite reduction by ln 2, Taylor series to degree 16 on |r| <= ln(2)/2: within a
/// few ulp). Finite x with |x| < 700.
inline double exp(double x) {
  constexpr double kLn2Hi = 6.93147180369123816490e-01;  // ln 2, upper bits (exact times small k)
  constexpr double kLn2Lo = 1.90821492927058770002e-10;  // ln 2 - kLn2Hi
  constexpr double kInvLn2 = 1.44269504088896338700e+00;
  const double k = std::nearbyint(x * kInvLn2);
  const double r = (x - k * kLn2Hi) - k * kLn2Lo;
  double term = 1.0;
  double sum = 1.0;
  for (int n = 1; n <= 16; ++n) {
    term = term * r / n;
    sum += term;
  }
  return std::ldexp(sum, static_cast<int>(k));
}

/// The rotation by angle [rad] about a unit axis: Quat(Eigen::AngleAxisd(angle, axis)), portable.
inline Quat angle_axis(double angle_rad, const Vec3& unit_axis) {
  double s = 0.0;
  double c = 0.0;
  portable_sincos_sim(0.5 * angle_rad, s, c);
  return Quat(c, s * unit_axis.x(), s * unit_axis.y(), s * unit_axis.z());
}

/// The rotation by the rotation vector v [rad] (angle |v| about v / |v|).
inline Quat rotation_vector(const Vec3& v) {
  const double n = v.norm();
  if (n < 1e-15) return Quat::Identity();
  return angle_axis(n, v / n);
}

/// Angle in [0, pi] and unit axis of a unit quaternion: Eigen::AngleAxisd(q), portable.
inline void to_angle_axis(const Quat& q, double& angle_rad, Vec3& unit_axis) {
  const double n = q.vec().norm();
  if (n < std::numeric_limits<double>::min()) {
    angle_rad = 0.0;
    unit_axis = Vec3::UnitX();
    return;
  }
  angle_rad = 2.0 * portable_atan2(n, std::abs(q.w()));
  unit_axis = (q.w() < 0.0 ? -1.0 : 1.0) * q.vec() / n;
}

/// Angle of the rotation between two unit quaternions [rad], in [0, pi].
inline double angle_between(const Quat& a, const Quat& b) {
  const Quat d = a * b.conjugate();
  return 2.0 * portable_atan2(d.vec().norm(), std::abs(d.w()));
}

}  // namespace elbowcal::test
