// Tests of the simulator's soft-tissue option (SoftTissueParams, docs/simulator.md): off is bit-identical
// to the rigid simulator, the wobble has the requested RMS and band, the gyro is the orientation's
// derivative, the accelerometer and magnetometer are rotated by the wobble, the truth excludes it, and
// bad parameters are rejected.
#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <vector>

#include "elbowcal/sim/arm_simulator.hpp"
#include "test_sim_params.hpp"
#include "test_emulator.hpp"

namespace {

using namespace elbowcal;
using namespace elbowcal::sim;

using test::noise_free;

SimParams with_wobble(SimParams p, double amplitude_deg, double centre_hz = 10.0) {
  p.soft_tissue.amplitude_deg = amplitude_deg;
  p.soft_tissue.centre_hz = centre_hz;
  return p;
}

// FNV-1a over the IEEE bit patterns of every recorded value.
struct Fnv {
  uint64_t h = 0xcbf29ce484222325ULL;
  void add(double v) {
    const uint64_t bits = std::bit_cast<uint64_t>(v);
    for (int i = 0; i < 8; ++i) {
      h ^= (bits >> (8 * i)) & 0xffu;
      h *= 0x100000001b3ULL;
    }
  }
  void add(const Vec3& v) {
    for (int i = 0; i < 3; ++i) add(v[i]);
  }
};

uint64_t sample_hash(const SimParams& p) {
  ArmSimulator sim(p);
  SimSample s;
  Fnv f;
  while (sim.next(s)) {
    f.add(s.imu.t_s);
    for (const ImuSample* imu : {&s.imu.upper, &s.imu.fore}) {
      f.add(imu->gyr_rad_s);
      f.add(imu->acc_m_s2);
      f.add(imu->mag);
    }
    f.add(s.truth.flexion_true_deg);
    f.add(s.truth.pronation_true_deg);
  }
  return f.h;
}

// Rotation vector of the unit quaternion q (angle in [0, pi]).
Vec3 rotation_vector(Quat q) {
  if (q.w() < 0.0) q.coeffs() = -q.coeffs();
  const Vec3 v = q.vec();
  const double s = v.norm();
  if (s < 1e-300) return Vec3::Zero();
  return v * (2.0 * std::atan2(s, q.w()) / s);
}

// Wobble W of one sensor: R(E<-S) = R(E<-S)_rigid W, so W = rigid^-1 wobbly.
Vec3 wobble_from_orientations(const SensorTruth& rigid, const SensorTruth& wobbly) {
  return rotation_vector(rigid.orientation.conjugate() * wobbly.orientation);
}

// Power of x at the DFT bins k / T (Goertzel), one-sided, normalised so that the sum over all bins
// 0 .. N/2 equals the mean square of x (Parseval).
std::vector<double> power_spectrum(const std::vector<double>& x) {
  const std::size_t n = x.size();
  std::vector<double> power(n / 2 + 1, 0.0);
  for (std::size_t k = 0; k <= n / 2; ++k) {
    const double w = 2.0 * M_PI * static_cast<double>(k) / static_cast<double>(n);
    const double coeff = 2.0 * std::cos(w);
    double s1 = 0.0;
    double s2 = 0.0;
    for (double v : x) {
      const double s0 = v + coeff * s1 - s2;
      s2 = s1;
      s1 = s0;
    }
    const double re = s1 - s2 * std::cos(w);
    const double im = s2 * std::sin(w);
    const double both_halves = (k == 0 || 2 * k == n) ? 1.0 : 2.0;
    power[k] = both_halves * (re * re + im * im) / (static_cast<double>(n) * static_cast<double>(n));
  }
  return power;
}

// Off (amplitude 0) is the rigid simulator bit for bit, whatever the other soft-tissue fields. The
// hash pins the rigid samples: main's sim/ sources before the option existed gave the same value.
TEST(SimSoftTissue, OffGivesExactlyTheRigidSamples) {
  SimParams p;
  p.seed = 3;
  p.duration_s = 6.0;
  const uint64_t rigid = sample_hash(p);
  EXPECT_EQ(rigid, 0x214b2db6a3806b16ULL) << std::hex << rigid;
  SimParams off = p;
  off.soft_tissue.centre_hz = 37.0;
  off.soft_tissue.relative_bandwidth = 0.8;
  EXPECT_EQ(sample_hash(off), rigid);
  // And on, the samples do change (so the hash sees the option).
  EXPECT_NE(sample_hash(with_wobble(p, 0.5)), rigid);
  ArmSimulator sim(off);
  for (double t : {0.0, 2.0, 5.0, 12.3}) {
    const PhysicalState st = sim.physical_at(t);
    EXPECT_EQ(st.upper.wobble_rad, Vec3::Zero());
    EXPECT_EQ(st.fore.wobble_rad, Vec3::Zero());
  }
}

// A = 2 deg, F = 10 Hz: each rotation-vector component of the sensor-to-segment wobble (recovered
// from the orientations alone) has RMS ~2 deg while the arm moves, and >= 90 % of its power lies in
// [0.6 F, 1.4 F]. The two IMUs wobble independently.
TEST(SimSoftTissue, WobbleHasTheRequestedRmsAndBand) {
  const double amplitude_deg = 2.0;
  const double centre_hz = 10.0;
  const double rate_hz = 200.0;
  const double start_s = 5.0;  // after the rest (3 s) and the start ramp (1.5 s)
  const std::size_t n = 8000;  // 40 s at 200 Hz: 0.025 Hz bins
  for (uint64_t seed : {1ULL, 7ULL, 2024ULL}) {
    const SimParams rigid_params = noise_free(seed, 60.0);
    ArmSimulator rigid(rigid_params);
    ArmSimulator wobbly(with_wobble(rigid_params, amplitude_deg, centre_hz));
    std::vector<double> axis[2][3];
    double cross_sum = 0.0;
    for (std::size_t i = 0; i < n; ++i) {
      const double t = start_s + static_cast<double>(i) / rate_hz;
      const PhysicalState a = rigid.physical_at(t);
      const PhysicalState b = wobbly.physical_at(t);
      const Vec3 w1 = wobble_from_orientations(a.upper, b.upper);
      const Vec3 w2 = wobble_from_orientations(a.fore, b.fore);
      ASSERT_LT((w1 - b.upper.wobble_rad).norm(), 1e-9) << "reported theta = orientation's, t " << t;
      ASSERT_LT((w2 - b.fore.wobble_rad).norm(), 1e-9) << "reported theta = orientation's, t " << t;
      for (int k = 0; k < 3; ++k) {
        axis[0][k].push_back(w1[k] * kDegPerRad);
        axis[1][k].push_back(w2[k] * kDegPerRad);
      }
      cross_sum += w1[0] * w2[0] * kDegPerRad * kDegPerRad;
    }
    for (int s = 0; s < 2; ++s) {
      for (int k = 0; k < 3; ++k) {
        const std::vector<double>& x = axis[s][k];
        double sum_sq = 0.0;
        for (double v : x) sum_sq += v * v;
        const double rms_deg = std::sqrt(sum_sq / static_cast<double>(n));
        EXPECT_NEAR(rms_deg, amplitude_deg, 0.1 * amplitude_deg) << "seed " << seed << " imu " << s + 1
                                                                   << " axis " << k;
        const std::vector<double> power = power_spectrum(x);
        double total = 0.0;
        double in_band = 0.0;
        for (std::size_t b = 0; b < power.size(); ++b) {
          const double f_hz = static_cast<double>(b) * rate_hz / static_cast<double>(n);
          total += power[b];
          if (f_hz >= 0.6 * centre_hz && f_hz <= 1.4 * centre_hz) in_band += power[b];
        }
        EXPECT_NEAR(total, sum_sq / static_cast<double>(n), 1e-9 * total);  // Parseval: the DFT is whole
        EXPECT_GT(in_band / total, 0.9) << "seed " << seed << " imu " << s + 1 << " axis " << k;
      }
    }
    // Independent IMUs: the correlation of their x components is small.
    const double corr = cross_sum / static_cast<double>(n) / (amplitude_deg * amplitude_deg);
    EXPECT_LT(std::abs(corr), 0.3) << "seed " << seed;
  }
}

// The gyro is the body rate of the orientation: a central difference of the orientations (h = 10 us)
// matches it within the difference's own error (~h^2/6 * the wobble's jerk, about 1e-6 rad/s), over
// motion, the start ramp and a still phase's edges; and the wobble's own rate is large (so a gyro
// without it, or without the rotation into the sensor frame, would fail by far).
TEST(SimSoftTissue, GyroIsTheDerivativeOfTheOrientation) {
  const double h = 1e-5;
  for (uint64_t seed : {1ULL, 5ULL}) {
    SimParams p = with_wobble(noise_free(seed, 30.0), 2.0, 10.0);
    p.motion.phase_count = 1;
    p.motion.phases[0] = MotionPhase{PhaseKind::still, 12.0, 4.0, 1.0};
    ArmSimulator sim(p);
    ArmSimulator rigid(noise_free(seed, 30.0));
    double worst = 0.0;
    double largest_wobble_rate = 0.0;
    for (double t = 3.0; t < 20.0; t += 0.0123) {
      const PhysicalState before = sim.physical_at(t - h);
      const PhysicalState now = sim.physical_at(t);
      const PhysicalState after = sim.physical_at(t + h);
      const PhysicalState rigid_now = rigid.physical_at(t);
      for (int s = 0; s < 2; ++s) {
        const SensorTruth& b = s == 0 ? before.upper : before.fore;
        const SensorTruth& a = s == 0 ? after.upper : after.fore;
        const SensorTruth& c = s == 0 ? now.upper : now.fore;
        const SensorTruth& r = s == 0 ? rigid_now.upper : rigid_now.fore;
        const Vec3 numeric = rotation_vector(b.orientation.conjugate() * a.orientation) / (2.0 * h);
        worst = std::max(worst, (numeric - c.gyr_rad_s).norm());
        // What the rigid gyro, rotated into the wobbling frame, misses: the wobble's own rate.
        const Mat3 w = (r.orientation.conjugate() * c.orientation).toRotationMatrix();
        largest_wobble_rate = std::max(largest_wobble_rate, (c.gyr_rad_s - w.transpose() * r.gyr_rad_s).norm());
      }
    }
    EXPECT_LT(worst, 1e-5) << "seed " << seed;
    EXPECT_GT(largest_wobble_rate, 1.0) << "seed " << seed;  // 2 deg at 7..13 Hz: peaks near 12 rad/s
  }
}

// Accelerometer and magnetometer: the rigid sensor's specific force and field rotated by the wobble,
// f = W^T f_rigid (the wobble's own translation is not modelled); truth angles, positions and truth
// axes are the joint's, bit-identical to the rigid run.
TEST(SimSoftTissue, AccAndMagRotateWithTheWobbleTruthIsTheJoints) {
  for (uint64_t seed : {2ULL, 9ULL}) {
    const SimParams rigid_params = noise_free(seed, 20.0);
    ArmSimulator rigid(rigid_params);
    ArmSimulator wobbly(with_wobble(rigid_params, 3.0, 8.0));
    EXPECT_EQ(rigid.flexion_axis_imu1(), wobbly.flexion_axis_imu1());
    EXPECT_EQ(rigid.pronation_axis_imu2(), wobbly.pronation_axis_imu2());
    double largest_acc_change = 0.0;
    for (double t = 0.0; t < 20.0; t += 0.037) {
      const PhysicalState a = rigid.physical_at(t);
      const PhysicalState b = wobbly.physical_at(t);
      EXPECT_EQ(a.flexion_true_deg, b.flexion_true_deg);
      EXPECT_EQ(a.pronation_true_deg, b.pronation_true_deg);
      EXPECT_EQ(a.flexion_joint_deg, b.flexion_joint_deg);
      EXPECT_EQ(a.pronation_joint_deg, b.pronation_joint_deg);
      EXPECT_EQ(a.upper.position_m, b.upper.position_m);
      EXPECT_EQ(a.fore.position_m, b.fore.position_m);
      for (int s = 0; s < 2; ++s) {
        const SensorTruth& r = s == 0 ? a.upper : a.fore;
        const SensorTruth& w = s == 0 ? b.upper : b.fore;
        const Mat3 wobble = (r.orientation.conjugate() * w.orientation).toRotationMatrix();
        EXPECT_LT((w.acc_m_s2 - wobble.transpose() * r.acc_m_s2).norm(), 1e-9) << "t " << t;
        EXPECT_LT((w.mag_uT - wobble.transpose() * r.mag_uT).norm(), 1e-9) << "t " << t;
        largest_acc_change = std::max(largest_acc_change, (w.acc_m_s2 - r.acc_m_s2).norm());
      }
    }
    EXPECT_GT(largest_acc_change, 0.3);  // 3 deg of tilt moves 9.81 m/s^2 by ~0.5 m/s^2 and more
  }
}

// The wobble is excited by motion: none during the rest or in the middle of a still phase (gyro
// exactly 0 there, as when rigid), and it resumes after.
TEST(SimSoftTissue, NoWobbleAtRestOrInStillPhases) {
  SimParams p = with_wobble(noise_free(4, 30.0), 2.0);
  p.motion.phase_count = 1;
  p.motion.phases[0] = MotionPhase{PhaseKind::still, 12.0, 4.0, 1.0};
  ArmSimulator sim(p);
  for (double t : {0.0, 1.0, 2.99, 13.2, 14.0, 14.8}) {
    const PhysicalState st = sim.physical_at(t);
    EXPECT_TRUE(st.still) << t;
    EXPECT_EQ(st.upper.wobble_rad, Vec3::Zero()) << t;
    EXPECT_EQ(st.fore.wobble_rad, Vec3::Zero()) << t;
    EXPECT_EQ(st.upper.gyr_rad_s, Vec3::Zero()) << t;
    EXPECT_EQ(st.fore.gyr_rad_s, Vec3::Zero()) << t;
  }
  double largest = 0.0;
  for (double t = 17.0; t < 20.0; t += 0.01) largest = std::max(largest, sim.physical_at(t).fore.wobble_rad.norm());
  EXPECT_GT(largest * kDegPerRad, 2.0);
}

TEST(SimSoftTissue, ValidateRejectsBadParameters) {
  auto reason = [](double amplitude_deg, double centre_hz, double bandwidth, double rate_hz) {
    SimParams p;
    p.soft_tissue.amplitude_deg = amplitude_deg;
    p.soft_tissue.centre_hz = centre_hz;
    p.soft_tissue.relative_bandwidth = bandwidth;
    p.rate_hz = rate_hz;
    ArmSimulator sim(p);
    EXPECT_EQ(sim.valid(), validate(p).empty());
    return validate(p);
  };
  EXPECT_NE(reason(-1.0, 10.0, 0.3, 100.0).find("soft_tissue.amplitude_deg"), std::string::npos);
  EXPECT_NE(reason(10.5, 10.0, 0.3, 100.0).find("soft_tissue.amplitude_deg"), std::string::npos);
  EXPECT_NE(reason(std::nan(""), 10.0, 0.3, 100.0).find("soft_tissue.amplitude_deg"), std::string::npos);
  EXPECT_NE(reason(2.0, 0.0, 0.3, 100.0).find("soft_tissue.centre_hz"), std::string::npos);
  EXPECT_NE(reason(2.0, 150.0, 0.3, 100.0).find("soft_tissue.centre_hz"), std::string::npos);
  EXPECT_NE(reason(2.0, 10.0, 0.95, 100.0).find("soft_tissue.relative_bandwidth"), std::string::npos);
  EXPECT_NE(reason(2.0, 10.0, -0.1, 100.0).find("soft_tissue.relative_bandwidth"), std::string::npos);
  EXPECT_NE(reason(2.0, 40.0, 0.3, 100.0).find("half of rate_hz"), std::string::npos);  // 52 Hz >= 50 Hz
  EXPECT_EQ(reason(2.0, 38.0, 0.3, 100.0), "");  // 49.4 Hz < 50 Hz
  EXPECT_EQ(reason(0.0, 40.0, 0.3, 20.0), "");   // off: the band is not checked against the rate
  EXPECT_EQ(reason(10.0, 100.0, 0.9, 1000.0), "");
}

}  // namespace
