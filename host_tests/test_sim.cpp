// Tests of the arm simulator (sim/): determinism, physics (gyro vs orientation, specific force, the
// 2-DoF constraint), truth conventions, noise statistics, magnetic disturbances, speed scaling.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <vector>

#include "elbowcal/sim/arm_simulator.hpp"
#include "test_sim_params.hpp"
#include "test_emulator.hpp"
#include "test_portable_inputs.hpp"

namespace {

using namespace elbowcal;
using namespace elbowcal::sim;

using test::noise_free;

bool same_bits(const Vec3& a, const Vec3& b) { return std::memcmp(a.data(), b.data(), sizeof(double) * 3) == 0; }

bool same_bits(const SimSample& a, const SimSample& b) {
  return std::memcmp(&a.imu.t_s, &b.imu.t_s, sizeof(double)) == 0 && same_bits(a.imu.upper.gyr_rad_s, b.imu.upper.gyr_rad_s) &&
         same_bits(a.imu.upper.acc_m_s2, b.imu.upper.acc_m_s2) && same_bits(a.imu.upper.mag, b.imu.upper.mag) &&
         same_bits(a.imu.fore.gyr_rad_s, b.imu.fore.gyr_rad_s) && same_bits(a.imu.fore.acc_m_s2, b.imu.fore.acc_m_s2) &&
         same_bits(a.imu.fore.mag, b.imu.fore.mag) &&
         std::memcmp(&a.truth.flexion_true_deg, &b.truth.flexion_true_deg, sizeof(double)) == 0 &&
         std::memcmp(&a.truth.pronation_true_deg, &b.truth.pronation_true_deg, sizeof(double)) == 0;
}

double angle_deg(const Quat& a, const Quat& b) { return a.angularDistance(b) * kDegPerRad; }

Quat integrate_rk4(const Quat& q, const Vec3& w0, const Vec3& w_mid, const Vec3& w1, double h) {
  // q' = 1/2 q (0, w) with w in the body frame.
  auto deriv = [](const Quat& qq, const Vec3& w) {
    const Quat dq = qq * Quat(0.0, w.x(), w.y(), w.z());
    return Eigen::Vector4d(0.5 * dq.w(), 0.5 * dq.x(), 0.5 * dq.y(), 0.5 * dq.z());
  };
  auto add = [](const Quat& qq, const Eigen::Vector4d& d, double s) {
    return Quat(qq.w() + s * d[0], qq.x() + s * d[1], qq.y() + s * d[2], qq.z() + s * d[3]);
  };
  const Eigen::Vector4d k1 = deriv(q, w0);
  const Eigen::Vector4d k2 = deriv(add(q, k1, 0.5 * h), w_mid);
  const Eigen::Vector4d k3 = deriv(add(q, k2, 0.5 * h), w_mid);
  const Eigen::Vector4d k4 = deriv(add(q, k3, h), w1);
  const Eigen::Vector4d sum = k1 + 2.0 * k2 + 2.0 * k3 + k4;
  return add(q, sum, h / 6.0).normalized();
}

TEST(Sim, SameSeedGivesIdenticalSamples) {
  for (uint64_t seed : {1ULL, 42ULL, 987654321ULL}) {
    SimParams p;
    p.seed = seed;
    p.duration_s = 8.0;
    ArmSimulator a(p);
    ArmSimulator b(p);
    SimSample sa, sb;
    std::size_t n = 0;
    while (a.next(sa)) {
      ASSERT_TRUE(b.next(sb));
      ASSERT_TRUE(same_bits(sa, sb)) << "seed " << seed << " sample " << n;
      ++n;
    }
    EXPECT_FALSE(b.next(sb));
    EXPECT_EQ(n, 800u);
  }
}

TEST(Sim, DifferentSeedsDiffer) {
  SimParams p;
  p.duration_s = 5.0;
  p.seed = 3;
  ArmSimulator a(p);
  p.seed = 4;
  ArmSimulator b(p);
  EXPECT_GT((a.flexion_axis_imu1() - b.flexion_axis_imu1()).norm(), 1e-3);
  EXPECT_GT((a.pronation_axis_imu2() - b.pronation_axis_imu2()).norm(), 1e-3);
  SimSample sa, sb;
  std::size_t differing = 0;
  while (a.next(sa) && b.next(sb)) {
    if (!same_bits(sa.imu.fore.gyr_rad_s, sb.imu.fore.gyr_rad_s)) ++differing;
  }
  EXPECT_EQ(differing, 500u);
}

TEST(Sim, SampleTimesAndCount) {
  SimParams p;
  p.duration_s = 2.5;
  p.rate_hz = 104.0;
  ArmSimulator sim(p);
  ASSERT_TRUE(sim.valid());
  SimSample s;
  std::size_t n = 0;
  double last = -1.0;
  while (sim.next(s)) {
    EXPECT_EQ(s.imu.t_s, static_cast<double>(n) / 104.0);
    EXPECT_GT(s.imu.t_s, last);
    EXPECT_TRUE(is_finite(s.imu.upper) && is_finite(s.imu.fore));
    EXPECT_TRUE(s.imu.upper.has_mag && s.imu.fore.has_mag);
    last = s.imu.t_s;
    ++n;
  }
  EXPECT_EQ(n, 260u);
  EXPECT_EQ(n, sim.sample_count());
}

// The gyro must be the derivative of the orientation: integrating the noise-free rate (RK4 at 500 Hz)
// reproduces the simulator's orientation over 60 s.
TEST(Sim, GyroIntegratesToOrientation) {
  // Under an emulator (cross builds) one seed per speed instead of three: the same 60 s, the same bound.
  const std::vector<uint64_t> seeds = test::under_emulator() ? std::vector<uint64_t>{11ULL}
                                                             : std::vector<uint64_t>{11ULL, 12ULL, 13ULL};
  for (double speed : {0.5, 1.0, 2.0}) {
    for (uint64_t seed : seeds) {
      SimParams p = noise_free(seed, 60.0);
      p.motion.speed = speed;
      const ArmSimulator sim(p);
      const double h = 2e-3;
      PhysicalState s0 = sim.physical_at(0.0);
      Quat q1 = s0.upper.orientation;
      Quat q2 = s0.fore.orientation;
      double worst = 0.0;
      double max_rate = 0.0;
      for (int k = 0; k < 30000; ++k) {
        const double t = k * h;
        const PhysicalState mid = sim.physical_at(t + 0.5 * h);
        const PhysicalState end = sim.physical_at(t + h);
        q1 = integrate_rk4(q1, s0.upper.gyr_rad_s, mid.upper.gyr_rad_s, end.upper.gyr_rad_s, h);
        q2 = integrate_rk4(q2, s0.fore.gyr_rad_s, mid.fore.gyr_rad_s, end.fore.gyr_rad_s, h);
        worst = std::max({worst, angle_deg(q1, end.upper.orientation), angle_deg(q2, end.fore.orientation)});
        max_rate = std::max(max_rate, end.fore.gyr_rad_s.norm());
        s0 = end;
      }
      EXPECT_LT(worst, 0.05) << "speed " << speed << " seed " << seed;
      std::printf("[ figure ] speed %.1f seed %llu: RK4 (500 Hz) integration of physical_at rates, 60 s: worst %.2e deg\n",
                  speed, static_cast<unsigned long long>(seed), worst);
      EXPECT_GT(max_rate, 2.0 * speed) << "the forearm should move near 1 Hz";
    }
  }
}

TEST(Sim, SpecificForceAtRestIsGravity) {
  for (uint64_t seed : {1ULL, 2ULL, 3ULL, 4ULL}) {
    const ArmSimulator sim(noise_free(seed));
    for (double t : {0.0, 0.5, 1.7, 2.99}) {
      const PhysicalState s = sim.physical_at(t);
      EXPECT_TRUE(s.resting);
      for (const SensorTruth* st : {&s.upper, &s.fore}) {
        const Vec3 expected = st->orientation.conjugate() * Vec3(0.0, 0.0, kGravity_m_s2);
        EXPECT_LT((st->acc_m_s2 - expected).norm(), 1e-9) << "seed " << seed << " t " << t;
        EXPECT_EQ(st->gyr_rad_s.norm(), 0.0);
      }
    }
  }
}

// The specific force during motion agrees with an independent differentiation of the positions.
TEST(Sim, SpecificForceMatchesPositions) {
  for (ArmSide side : {ArmSide::right, ArmSide::left}) {
    for (double speed : {1.0, 2.0}) {
      for (uint64_t seed : {5ULL, 6ULL}) {
        SimParams p = noise_free(seed);
        p.side = side;
        p.motion.speed = speed;
        const ArmSimulator sim(p);
        double max_lin_acc = 0.0;
        double worst = 0.0;
        const double d = 5e-3 / speed;
        const double ramp_end = p.rest_s + p.motion.ramp_s / speed;
        for (double t = 2.0; t < 19.0; t += 0.037) {
          // The start ramp is C2 only: its third derivative jumps at both ends, where a difference
          // quotient (not the analytic value) is off by O(d).
          if (std::abs(t - p.rest_s) < 2.5 * d || std::abs(t - ramp_end) < 2.5 * d) continue;
          const PhysicalState s = sim.physical_at(t);
          const PhysicalState m2 = sim.physical_at(t - 2 * d), m1 = sim.physical_at(t - d);
          const PhysicalState p1 = sim.physical_at(t + d), p2 = sim.physical_at(t + 2 * d);
          auto acc = [&](auto member) {
            return Vec3((-(p2.*member).position_m + 16.0 * (p1.*member).position_m - 30.0 * (s.*member).position_m +
                         16.0 * (m1.*member).position_m - (m2.*member).position_m) /
                        (12.0 * d * d));
          };
          const Vec3 a_upper = acc(&PhysicalState::upper);
          const Vec3 a_fore = acc(&PhysicalState::fore);
          const Vec3 g(0.0, 0.0, kGravity_m_s2);
          const double err_upper = (s.upper.acc_m_s2 - s.upper.orientation.conjugate() * (a_upper + g)).norm();
          const double err_fore = (s.fore.acc_m_s2 - s.fore.orientation.conjugate() * (a_fore + g)).norm();
          worst = std::max({worst, err_upper, err_fore});
          max_lin_acc = std::max(max_lin_acc, a_fore.norm());
        }
        // The 4th-order difference of the positions is itself good to ~1e-5 m/s^2 here.
        EXPECT_LT(worst, 1e-4) << "seed " << seed << " speed " << speed;
        std::printf("[ figure ] seed %llu speed %.0f: analytic specific force vs differentiated positions: worst "
                    "%.2e m/s^2\n", static_cast<unsigned long long>(seed), speed, worst);
        EXPECT_GT(max_lin_acc, 1.0) << "lever arms should give linear accelerations";
      }
    }
  }
}

TEST(Sim, TruthIsZeroDuringRestAndFlexionMostlyPositive) {
  for (uint64_t seed : {21ULL, 22ULL, 23ULL}) {
    SimParams p;
    p.seed = seed;
    p.duration_s = 30.0;
    ArmSimulator sim(p);
    SimSample s;
    std::size_t moving = 0, positive = 0;
    double max_flex = 0.0, max_pron = 0.0;
    while (sim.next(s)) {
      if (s.imu.t_s < p.rest_s) {
        ASSERT_EQ(s.truth.flexion_true_deg, 0.0);
        ASSERT_EQ(s.truth.pronation_true_deg, 0.0);
        ASSERT_TRUE(s.truth.resting);
      } else if (s.imu.t_s > p.rest_s + 2.0) {
        ++moving;
        if (s.truth.flexion_true_deg > 0.0) ++positive;
        max_flex = std::max(max_flex, s.truth.flexion_true_deg);
        max_pron = std::max(max_pron, std::abs(s.truth.pronation_true_deg));
        EXPECT_GE(s.truth.flexion_true_deg, 0.0);
        EXPECT_LE(s.truth.flexion_true_deg, p.motion.flexion_range_deg);
        EXPECT_LE(std::abs(s.truth.pronation_true_deg), p.motion.pronation_amplitude_deg);
      }
    }
    EXPECT_GT(static_cast<double>(positive), 0.95 * static_cast<double>(moving));
    EXPECT_GT(max_flex, 40.0);
    EXPECT_GT(max_pron, 20.0);
  }
}

// omega_r = -w1 + R(1<-2) w2 = thetaf' a + thetap' R(1<-2) b exactly, with the truth's signs.
TEST(Sim, TwoDofConstraintHoldsExactly) {
  for (ArmSide side : {ArmSide::right, ArmSide::left}) {
    for (uint64_t seed : {31ULL, 32ULL, 33ULL, 34ULL}) {
      SimParams p = noise_free(seed);
      p.side = side;
      const ArmSimulator sim(p);
      const Vec3 a = sim.flexion_axis_imu1();
      const Vec3 b = sim.pronation_axis_imu2();
      for (double t = 3.3; t < 20.0; t += 0.173) {
        const PhysicalState s = sim.physical_at(t);
        const Mat3 r12 = (s.upper.orientation.conjugate() * s.fore.orientation).toRotationMatrix();
        const Vec3 w_rel = -s.upper.gyr_rad_s + r12 * s.fore.gyr_rad_s;
        const Vec3 rb = r12 * b;
        const Vec3 n = a.cross(rb).normalized();
        EXPECT_LT(std::abs(w_rel.dot(n)), 1e-9) << "seed " << seed << " t " << t;
        // Coefficients against the truth's time derivatives.
        Eigen::Matrix<double, 3, 2> basis;
        basis << a, rb;
        const Eigen::Vector2d coef = basis.colPivHouseholderQr().solve(w_rel);
        const double d = 1e-5;
        const PhysicalState sp = sim.physical_at(t + d), sm = sim.physical_at(t - d);
        const double flex_rate = (sp.flexion_true_deg - sm.flexion_true_deg) / (2 * d) * kRadPerDeg;
        const double pron_rate = (sp.pronation_true_deg - sm.pronation_true_deg) / (2 * d) * kRadPerDeg;
        const double side_sign = side == ArmSide::right ? 1.0 : -1.0;
        EXPECT_NEAR(coef[0], flex_rate, 1e-5);
        EXPECT_NEAR(coef[1], side_sign * pron_rate, 1e-5);
      }
    }
  }
}

// The truth angles decompose the relative orientation change from the zero pose: flexion about a (in
// IMU1), then pronation about the zero pose's pronation axis.
TEST(Sim, TruthAnglesDecomposeRelativeOrientation) {
  for (ArmSide side : {ArmSide::right, ArmSide::left}) {
    for (uint64_t seed : {41ULL, 42ULL, 43ULL}) {
      SimParams p = noise_free(seed);
      p.side = side;
      const ArmSimulator sim(p);
      const PhysicalState zero = sim.physical_at(1.0);
      const Quat r12_zero = zero.upper.orientation.conjugate() * zero.fore.orientation;
      const Vec3 a = sim.flexion_axis_imu1();
      const Vec3 b_zero = r12_zero * sim.pronation_axis_imu2();
      const double side_sign = side == ArmSide::right ? 1.0 : -1.0;
      for (double t = 2.0; t < 20.0; t += 0.29) {
        const PhysicalState s = sim.physical_at(t);
        const Quat rel = (s.upper.orientation.conjugate() * s.fore.orientation) * r12_zero.conjugate();
        const Quat expected = Quat(test::angle_axis(s.flexion_true_deg * kRadPerDeg, a)) *
                              Quat(test::angle_axis(side_sign * s.pronation_true_deg * kRadPerDeg, b_zero));
        EXPECT_LT(angle_deg(rel, expected), 1e-9) << "seed " << seed << " t " << t;
      }
    }
  }
}

TEST(Sim, AnatomicalGeometryAcrossSeeds) {
  Vec3 mean_axis = Vec3::Zero();
  const int seeds = 300;
  for (int seed = 0; seed < seeds; ++seed) {
    const ArmSimulator sim(noise_free(static_cast<uint64_t>(seed)));
    const ArmModel& m = sim.model();
    EXPECT_NEAR(m.flexion_axis_segment.norm(), 1.0, 1e-12);
    EXPECT_LE(std::acos(std::min(1.0, m.flexion_axis_segment.z())) * kDegPerRad, 5.0 + 1e-9);
    EXPECT_LE(std::acos(std::min(1.0, m.pronation_axis_segment.y())) * kDegPerRad, 10.0 + 1e-9);
    EXPECT_GE(m.flexion_zero_rad * kDegPerRad, 5.0);
    EXPECT_LE(m.flexion_zero_rad * kDegPerRad, 30.0);
    EXPECT_LE(std::abs(m.pronation_zero_rad * kDegPerRad), 30.0);
    // Zero pose: the forearm's distal direction (-b) points below the horizontal, the upper arm's
    // distal direction (-y of U) within 15 deg of straight down.
    const PhysicalState s = sim.physical_at(0.0);
    const Quat upper_arm = s.upper.orientation * m.mounting_upper.conjugate();
    const Quat forearm = s.fore.orientation * m.mounting_fore.conjugate();
    EXPECT_LT((forearm * Vec3(0.0, -1.0, 0.0)).z(), -0.3);
    EXPECT_LT((upper_arm * Vec3(0.0, -1.0, 0.0)).z(), -test::portable_cos(15.0 * kRadPerDeg) + 1e-9);
    // Positive flexion moves the forearm anteriorly (+x of U).
    const Vec3 flexed = test::angle_axis(0.3, m.flexion_axis_segment) * Vec3(0.0, -1.0, 0.0);
    EXPECT_GT(flexed.x(), 0.2);
    mean_axis += sim.flexion_axis_imu1();
  }
  mean_axis /= seeds;
  EXPECT_LT(mean_axis.norm(), 0.15) << "mounting should be uniformly random";
}

TEST(Sim, NoiseAndBiasStatistics) {
  for (uint64_t seed : {51ULL, 52ULL, 53ULL}) {
    SimParams p;
    p.seed = seed;
    p.duration_s = 60.0;
    p.rest_s = 60.0;  // all rest: the samples are bias + noise on constant truth
    ArmSimulator sim(p);
    const int n = 6000;
    Vec3 sum = Vec3::Zero(), sum2 = Vec3::Zero(), acc_sum2 = Vec3::Zero();
    SimSample s;
    while (sim.next(s)) {
      const Vec3 g = s.imu.fore.gyr_rad_s;
      sum += g;
      sum2 += g.cwiseProduct(g);
      const Vec3 da = s.imu.upper.acc_m_s2 - s.truth.upper.acc_m_s2;
      acc_sum2 += da.cwiseProduct(da);
    }
    const Vec3 mean = sum / n;
    const Vec3 bias = sim.noise_fore().gyro_bias_rad_s();
    for (int i = 0; i < 3; ++i) {
      const double sd = std::sqrt(sum2[i] / n - mean[i] * mean[i]);
      EXPECT_NEAR(sd, p.noise.gyro_noise_rad_s, 0.05 * p.noise.gyro_noise_rad_s);
      EXPECT_NEAR(mean[i], bias[i], 4.0 * p.noise.gyro_noise_rad_s / std::sqrt(n));
      EXPECT_LE(std::abs(bias[i]), p.noise.gyro_bias_max_rad_s);
      EXPECT_NEAR(std::sqrt(acc_sum2[i] / n), p.noise.acc_noise_m_s2, 0.05 * p.noise.acc_noise_m_s2);
    }
    EXPECT_GT(bias.norm(), 0.0);
  }
}

TEST(Sim, MagnetometerSwitchDoesNotChangeOtherData) {
  SimParams p;
  p.seed = 61;
  p.duration_s = 6.0;
  ArmSimulator with_mag(p);
  p.mag_enabled = false;
  ArmSimulator without(p);
  SimSample a, b;
  while (with_mag.next(a)) {
    ASSERT_TRUE(without.next(b));
    EXPECT_FALSE(b.imu.upper.has_mag || b.imu.fore.has_mag);
    EXPECT_TRUE(same_bits(a.imu.upper.gyr_rad_s, b.imu.upper.gyr_rad_s));
    EXPECT_TRUE(same_bits(a.imu.fore.acc_m_s2, b.imu.fore.acc_m_s2));
  }
}

TEST(Sim, MagDisturbanceRotatesFieldOnlyInItsWindow) {
  for (Sensor sensor : {Sensor::fore, Sensor::upper}) {
    for (uint64_t seed : {71ULL, 72ULL}) {
      SimParams p = noise_free(seed, 30.0);
      const ArmSimulator clean(p);
      MagDisturbance d;
      d.sensor = sensor;
      d.start_s = 10.0;
      d.duration_s = 8.0;
      d.angle_deg = 40.0;
      p.mag_disturbances[0] = d;
      p.mag_disturbance_count = 1;
      const ArmSimulator disturbed(p);
      for (double t = 0.0; t < 30.0; t += 0.05) {
        const PhysicalState c = clean.physical_at(t);
        const PhysicalState x = disturbed.physical_at(t);
        const SensorTruth& cs = sensor == Sensor::fore ? c.fore : c.upper;
        const SensorTruth& xs = sensor == Sensor::fore ? x.fore : x.upper;
        const SensorTruth& other_c = sensor == Sensor::fore ? c.upper : c.fore;
        const SensorTruth& other_x = sensor == Sensor::fore ? x.upper : x.fore;
        EXPECT_TRUE(same_bits(other_c.mag_uT, other_x.mag_uT));
        EXPECT_TRUE(same_bits(cs.gyr_rad_s, xs.gyr_rad_s));
        const bool inside = t > d.start_s && t < d.start_s + d.duration_s;
        if (!inside) {
          EXPECT_TRUE(same_bits(cs.mag_uT, xs.mag_uT)) << "t " << t;
          continue;
        }
        EXPECT_NEAR(xs.mag_uT.norm(), cs.mag_uT.norm(), 1e-9);
        // In earth coordinates the disturbance is a rotation about the vertical: the heading of the
        // horizontal field changes by the window's current angle, the vertical component not at all.
        const Vec3 fc = cs.orientation * cs.mag_uT;
        const Vec3 fx = xs.orientation * xs.mag_uT;
        EXPECT_NEAR(fc.z(), fx.z(), 1e-9);
        const double heading_change =
            std::atan2(fc.x() * fx.y() - fc.y() * fx.x(), fc.x() * fx.x() + fc.y() * fx.y()) * kDegPerRad;
        EXPECT_NEAR(heading_change, xs.mag_disturbance_deg, 1e-7);
        if (t > d.start_s + d.edge_s && t < d.start_s + d.duration_s - d.edge_s) {
          EXPECT_NEAR(heading_change, 40.0, 1e-7) << "t " << t;
        } else {
          EXPECT_LE(std::abs(heading_change), 40.0 + 1e-9);
        }
      }
    }
  }
}

TEST(Sim, SpeedScalesTime) {
  for (double speed : {0.5, 2.0}) {
    SimParams p = noise_free(81, 40.0);
    const ArmSimulator base(p);
    p.motion.speed = speed;
    const ArmSimulator scaled(p);
    for (double tau = 0.0; tau < 15.0; tau += 0.21) {
      const PhysicalState s = scaled.physical_at(p.rest_s + tau);
      const PhysicalState b = base.physical_at(p.rest_s + speed * tau);
      EXPECT_NEAR(s.flexion_true_deg, b.flexion_true_deg, 1e-9);
      EXPECT_NEAR(s.pronation_true_deg, b.pronation_true_deg, 1e-9);
      EXPECT_LT((s.fore.gyr_rad_s - speed * b.fore.gyr_rad_s).norm(), 1e-9);
      EXPECT_LT(angle_deg(s.fore.orientation, b.fore.orientation), 1e-9);
    }
  }
}

// Motion starts without a jump: rates and specific forces change by small steps across the onset.
TEST(Sim, MotionStartsSmoothly) {
  for (uint64_t seed : {91ULL, 92ULL}) {
    const ArmSimulator sim(noise_free(seed));
    PhysicalState prev = sim.physical_at(2.5);
    for (double t = 2.501; t < 5.0; t += 1e-3) {
      const PhysicalState s = sim.physical_at(t);
      EXPECT_LT((s.fore.gyr_rad_s - prev.fore.gyr_rad_s).norm(), 0.05);
      EXPECT_LT((s.fore.acc_m_s2 - prev.fore.acc_m_s2).norm(), 0.2);
      prev = s;
    }
    EXPECT_LT(sim.physical_at(3.0 + 1e-3).fore.gyr_rad_s.norm(), 1e-3);
  }
}

SimParams with_phase(uint64_t seed, PhaseKind kind, double start_s, double duration_s) {
  SimParams p = noise_free(seed, 30.0);
  p.motion.phases[0].kind = kind;
  p.motion.phases[0].start_s = start_s;
  p.motion.phases[0].duration_s = duration_s;
  p.motion.phases[0].edge_s = 1.0;
  p.motion.phase_count = 1;
  return p;
}

TEST(Sim, StillPhaseHoldsEverythingStillThenResumes) {
  for (uint64_t seed : {101ULL, 102ULL, 103ULL}) {
    const SimParams p = with_phase(seed, PhaseKind::still, 10.0, 6.0);
    ASSERT_TRUE(validate(p).empty()) << validate(p);
    const ArmSimulator sim(p);
    const ArmSimulator base(noise_free(seed, 30.0));
    const PhysicalState held = sim.physical_at(11.0);
    for (double t = 0.0; t < 30.0; t += 0.05) {
      const PhysicalState s = sim.physical_at(t);
      if (t > 11.0 && t < 15.0) {
        EXPECT_TRUE(s.still) << t;
        for (const SensorTruth* st : {&s.upper, &s.fore}) {
          EXPECT_EQ(st->gyr_rad_s.norm(), 0.0) << t;
          const Vec3 gravity = st->orientation.conjugate() * Vec3(0.0, 0.0, kGravity_m_s2);
          EXPECT_LT((st->acc_m_s2 - gravity).norm(), 1e-12) << t;
        }
        EXPECT_EQ(s.flexion_true_deg, held.flexion_true_deg);
        EXPECT_EQ(s.pronation_true_deg, held.pronation_true_deg);
      } else if (t > 3.0 && (t < 10.0 || t > 16.0)) {
        EXPECT_FALSE(s.still) << t;
      }
      // Before: the undisturbed motion; after: the same motion, 5 s (duration - edge) later.
      const double base_t = t < 10.0 ? t : t > 16.0 ? t - 5.0 : -1.0;
      if (base_t >= 0.0) {
        const PhysicalState b = base.physical_at(base_t);
        EXPECT_NEAR(s.flexion_true_deg, b.flexion_true_deg, 1e-9) << t;
        EXPECT_NEAR(s.pronation_true_deg, b.pronation_true_deg, 1e-9) << t;
        EXPECT_LT(angle_deg(s.fore.orientation, b.fore.orientation), 1e-9) << t;
        EXPECT_LT((s.fore.gyr_rad_s - b.fore.gyr_rad_s).norm(), 1e-9) << t;
        EXPECT_LT((s.upper.acc_m_s2 - b.upper.acc_m_s2).norm(), 1e-9) << t;
      }
    }
  }
}

TEST(Sim, SingleAxisPhasesMoveAboutOneAxisOnly) {
  for (PhaseKind kind : {PhaseKind::flexion_only, PhaseKind::pronation_only}) {
    for (uint64_t seed : {111ULL, 112ULL, 113ULL}) {
      const SimParams p = with_phase(seed, kind, 8.0, 8.0);
      ASSERT_TRUE(validate(p).empty()) << validate(p);
      const ArmSimulator sim(p);
      const Vec3 a = sim.flexion_axis_imu1();
      const Vec3 b = sim.pronation_axis_imu2();
      const PhysicalState held = sim.physical_at(9.0);
      double max_rel_rate = 0.0;
      double max_arm_rate = 0.0;
      for (double t = 9.0; t < 15.0; t += 0.03) {
        const PhysicalState s = sim.physical_at(t);
        const Mat3 r12 = (s.upper.orientation.conjugate() * s.fore.orientation).toRotationMatrix();
        const Vec3 w_rel = -s.upper.gyr_rad_s + r12 * s.fore.gyr_rad_s;
        const Vec3 axis = kind == PhaseKind::flexion_only ? a : Vec3(r12 * b);
        EXPECT_LT(w_rel.cross(axis).norm(), 1e-9) << "t " << t;
        max_rel_rate = std::max(max_rel_rate, w_rel.norm());
        max_arm_rate = std::max(max_arm_rate, s.upper.gyr_rad_s.norm());
        if (kind == PhaseKind::flexion_only) {
          EXPECT_EQ(s.pronation_true_deg, held.pronation_true_deg);
        } else {
          EXPECT_EQ(s.flexion_true_deg, held.flexion_true_deg);
        }
        EXPECT_FALSE(s.still);
      }
      EXPECT_GT(max_rel_rate, 1.0) << "the free axis keeps moving near 1 Hz";
      EXPECT_GT(max_arm_rate, 0.05) << "the upper arm keeps moving";
    }
  }
}

TEST(Sim, PhasesKeepMotionSmoothAndTwoDof) {
  for (PhaseKind kind : {PhaseKind::still, PhaseKind::flexion_only, PhaseKind::pronation_only}) {
    const SimParams p = with_phase(121, kind, 8.0, 6.0);
    const ArmSimulator sim(p);
    const Vec3 a = sim.flexion_axis_imu1();
    const Vec3 b = sim.pronation_axis_imu2();
    PhysicalState prev = sim.physical_at(7.0);
    for (double t = 7.001; t < 16.0; t += 1e-3) {
      const PhysicalState s = sim.physical_at(t);
      // Per 1 ms step: below 120 rad/s^2 and 500 m/s^3; a stop without the smooth edge would jump by
      // several rad/s.
      EXPECT_LT((s.fore.gyr_rad_s - prev.fore.gyr_rad_s).norm(), 0.12) << to_string(kind) << " t " << t;
      EXPECT_LT((s.fore.acc_m_s2 - prev.fore.acc_m_s2).norm(), 0.5) << to_string(kind) << " t " << t;
      const Mat3 r12 = (s.upper.orientation.conjugate() * s.fore.orientation).toRotationMatrix();
      const Vec3 w_rel = -s.upper.gyr_rad_s + r12 * s.fore.gyr_rad_s;
      EXPECT_LT(std::abs(w_rel.dot(a.cross(r12 * b).normalized())), 1e-9);
      prev = s;
    }
  }
}

TEST(Sim, ValidateRejectsBadParameters) {
  auto rejected = [](auto edit) {
    SimParams p;
    edit(p);
    ArmSimulator sim(p);
    SimSample s;
    return !validate(p).empty() && !sim.valid() && !sim.next(s);
  };
  EXPECT_TRUE(rejected([](SimParams& p) { p.duration_s = 0.0; }));
  EXPECT_TRUE(rejected([](SimParams& p) { p.duration_s = std::nan(""); }));
  EXPECT_TRUE(rejected([](SimParams& p) { p.rate_hz = 0.5; }));
  EXPECT_TRUE(rejected([](SimParams& p) { p.rest_s = -1.0; }));
  EXPECT_TRUE(rejected([](SimParams& p) { p.noise.gyro_noise_rad_s = -0.1; }));
  EXPECT_TRUE(rejected([](SimParams& p) { p.motion.speed = 0.0; }));
  EXPECT_TRUE(rejected([](SimParams& p) { p.mag_disturbance_count = kMaxMagDisturbances + 1; }));
  EXPECT_TRUE(rejected([](SimParams& p) {
    p.mag_disturbance_count = 1;
    p.mag_disturbances[0].duration_s = 0.0;
  }));
  EXPECT_TRUE(rejected([](SimParams& p) {
    p.mag_disturbance_count = 1;
    p.mag_disturbances[0].duration_s = 5.0;
    p.mag_disturbances[0].angle_deg = 400.0;
  }));
  EXPECT_TRUE(rejected([](SimParams& p) {  // during the start ramp
    p.motion.phase_count = 1;
    p.motion.phases[0].start_s = 3.5;
    p.motion.phases[0].duration_s = 2.0;
  }));
  EXPECT_TRUE(rejected([](SimParams& p) {  // overlapping
    p.motion.phase_count = 2;
    p.motion.phases[0].start_s = 10.0;
    p.motion.phases[0].duration_s = 5.0;
    p.motion.phases[1].start_s = 14.0;
    p.motion.phases[1].duration_s = 5.0;
  }));
  EXPECT_TRUE(rejected([](SimParams& p) { p.motion.phase_count = kMaxMotionPhases + 1; }));
  EXPECT_NE(validate([] { SimParams p; p.rate_hz = 0.5; return p; }()).find("rate_hz"), std::string::npos);
  EXPECT_TRUE(validate(SimParams{}).empty());
}

}  // namespace

namespace {

// Figure for docs/simulator.md (printed, loosely bounded): how far a plain integration of the 100 Hz
// noise-free samples drifts from the true orientation, i.e. the discretisation error any orientation
// filter inherits from sampling near-1 Hz elbow motion at 100 Hz.
TEST(Sim, SampledGyroDiscretisationFigure) {
  for (double speed : {0.5, 1.0, 2.0}) {
    double worst_all = 0.0;
    double worst_rect = 0.0;
    for (uint64_t seed : {11ULL, 12ULL, 13ULL}) {
      SimParams p = noise_free(seed, 60.0);
      p.motion.speed = speed;
      ArmSimulator sim(p);
      SimSample prev, cur;
      ASSERT_TRUE(sim.next(prev));
      Quat q = prev.truth.fore.orientation;
      Quat q_rect = q;
      double worst = 0.0;
      auto step = [](const Quat& qq, const Vec3& rotvec) {
        const double angle = rotvec.norm();
        return angle > 0.0 ? Quat(qq * Quat(test::angle_axis(angle, rotvec / angle))).normalized() : qq;
      };
      while (sim.next(cur)) {
        const double dt = cur.imu.t_s - prev.imu.t_s;
        // Trapezoidal: the mean of both samples' rates; rectangular: the new sample's rate (what most
        // filters do).
        q = step(q, 0.5 * (prev.imu.fore.gyr_rad_s + cur.imu.fore.gyr_rad_s) * dt);
        q_rect = step(q_rect, cur.imu.fore.gyr_rad_s * dt);
        worst = std::max(worst, angle_deg(q, cur.truth.fore.orientation));
        worst_rect = std::max(worst_rect, angle_deg(q_rect, cur.truth.fore.orientation));
        prev = cur;
      }
      worst_all = std::max(worst_all, worst);
    }
    std::printf("[ figure ] speed %.1f: 100 Hz gyro integration, forearm, 60 s, 3 seeds: worst %.3f deg trapezoidal, "
                "%.3f deg rectangular\n", speed, worst_all, worst_rect);
    EXPECT_LT(worst_all, 90.0);
  }
}

}  // namespace
