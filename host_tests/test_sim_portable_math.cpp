// The simulator's portable sin/cos/log agree with libm to within 2 ulp over the ranges it uses and far
// beyond, and keep the exact special values.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

#include "elbowcal/portable_math.hpp"

namespace {

using namespace elbowcal;

double ulp(double x) {
  x = std::abs(x);
  if (x < std::numeric_limits<double>::min()) return std::numeric_limits<double>::denorm_min();
  return std::nextafter(x, std::numeric_limits<double>::infinity()) - x;
}

TEST(SimPortableMath, SinCosMatchLibm) {
  std::mt19937_64 rng(7);
  const double ranges[] = {1e-8, 0.8, 3.2, 10.0, 1e3, 1e6};
  int checked = 0;
  for (double range : ranges) {
    std::uniform_real_distribution<double> dist(-range, range);
    for (int i = 0; i < 200000; ++i) {
      const double x = dist(rng);
      double s = 0.0, c = 0.0;
      portable_sincos_sim(x, s, c);
      const double rs = std::sin(x);
      const double rc = std::cos(x);
      ASSERT_LE(std::abs(s - rs), 2.0 * ulp(rs)) << "sin(" << x << ")";
      ASSERT_LE(std::abs(c - rc), 2.0 * ulp(rc)) << "cos(" << x << ")";
      ASSERT_EQ(s, portable_sin_sim(x));
      ASSERT_EQ(c, portable_cos_sim(x));
      ++checked;
    }
  }
  EXPECT_EQ(checked, 1200000);
  // Near the multiples of pi/2, where a naive reduction loses every digit: the result there is ~1e-16 k
  // and the 113-bit pi/2 leaves an absolute error ~1e-32 (a relative 1e-16 of the result).
  for (int k = -2000; k <= 2000; ++k) {
    const double x = k * 1.5707963267948966;
    ASSERT_LE(std::abs(portable_sin_sim(x) - std::sin(x)), 2.0 * ulp(std::sin(x)) + 1e-30) << "k " << k;
    ASSERT_LE(std::abs(portable_cos_sim(x) - std::cos(x)), 2.0 * ulp(std::cos(x)) + 1e-30) << "k " << k;
    if (k % 2 != 0) {
      ASSERT_LE(std::abs(portable_cos_sim(x)), 1e-12) << "k " << k;
    }
  }
  EXPECT_EQ(portable_sin_sim(0.0), 0.0);
  EXPECT_EQ(portable_cos_sim(0.0), 1.0);
  EXPECT_TRUE(std::signbit(portable_sin_sim(-0.0)));
  EXPECT_TRUE(std::isnan(portable_sin_sim(std::numeric_limits<double>::infinity())));
  EXPECT_TRUE(std::isnan(portable_cos_sim(std::nan(""))));
}

TEST(SimPortableMath, LogMatchesLibm) {
  std::mt19937_64 rng(8);
  std::uniform_real_distribution<double> mant(0.5, 1.0);
  std::uniform_int_distribution<int> expo(-1074, 1023);
  for (int i = 0; i < 500000; ++i) {
    const int e = i % 4 == 0 ? expo(rng) : expo(rng) / 64;  // sequenced: the exponent first, as on x86-64
    const double m = mant(rng);
    const double x = std::ldexp(m, e);
    if (x == 0.0 || std::isinf(x)) continue;
    const double r = std::log(x);
    ASSERT_LE(std::abs(portable_log(x) - r), 2.0 * ulp(r)) << "log(" << x << ")";
  }
  // The simulator's use: s in (0, 1) from the polar method.
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  for (int i = 0; i < 200000; ++i) {
    const double x = unit(rng);
    if (x == 0.0) continue;
    ASSERT_LE(std::abs(portable_log(x) - std::log(x)), 2.0 * ulp(std::log(x))) << "log(" << x << ")";
  }
  EXPECT_EQ(portable_log(1.0), 0.0);
  EXPECT_EQ(portable_log(0.0), -std::numeric_limits<double>::infinity());
  EXPECT_TRUE(std::isnan(portable_log(-1.0)));
  EXPECT_EQ(portable_log(std::numeric_limits<double>::infinity()), std::numeric_limits<double>::infinity());
}

}  // namespace
