// Fixed<F>: rounding, saturation and overflow behaviour; the fixed-point filter's headroom.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

#include "elbowcal/fixed_point.hpp"
#include "elbowcal/orientation_filter.hpp"
#include "test_portable_inputs.hpp"

namespace elbowcal {
namespace {

using Q = Q7_24;
constexpr double kLsb = 1.0 / 16777216.0;  // 2^-24

struct SaturationCounter {
  uint64_t start = Q::saturation_count();
  uint64_t delta() const { return Q::saturation_count() - start; }
};

TEST(FixedPoint, ConversionRoundsToNearest) {
  EXPECT_EQ(Q(1.0).raw(), 1 << 24);
  EXPECT_EQ(Q(-1.0).raw(), -(1 << 24));
  EXPECT_EQ(Q(0.4 * kLsb).raw(), 0);
  EXPECT_EQ(Q(0.6 * kLsb).raw(), 1);
  EXPECT_EQ(Q(0.5 * kLsb).raw(), 1);    // ties away from zero
  EXPECT_EQ(Q(-0.5 * kLsb).raw(), -1);
  EXPECT_DOUBLE_EQ(Q(3.25).to_double(), 3.25);
  EXPECT_DOUBLE_EQ(Q(-100.125).to_double(), -100.125);
}

TEST(FixedPoint, ConversionSaturatesAndCounts) {
  SaturationCounter c;
  EXPECT_EQ(Q(1e9).raw(), Q::kRawMax);
  EXPECT_EQ(Q(-1e9).raw(), Q::kRawMin);
  EXPECT_EQ(Q(std::numeric_limits<double>::infinity()).raw(), Q::kRawMax);
  EXPECT_EQ(Q(-std::numeric_limits<double>::infinity()).raw(), Q::kRawMin);
  EXPECT_EQ(c.delta(), 4u);
  EXPECT_EQ(Q(std::numeric_limits<double>::quiet_NaN()).raw(), 0);
  EXPECT_EQ(c.delta(), 4u) << "NaN maps to 0 and is not a saturation";
  EXPECT_NEAR(Q::max().to_double(), 128.0, 1e-6);
  EXPECT_EQ(Q::lowest().raw(), -Q::max().raw()) << "symmetric range";
}

TEST(FixedPoint, AdditionSaturates) {
  SaturationCounter c;
  EXPECT_EQ((Q(100.0) + Q(100.0)).raw(), Q::kRawMax);
  EXPECT_EQ((Q(-100.0) - Q(100.0)).raw(), Q::kRawMin);
  EXPECT_EQ((Q::max() + Q::epsilon()).raw(), Q::kRawMax);
  EXPECT_EQ(c.delta(), 3u);
  EXPECT_EQ((Q(1.5) + Q(-0.25)).to_double(), 1.25);
  EXPECT_EQ((Q::max() - Q::max()).raw(), 0);
  EXPECT_EQ(c.delta(), 3u);
}

TEST(FixedPoint, NegationNeverOverflows) {
  EXPECT_EQ((-Q::lowest()).raw(), Q::kRawMax);
  EXPECT_EQ((-Q::max()).raw(), Q::kRawMin);
  EXPECT_EQ(Q::from_raw(std::numeric_limits<int32_t>::min()).raw(), Q::kRawMin) << "INT32_MIN clamps";
  EXPECT_EQ(fixed_abs(Q::lowest()).raw(), Q::kRawMax);
}

TEST(FixedPoint, MultiplicationRoundsAndSaturates) {
  EXPECT_DOUBLE_EQ((Q(1.5) * Q(-2.0)).to_double(), -3.0);
  // 2^-24 * 0.5 = half an LSB: rounds away from zero in both signs.
  EXPECT_EQ((Q::epsilon() * Q(0.5)).raw(), 1);
  EXPECT_EQ((-Q::epsilon() * Q(0.5)).raw(), -1);
  EXPECT_EQ((Q::epsilon() * Q(0.25)).raw(), 0);
  SaturationCounter c;
  EXPECT_EQ((Q(16.0) * Q(16.0)).raw(), Q::kRawMax);   // 256 > 128
  EXPECT_EQ((Q(-16.0) * Q(16.0)).raw(), Q::kRawMin);
  EXPECT_EQ((Q::max() * Q::max()).raw(), Q::kRawMax);
  EXPECT_EQ((Q::lowest() * Q::lowest()).raw(), Q::kRawMax);
  EXPECT_EQ(c.delta(), 4u);
}

TEST(FixedPoint, DivisionRoundsAndHandlesZero) {
  EXPECT_DOUBLE_EQ((Q(3.0) / Q(2.0)).to_double(), 1.5);
  EXPECT_NEAR((Q(1.0) / Q(3.0)).to_double(), 1.0 / 3.0, 0.5 * kLsb);
  EXPECT_NEAR((Q(-1.0) / Q(3.0)).to_double(), -1.0 / 3.0, 0.5 * kLsb);
  SaturationCounter c;
  EXPECT_EQ((Q(1.0) / Q(0.0)).raw(), Q::kRawMax);
  EXPECT_EQ((Q(-1.0) / Q(0.0)).raw(), Q::kRawMin);
  EXPECT_EQ((Q(0.0) / Q(0.0)).raw(), 0);
  EXPECT_EQ((Q(100.0) / Q(0.01)).raw(), Q::kRawMax);
  EXPECT_EQ((Q(-100.0) / Q(0.01)).raw(), Q::kRawMin);
  EXPECT_EQ(c.delta(), 4u);
}

TEST(FixedPoint, SqrtExactAndMonotonic) {
  EXPECT_DOUBLE_EQ(fixed_sqrt(Q(4.0)).to_double(), 2.0);
  EXPECT_DOUBLE_EQ(fixed_sqrt(Q(0.25)).to_double(), 0.5);
  EXPECT_EQ(fixed_sqrt(Q(0.0)).raw(), 0);
  EXPECT_EQ(fixed_sqrt(Q(-1.0)).raw(), 0);
  EXPECT_NEAR(fixed_sqrt(Q::max()).to_double(), std::sqrt(128.0), 1e-6);
  int32_t last = 0;
  for (int32_t raw = 1; raw < (1 << 20); raw += 37) {
    const int32_t r = fixed_sqrt(Q::from_raw(raw)).raw();
    ASSERT_GE(r, last);
    last = r;
  }
}

TEST(FixedPoint, ReciprocalOfCounts) {
  using Traits = ScalarTraits<Q>;
  EXPECT_DOUBLE_EQ(Traits::reciprocal(1).to_double(), 1.0);
  EXPECT_NEAR(Traits::reciprocal(857).to_double(), 1.0 / 857.0, 0.5 * kLsb);
  EXPECT_NEAR(Traits::reciprocal(4000000000u).to_double(), 0.0, kLsb);
  EXPECT_EQ(Traits::reciprocal(0).raw(), Q::kRawMax);
}

TEST(FixedPoint, RandomOperationsMatchDoubleWithinOneLsb) {
  for (unsigned seed = 1; seed <= 4; ++seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(-10.0, 10.0);
    for (int i = 0; i < 20000; ++i) {
      const Q a(u(rng)), b(u(rng));
      const double da = a.to_double(), db = b.to_double();
      ASSERT_NEAR((a + b).to_double(), da + db, 0.0);
      ASSERT_NEAR((a - b).to_double(), da - db, 0.0);
      ASSERT_NEAR((a * b).to_double(), da * db, 0.5 * kLsb);
      if (std::fabs(db) > 0.1) {
        ASSERT_NEAR((a / b).to_double(), da / db, 0.5 * kLsb + 1e-12);
      }
      ASSERT_NEAR(fixed_sqrt(fixed_abs(a)).to_double(), std::sqrt(std::fabs(da)), kLsb);
      ASSERT_EQ(a < b, da < db);
    }
  }
}

TEST(FixedPoint, FilterCoefficientsFitAtEveryRate) {
  for (double rate_hz : {25.0, 50.0, 95.238, 100.0, 104.0, 285.714, 416.0, 833.0, 1666.0}) {
    SaturationCounter c;
    OrientationFilter<Q> f({}, 1.0 / rate_hz);
    EXPECT_EQ(c.delta(), 0u) << rate_hz << " Hz: a coefficient saturated";
  }
}

/// Spins at up to 2000 deg/s with 16 g impacts; the fixed-point filter must track the double one.
TEST(FixedPoint, FilterHeadroom2000DpsAnd16g) {
  for (unsigned seed = 1; seed <= 3; ++seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    const double ts = 0.01;
    OrientationFilter<double> ref({}, ts);
    OrientationFilter<Q> fixed({}, ts);
    Quat q_true = Quat::Identity();
    const Vec3 field(0.0, 20.0, -40.0);
    Vec3 tap_enu = Vec3::Zero();
    double worst = 0.0;
    for (int i = 0; i < 60 * 100; ++i) {
      // Bursts of 2000 deg/s about random axes, separated by slow motion.
      const bool burst = (i / 100) % 5 == 2;
      Vec3 rate = elbowcal::test::draw3(u, rng).normalized() * ((burst ? 2000.0 : 20.0) * kRadPerDeg);
      if (burst) rate = Vec3(1.0, 0.5, -0.3).normalized() * (2000.0 * kRadPerDeg);
      q_true = q_true * Quat(test::angle_axis(rate.norm() * ts, rate.normalized()));
      q_true.normalize();
      const Mat3 r_se = q_true.toRotationMatrix().transpose();
      Vec3 acc = r_se * Vec3(0.0, 0.0, kGravity_m_s2);
      // Impacts: +15 g then -15 g in a random earth direction (a push and its stop), the first one
      // on the very first sample (the start-up must cope with it).
      if (i % 50 == 0) tap_enu = elbowcal::test::draw3(u, rng).normalized() * (15.0 * kGravity_m_s2);
      if (i % 50 == 0) acc += r_se * tap_enu;
      if (i % 50 == 1) acc -= r_se * tap_enu;
      // Clip like a +-16 g / +-2000 deg/s sensor.
      acc = acc.cwiseMax(-16.0 * kGravity_m_s2).cwiseMin(16.0 * kGravity_m_s2);
      const Vec3 mag = r_se * field;
      ref.update(rate, acc, mag);
      fixed.update(rate, acc, mag);
      const Quat a = ref.orientation(), b = fixed.orientation();
      worst = std::max(worst, 2.0 * std::acos(std::min(1.0, std::fabs(a.dot(b)))) * kDegPerRad);
    }
    EXPECT_LT(worst, 0.1) << "seed " << seed;
  }
}

}  // namespace
}  // namespace elbowcal
