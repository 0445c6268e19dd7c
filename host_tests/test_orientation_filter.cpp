// OrientationFilter<T> on synthetic data with known truth: constant rotation + gravity + field + bias.
// The inputs and the error measures are portable (test_portable_inputs.hpp: no libm, no
// std::normal_distribution), so every test sees the same numbers on x86-64, aarch64 and armhf.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

#include "elbowcal/orientation_filter.hpp"
#include "test_portable_inputs.hpp"

namespace elbowcal {
namespace {

/// Synthetic IMU: the sensor turns at a constant body rate about a tilted axis, starting from a given
/// orientation; readings are noisy and the gyro carries a constant bias.
struct Synthetic {
  Quat q_true = Quat::Identity();
  Vec3 rate_rad_s = Vec3::Zero();
  Vec3 bias_rad_s = Vec3::Zero();
  Vec3 field_enu = Vec3(0.0, 20.0, -40.0);  // uT, north and down
  double ts = 0.01;
  double gyr_noise = 0.0;
  double acc_noise = 0.0;
  double mag_noise = 0.0;
  std::mt19937 rng{1};

  struct Sample {
    Vec3 gyr, acc, mag;
  };
  Sample next() {
    // Exact integration of a constant body rate.
    const double angle = rate_rad_s.norm() * ts;
    if (angle > 0.0) q_true = q_true * test::angle_axis(angle, rate_rad_s.normalized());
    q_true.normalize();
    test::Normal n(0.0, 1.0);
    auto noise = [&](double sigma) -> Vec3 { return elbowcal::test::draw3(n, rng) * sigma; };
    const Mat3 r_es = q_true.toRotationMatrix();
    Sample s;
    s.gyr = rate_rad_s + bias_rad_s + noise(gyr_noise);
    s.acc = r_es.transpose() * Vec3(0.0, 0.0, kGravity_m_s2) + noise(acc_noise);
    s.mag = r_es.transpose() * field_enu + noise(mag_noise);
    return s;
  }
};

double angle_deg(const Quat& a, const Quat& b) { return test::angle_between(a, b) * kDegPerRad; }

/// The tilt part of the error e = est truth^-1 = (heading about z) (tilt): 2 acos(sqrt(w^2 + z^2)).
double inclination_deg(const Quat& est, const Quat& truth) {
  const Quat e = est * truth.conjugate();
  const double c = std::min(1.0, std::sqrt(e.w() * e.w() + e.z() * e.z()));
  const double s = std::sqrt(e.x() * e.x() + e.y() * e.y());
  return 2.0 * portable_atan2(s, c) * kDegPerRad;
}

Quat random_orientation(std::mt19937& rng) {
  test::Normal n(0.0, 1.0);
  Quat q = elbowcal::test::draw_quat(n, rng);
  q.normalize();
  return q;
}

template <class T>
struct FilterRun {
  Synthetic sim;
  OrientationFilter<T> filter;
  explicit FilterRun(const Synthetic& s, const OrientationFilterParams& p = {}) : sim(s), filter(p, s.ts) {}
  void steps(int n, bool nine_d) {
    for (int i = 0; i < n; ++i) {
      const auto s = sim.next();
      if (nine_d) {
        filter.update(s.gyr, s.acc, s.mag);
      } else {
        filter.update(s.gyr, s.acc);
      }
    }
  }
};

Synthetic moving_sim(unsigned seed) {
  std::mt19937 rng(seed);
  Synthetic sim;
  sim.rng.seed(seed);
  sim.q_true = random_orientation(rng);
  test::Uniform u(-1.0, 1.0);
  // 30 deg/s about a random axis; bias up to 0.6 deg/s per axis (a MEMS gyro after turn-on).
  sim.rate_rad_s = elbowcal::test::draw3(u, rng).normalized() * (30.0 * kRadPerDeg);
  sim.bias_rad_s = elbowcal::test::draw3(u, rng) * (0.6 * kRadPerDeg);
  sim.gyr_noise = 0.003;
  sim.acc_noise = 0.05;
  sim.mag_noise = 0.3;
  return sim;
}

TEST(OrientationFilter, StartsAtIdentityWithZeroBias) {
  OrientationFilter<double> f({}, 0.01);
  EXPECT_TRUE(f.orientation().isApprox(Quat::Identity()));
  EXPECT_EQ(f.gyro_bias_rad_s(), Vec3::Zero());
  EXPECT_FALSE(f.is_resting());
  EXPECT_FALSE(f.mag_disturbed());
  EXPECT_TRUE(f.sample_period_valid());
}

TEST(OrientationFilter, InitialInclinationConvergesWithinOneSecond) {
  for (unsigned seed = 1; seed <= 5; ++seed) {
    Synthetic sim = moving_sim(seed);
    sim.rate_rad_s = Vec3::Zero();
    sim.bias_rad_s = Vec3::Zero();
    FilterRun<double> run(sim);
    run.steps(100, false);  // 1 s
    EXPECT_LT(inclination_deg(run.filter.orientation(), run.sim.q_true), 0.5) << "seed " << seed;
  }
}

TEST(OrientationFilter, EstimatesBiasDuringMotion6D) {
  for (unsigned seed = 1; seed <= 5; ++seed) {
    FilterRun<double> run(moving_sim(seed));
    run.steps(600 * 100, false);  // 600 s of rotation
    const Vec3 err = run.filter.gyro_bias_rad_s() - run.sim.bias_rad_s;
    EXPECT_LT(err.norm() * kDegPerRad, 0.05) << "seed " << seed << " bias " << run.filter.gyro_bias_rad_s().transpose()
                                             << " true " << run.sim.bias_rad_s.transpose();
    EXPECT_LT(inclination_deg(run.filter.orientation(), run.sim.q_true), 0.3) << "seed " << seed;
    EXPECT_FALSE(run.filter.is_resting());
  }
}

TEST(OrientationFilter, ConvergesIn9DWithBias) {
  OrientationFilterParams p;
  p.heading_bias_estimation = true;
  for (unsigned seed = 11; seed <= 15; ++seed) {
    FilterRun<double> run(moving_sim(seed), p);
    run.steps(600 * 100, true);
    EXPECT_LT(angle_deg(run.filter.orientation(), run.sim.q_true), 0.5) << "seed " << seed;
    EXPECT_LT((run.filter.gyro_bias_rad_s() - run.sim.bias_rad_s).norm() * kDegPerRad, 0.05) << "seed " << seed;
    EXPECT_FALSE(run.filter.mag_disturbed());
  }
}

TEST(OrientationFilter, HeadingBiasEstimationFindsTheVerticalBias) {
  // Turning about the vertical: the accelerometer cannot see the vertical bias, the magnetometer can.
  for (unsigned seed = 16; seed <= 18; ++seed) {
    Synthetic sim = moving_sim(seed);
    sim.q_true = Quat::Identity();
    sim.rate_rad_s = Vec3(0.0, 0.0, 30.0 * kRadPerDeg);
    sim.bias_rad_s = Vec3(0.0, 0.0, 0.4 * kRadPerDeg);
    OrientationFilterParams with;
    with.heading_bias_estimation = true;
    OrientationFilterParams without;
    without.heading_bias_estimation = false;
    FilterRun<double> a(sim, with), b(sim, without);
    a.steps(300 * 100, true);
    b.steps(300 * 100, true);
    EXPECT_LT(std::fabs(a.filter.gyro_bias_rad_s().z() - sim.bias_rad_s.z()) * kDegPerRad, 0.03) << "seed " << seed;
    EXPECT_GT(std::fabs(b.filter.gyro_bias_rad_s().z() - sim.bias_rad_s.z()) * kDegPerRad, 0.3) << "seed " << seed;
    EXPECT_LT(angle_deg(a.filter.orientation(), a.sim.q_true), 0.5 * angle_deg(b.filter.orientation(), b.sim.q_true));
  }
}

TEST(OrientationFilter, InitialHeadingConvergesFast) {
  for (unsigned seed = 21; seed <= 25; ++seed) {
    Synthetic sim = moving_sim(seed);
    sim.rate_rad_s = Vec3::Zero();
    sim.bias_rad_s = Vec3::Zero();
    FilterRun<double> run(sim);
    run.steps(300, true);  // 3 s
    EXPECT_LT(angle_deg(run.filter.orientation(), run.sim.q_true), 1.0) << "seed " << seed;
  }
}

TEST(OrientationFilter, WithoutBiasEstimationBiasIsNotLearned) {
  OrientationFilterParams p;
  p.motion_bias_estimation = false;
  p.rest_bias_estimation = false;
  FilterRun<double> run(moving_sim(3), p);
  run.steps(100 * 100, false);
  EXPECT_EQ(run.filter.gyro_bias_rad_s(), Vec3::Zero());
}

TEST(OrientationFilter, RestDetectionAndRestBias) {
  for (unsigned seed = 31; seed <= 35; ++seed) {
    Synthetic sim = moving_sim(seed);
    sim.rate_rad_s = Vec3::Zero();
    FilterRun<double> run(sim);
    run.steps(100, false);
    EXPECT_FALSE(run.filter.is_resting()) << "rest declared before rest_min_s";
    run.steps(2000, false);  // 20 s still
    EXPECT_TRUE(run.filter.is_resting());
    EXPECT_LT((run.filter.gyro_bias_rad_s() - run.sim.bias_rad_s).norm() * kDegPerRad, 0.05) << "seed " << seed;
    // Motion ends the rest state.
    run.sim.rate_rad_s = Vec3(0.0, 0.0, 30.0 * kRadPerDeg);
    run.steps(50, false);
    EXPECT_FALSE(run.filter.is_resting());
  }
}

// A 3 s still start with a biased gyro (the zero pose): until the first rest is declared (rest_min_s)
// the bias is unknown and the frame I drifts with it; the start-up mean of the accelerometer in I
// must not keep that drift as a tilt error when the motion starts.
TEST(OrientationFilter, StillStartWithBiasLeavesNoTilt) {
  double worst = 0.0;
  for (unsigned seed = 31; seed <= 35; ++seed) {
    Synthetic sim = moving_sim(seed);
    sim.rate_rad_s = Vec3::Zero();
    sim.bias_rad_s = sim.bias_rad_s.normalized() * (0.8 * kRadPerDeg);
    FilterRun<double> run(sim);
    run.steps(300, false);  // 3 s still
    ASSERT_TRUE(run.filter.is_resting());
    worst = std::max(worst, inclination_deg(run.filter.orientation(), run.sim.q_true));
  }
  EXPECT_LT(worst, 0.06) << "worst tilt " << worst << " deg";  // 0.28 deg before
}

// The end of a rest: the rest detector and the rest measurement share the low-passed gyro, which
// lags a smooth start of motion; the bias must leave the rest no worse than it was before the onset.
TEST(OrientationFilter, SmoothMotionOnsetDoesNotLeakIntoRestBias) {
  double worst_leak = 0.0;
  for (unsigned seed = 31; seed <= 35; ++seed) {
    Synthetic sim = moving_sim(seed);
    const Vec3 axis = sim.rate_rad_s.normalized();
    sim.rate_rad_s = Vec3::Zero();
    FilterRun<double> run(sim);
    run.steps(400, false);  // 5 s still; the bias error's worst over the last second of it
    double before = 0.0;
    for (int i = 0; i < 100; ++i) {
      run.steps(1, false);
      before = std::max(before, (run.filter.gyro_bias_rad_s() - run.sim.bias_rad_s).norm() * kDegPerRad);
    }
    ASSERT_TRUE(run.filter.is_resting());
    // Rate ramps up as the simulator's start of motion (smoothstep to 60 deg/s over 1.5 s).
    for (int i = 1; i <= 150 && run.filter.is_resting(); ++i) {
      const double x = i / 150.0;
      run.sim.rate_rad_s = axis * (60.0 * kRadPerDeg * x * x * (3.0 - 2.0 * x));
      run.steps(1, false);
    }
    ASSERT_FALSE(run.filter.is_resting());
    const double after = (run.filter.gyro_bias_rad_s() - run.sim.bias_rad_s).norm() * kDegPerRad;
    worst_leak = std::max(worst_leak, after - before);
  }
  EXPECT_LT(worst_leak, 0.002) << "bias error grew by " << worst_leak << " deg/s at the end of the rest";
}

TEST(OrientationFilter, ToleratesLinearAccelerationBursts) {
  // 16 g taps every second while rotating: +16 g then -16 g (10 ms each, a random earth-frame
  // direction), i.e. a velocity change and its reversal. The inclination must stay accurate.
  for (unsigned seed = 41; seed <= 43; ++seed) {
    FilterRun<double> run(moving_sim(seed));
    std::mt19937 rng(seed);
    test::Uniform u(-1.0, 1.0);
    double worst = 0.0;
    Vec3 tap_enu = Vec3::Zero();
    for (int i = 0; i < 60 * 100; ++i) {
      auto s = run.sim.next();
      if (i % 100 == 0) tap_enu = elbowcal::test::draw3(u, rng).normalized() * (16.0 * kGravity_m_s2);
      const Mat3 r_se = run.sim.q_true.toRotationMatrix().transpose();
      if (i % 100 == 0) s.acc += r_se * tap_enu;
      if (i % 100 == 1) s.acc -= r_se * tap_enu;
      run.filter.update(s.gyr, s.acc);
      if (i > 2000) worst = std::max(worst, inclination_deg(run.filter.orientation(), run.sim.q_true));
    }
    EXPECT_LT(worst, 2.0) << "seed " << seed;
  }
}

TEST(OrientationFilter, DetectsAndRejectsMagneticDisturbance) {
  Synthetic sim = moving_sim(51);
  FilterRun<double> run(sim);
  run.steps(60 * 100, true);
  ASSERT_FALSE(run.filter.mag_disturbed());
  ASSERT_LT(angle_deg(run.filter.orientation(), run.sim.q_true), 1.0);
  // A magnet near the sensor: +60 uT fixed in the sensor frame for 10 s.
  double worst = 0.0;
  bool detected = false;
  for (int i = 0; i < 10 * 100; ++i) {
    auto s = run.sim.next();
    s.mag += Vec3(60.0, 0.0, 0.0);
    run.filter.update(s.gyr, s.acc, s.mag);
    detected = detected || run.filter.mag_disturbed();
    worst = std::max(worst, angle_deg(run.filter.orientation(), run.sim.q_true));
  }
  EXPECT_TRUE(detected);
  EXPECT_LT(worst, 2.0);
  // Gone again: accepted again within a few seconds.
  run.steps(5 * 100, true);
  EXPECT_FALSE(run.filter.mag_disturbed());
}

TEST(OrientationFilter, IgnoresNonFiniteInputsAndNeverEmitsNaN) {
  OrientationFilter<double> f({}, 0.01);
  Synthetic sim = moving_sim(61);
  std::mt19937 rng(61);
  std::uniform_int_distribution<int> pick(0, 9);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  uint64_t bad = 0;
  for (int i = 0; i < 20000; ++i) {
    auto s = sim.next();
    switch (pick(rng)) {
      case 0: s.gyr.x() = nan; ++bad; break;
      case 1: s.acc.y() = inf; ++bad; break;
      case 2: s.mag.z() = nan; ++bad; break;
      case 3: s.acc = Vec3::Zero(); break;                    // free fall
      case 4: s.mag = Vec3::Zero(); break;                    // dead magnetometer
      case 5: s.gyr = Vec3(1e6, -1e6, 1e6); break;            // absurd rate
      case 6: s.acc = Vec3(1e9, 0.0, -1e9); break;            // absurd acceleration
      default: break;
    }
    f.update(s.gyr, s.acc, s.mag);
    const Quat q = f.orientation();
    ASSERT_TRUE(q.coeffs().allFinite()) << "sample " << i;
    ASSERT_NEAR(q.norm(), 1.0, 1e-9) << "sample " << i;
    ASSERT_TRUE(f.gyro_bias_rad_s().allFinite());
  }
  EXPECT_EQ(f.rejected_inputs(), bad);
}

TEST(OrientationFilter, ResetRestoresInitialState) {
  FilterRun<double> run(moving_sim(71));
  run.steps(3000, true);
  run.filter.reset();
  EXPECT_TRUE(run.filter.orientation().isApprox(Quat::Identity()));
  EXPECT_EQ(run.filter.gyro_bias_rad_s(), Vec3::Zero());
  EXPECT_FALSE(run.filter.is_resting());
}

TEST(OrientationFilter, InvalidSamplePeriodFallsBack) {
  OrientationFilter<double> f({}, -1.0);
  EXPECT_FALSE(f.sample_period_valid());
  f.update(Vec3(0.1, 0.0, 0.0), Vec3(0.0, 0.0, 9.81));
  EXPECT_TRUE(f.orientation().coeffs().allFinite());
}

template <class T>
void expect_agrees_with_double(double tol_deg) {
  for (unsigned seed = 81; seed <= 83; ++seed) {
    Synthetic sim = moving_sim(seed);
    FilterRun<double> ref(sim);
    FilterRun<T> other(sim);
    double worst = 0.0;
    for (int i = 0; i < 120 * 100; ++i) {
      const auto s = ref.sim.next();
      ref.filter.update(s.gyr, s.acc, s.mag);
      other.filter.update(s.gyr, s.acc, s.mag);
      worst = std::max(worst, angle_deg(ref.filter.orientation(), other.filter.orientation()));
    }
    EXPECT_LT(worst, tol_deg) << ScalarTraits<T>::name() << " seed " << seed;
    EXPECT_LT((ref.filter.gyro_bias_rad_s() - other.filter.gyro_bias_rad_s()).norm() * kDegPerRad, 0.01);
  }
}

TEST(OrientationFilter, FloatAgreesWithDouble) { expect_agrees_with_double<float>(0.05); }
TEST(OrientationFilter, FixedAgreesWithDouble) { expect_agrees_with_double<Q7_24>(0.05); }

}  // namespace
}  // namespace elbowcal
