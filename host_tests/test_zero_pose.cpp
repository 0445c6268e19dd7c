// Tests of the zero-pose detector (elbowcal/zero_pose.hpp) on synthetic two-IMU data with
// MTw-class noise: gyro 0.1 deg/s per sample, bias up to 0.5 deg/s per axis, accel 0.03 m/s^2.
#include "elbowcal/zero_pose.hpp"

#include "elbowcal/orientation_filter.hpp"
#include "test_portable_inputs.hpp"
#include "counting_operator_new.hpp"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>

#include <atomic>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>
#include <limits>
#include <memory>
#include <new>
#include <random>

namespace elbowcal {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// Angle between two rotations [rad].
double rotation_angle(const Quat& p, const Quat& q) {
  const Quat d = p.conjugate() * q;
  return 2.0 * std::atan2(d.vec().norm(), std::fabs(d.w()));
}
double vector_angle(const Vec3& u, const Vec3& v) { return std::atan2(u.cross(v).norm(), u.dot(v)); }

struct Pose {
  Mat3 r_upper_to_earth = Mat3::Identity();  // R1
  Mat3 r_fore_to_earth = Mat3::Identity();   // R2
  Quat q_upper_from_fore() const { return Quat(r_upper_to_earth.transpose() * r_fore_to_earth); }
  Vec3 up_upper() const { return r_upper_to_earth.transpose() * Vec3::UnitZ(); }
  Vec3 up_fore() const { return r_fore_to_earth.transpose() * Vec3::UnitZ(); }
};

// Feeds a detector with synthetic still or moving samples of an IMU pair.
class Feed {
 public:
  explicit Feed(uint64_t seed, double gyro_bias_rad_s = 0.5 * kRadPerDeg) : gen_(seed) {
    std::uniform_real_distribution<double> u(-gyro_bias_rad_s, gyro_bias_rad_s);
    bias_upper_ = elbowcal::test::draw3(u, gen_);
    bias_fore_ = elbowcal::test::draw3(u, gen_);
    pose = random_pose();
  }

  Pose random_pose() {
    Pose p;
    p.r_upper_to_earth = random_rotation();
    p.r_fore_to_earth = random_rotation();
    return p;
  }
  Mat3 random_rotation() {
    // Sequenced, the last component first (x86-64's argument order; test_portable_inputs.hpp).
    const double z = normal();
    const double y = normal();
    const double x = normal();
    const double w = normal();
    Quat q(w, x, y, z);
    q.normalize();
    return q.toRotationMatrix();
  }

  // One still sample of `pose`. rel_offset is added to R(1<-2) (e.g. a filter still settling).
  ZeroPoseStatus still(ZeroPoseDetector& det, const Quat& rel_offset = Quat::Identity()) {
    const Vec3 gyr1 = bias_upper_ + noise3(gyro_noise_rad_s);
    const Vec3 gyr2 = bias_fore_ + noise3(gyro_noise_rad_s);
    const Vec3 acc1 = pose.up_upper() * kGravity_m_s2 + noise3(acc_noise_m_s2);
    const Vec3 acc2 = pose.up_fore() * kGravity_m_s2 + noise3(acc_noise_m_s2);
    Quat q = pose.q_upper_from_fore() * rel_offset * small_rotation(rel_noise_rad);
    if (flip_signs && std::bernoulli_distribution(0.5)(gen_)) q.coeffs() = -q.coeffs();
    return det.update(gyr1, acc1, gyr2, acc2, q);
  }

  // n samples of both segments (or the forearm only) rotating at about rate_rad_s, moving the pose.
  ZeroPoseStatus move(ZeroPoseDetector& det, int n, double rate_rad_s = 40.0 * kRadPerDeg,
                      bool upper_moves = true) {
    const Vec3 axis1 = random_unit();
    const Vec3 axis2 = random_unit();
    ZeroPoseStatus s;
    for (int i = 0; i < n; ++i) {
      const double phase = 2.0 * kPi * static_cast<double>(i) / 100.0;
      const Vec3 w1 = upper_moves ? Vec3(axis1 * (rate_rad_s * (0.6 + 0.4 * test::portable_sin(phase))))
                                  : Vec3::Zero();
      const Vec3 w2 = axis2 * (rate_rad_s * (0.6 + 0.4 * test::portable_cos(phase)));
      pose.r_upper_to_earth = pose.r_upper_to_earth * rotation_vector(w1 * kDt);
      pose.r_fore_to_earth = pose.r_fore_to_earth * rotation_vector(w2 * kDt);
      const Vec3 lin1 = noise3(1.0);  // lever-arm accelerations
      const Vec3 lin2 = noise3(1.0);
      s = det.update(w1 + bias_upper_ + noise3(gyro_noise_rad_s),
                     pose.up_upper() * kGravity_m_s2 + lin1 + noise3(acc_noise_m_s2),
                     w2 + bias_fore_ + noise3(gyro_noise_rad_s),
                     pose.up_fore() * kGravity_m_s2 + lin2 + noise3(acc_noise_m_s2),
                     pose.q_upper_from_fore() * small_rotation(rel_noise_rad));
    }
    return s;
  }

  // n samples of the whole arm turning about the vertical at a varying rate around rate_rad_s, the
  // joint held (or flexing about the upper arm's x axis at joint_rate_rad_s), with accelerations.
  ZeroPoseStatus turn_together(ZeroPoseDetector& det, int n, double rate_rad_s, double joint_rate_rad_s = 0.0) {
    ZeroPoseStatus s;
    for (int i = 0; i < n; ++i) {
      const double phase = 2.0 * kPi * static_cast<double>(i) / 100.0;
      const Vec3 w_earth = Vec3::UnitZ() * (rate_rad_s * (0.7 + 0.3 * test::portable_sin(phase)));
      const Mat3 turn = rotation_vector(w_earth * kDt);
      const Vec3 w_joint_upper = Vec3::UnitX() * joint_rate_rad_s;  // forearm relative to upper arm
      pose.r_upper_to_earth = turn * pose.r_upper_to_earth;
      // R1' = T R1, R2' = R1' Rx R1^T R2 = R1' Rx R1'^T T R2 (R(1<-2) turned by Rx in IMU1).
      pose.r_fore_to_earth = pose.r_upper_to_earth * rotation_vector(w_joint_upper * kDt) *
                             pose.r_upper_to_earth.transpose() * turn * pose.r_fore_to_earth;
      const Vec3 w1 = pose.r_upper_to_earth.transpose() * w_earth;
      const Vec3 w2 = pose.r_fore_to_earth.transpose() * (w_earth + pose.r_upper_to_earth * w_joint_upper);
      s = det.update(w1 + bias_upper_ + noise3(gyro_noise_rad_s),
                     pose.up_upper() * kGravity_m_s2 + noise3(1.0) + noise3(acc_noise_m_s2),
                     w2 + bias_fore_ + noise3(gyro_noise_rad_s),
                     pose.up_fore() * kGravity_m_s2 + noise3(1.0) + noise3(acc_noise_m_s2),
                     pose.q_upper_from_fore() * small_rotation(rel_noise_rad));
    }
    return s;
  }

  // As turn_together, but R(1<-2) is what two orientation filters give that integrate the measured
  // (biased) gyros and nothing else: with the joint held it drifts at -b1 + R b2. Starts from the
  // true R(1<-2) on the first call.
  ZeroPoseStatus turn_together_drifting(ZeroPoseDetector& det, int n, double rate_rad_s,
                                        double joint_rate_rad_s = 0.0) {
    if (!drifting_started_) {
      q_drifting_ = pose.q_upper_from_fore();
      drifting_started_ = true;
    }
    ZeroPoseStatus s;
    for (int i = 0; i < n; ++i) {
      const double phase = 2.0 * kPi * static_cast<double>(i) / 100.0;
      const Vec3 w_earth = Vec3::UnitZ() * (rate_rad_s * (0.7 + 0.3 * test::portable_sin(phase)));
      const Mat3 turn = rotation_vector(w_earth * kDt);
      const Vec3 w_joint_upper = Vec3::UnitX() * joint_rate_rad_s;
      pose.r_upper_to_earth = turn * pose.r_upper_to_earth;
      pose.r_fore_to_earth = pose.r_upper_to_earth * rotation_vector(w_joint_upper * kDt) *
                             pose.r_upper_to_earth.transpose() * turn * pose.r_fore_to_earth;
      const Vec3 w1 = pose.r_upper_to_earth.transpose() * w_earth;
      const Vec3 w2 = pose.r_fore_to_earth.transpose() * (w_earth + pose.r_upper_to_earth * w_joint_upper);
      const Vec3 gyr1 = w1 + bias_upper_ + noise3(gyro_noise_rad_s);
      const Vec3 gyr2 = w2 + bias_fore_ + noise3(gyro_noise_rad_s);
      const Vec3 acc1 = pose.up_upper() * kGravity_m_s2 + noise3(1.0) + noise3(acc_noise_m_s2);
      const Vec3 acc2 = pose.up_fore() * kGravity_m_s2 + noise3(1.0) + noise3(acc_noise_m_s2);
      // Q_i <- Q_i exp(gyr_i dt), so R = Q1^T Q2 <- exp(-gyr1 dt) R exp(gyr2 dt).
      q_drifting_ = (Quat(rotation_vector(-gyr1 * kDt)) * q_drifting_ * Quat(rotation_vector(gyr2 * kDt))).normalized();
      s = det.update(gyr1, acc1, gyr2, acc2, q_drifting_ * small_rotation(rel_noise_rad));
    }
    return s;
  }

  // Sequenced, the last component first (x86-64's argument order; test_portable_inputs.hpp).
  Vec3 normal3() {
    const double z = normal();
    const double y = normal();
    const double x = normal();
    return Vec3(x, y, z);
  }
  Vec3 random_unit() { return normal3().normalized(); }
  Vec3 noise3(double sd) { return normal3() * sd; }
  Quat small_rotation(double sd_rad) { return Quat(rotation_vector(noise3(sd_rad))); }
  static Mat3 rotation_vector(const Vec3& v) {
    const double angle = v.norm();
    if (angle == 0.0) return Mat3::Identity();
    return test::angle_axis(angle, v / angle).toRotationMatrix();
  }

  void set_bias(const Vec3& upper_rad_s, const Vec3& fore_rad_s) {
    bias_upper_ = upper_rad_s;
    bias_fore_ = fore_rad_s;
  }
  const Vec3& bias_upper() const { return bias_upper_; }
  const Vec3& bias_fore() const { return bias_fore_; }

  static constexpr double kDt = 0.01;
  Pose pose;
  bool flip_signs = false;
  double gyro_noise_rad_s = 0.1 * kRadPerDeg;
  double acc_noise_m_s2 = 0.03;
  double rel_noise_rad = 0.1 * kRadPerDeg;  // orientation-filter jitter of R(1<-2), per axis

 private:
  double normal() { return test::Normal(0.0, 1.0)(gen_); }
  std::mt19937_64 gen_;
  Vec3 bias_upper_;
  Vec3 bias_fore_;
  Quat q_drifting_ = Quat::Identity();
  bool drifting_started_ = false;
};

// Tolerances: the zero's R(1<-2) error is ~0.1 deg / sqrt(100) per axis, the accel direction's
// ~0.03 / 9.81 / sqrt(100) rad per axis (0.018 deg); both bounds are > 5 sigma.
void expect_zero_matches(const ZeroPose& z, const Pose& pose, double tol_rad = 0.05 * kRadPerDeg,
                         double acc_tol_rad = 0.1 * kRadPerDeg) {
  EXPECT_LT(rotation_angle(z.q_upper_from_fore, pose.q_upper_from_fore()), tol_rad);
  EXPECT_LT((z.r_upper_from_fore - pose.q_upper_from_fore().toRotationMatrix()).cwiseAbs().maxCoeff(),
            2.0 * tol_rad);
  EXPECT_LT(vector_angle(z.acc_dir_upper, pose.up_upper()), acc_tol_rad);
  EXPECT_LT(vector_angle(z.acc_dir_fore, pose.up_fore()), acc_tol_rad);
  EXPECT_NEAR(z.acc_dir_upper.norm(), 1.0, 1e-12);
  EXPECT_NEAR(z.acc_dir_fore.norm(), 1.0, 1e-12);
  EXPECT_NEAR(z.acc_norm_upper_m_s2, kGravity_m_s2, 0.02);
  EXPECT_NEAR(z.acc_norm_fore_m_s2, kGravity_m_s2, 0.02);
  EXPECT_GE(z.q_upper_from_fore.w(), 0.0);
}

// The detector is big (its ring); keep it off the test's stack.
// Most tests below count samples against a 1 s hold at 100 Hz; the default 0.5 s hold has its own.
ZeroPoseParams one_second_hold() {
  ZeroPoseParams p;
  p.hold_time_s = 1.0;
  return p;
}

std::unique_ptr<ZeroPoseDetector> make_detector(const ZeroPoseParams& p = one_second_hold()) {
  return std::make_unique<ZeroPoseDetector>(p);
}

TEST(ZeroPose, CapturesAfterHoldTimeAndAveragesTheStillPose) {
  for (uint64_t seed = 1; seed <= 10; ++seed) {
    auto det = make_detector();
    ASSERT_EQ(det->coefficients().hold_samples, 100U);
    Feed feed(seed);
    for (int i = 0; i < 99; ++i) {
      const ZeroPoseStatus s = feed.still(*det);
      ASSERT_EQ(s.check, StillCheck::still) << "seed " << seed << " sample " << i;
      ASSERT_EQ(s.event, ZeroPoseEvent::none);
      ASSERT_FALSE(s.has_zero);
      ASSERT_EQ(s.window_samples, static_cast<uint32_t>(i + 1));
    }
    const ZeroPoseStatus s = feed.still(*det);
    EXPECT_EQ(s.event, ZeroPoseEvent::captured) << "seed " << seed;
    ASSERT_TRUE(det->has_zero());
    // The window less its newest 0.25 s (a motion's slow start must not reach the zero).
    EXPECT_EQ(det->zero_pose().samples, 75U);
    EXPECT_EQ(det->zero_pose().last_sample_index, 74U);
    expect_zero_matches(det->zero_pose(), feed.pose);
    // Jitter 0.1 deg per axis: RMS angle ~0.17 deg.
    EXPECT_GT(det->zero_pose().rotation_spread_rad, 0.1 * kRadPerDeg);
    EXPECT_LT(det->zero_pose().rotation_spread_rad, 0.3 * kRadPerDeg);
    // The still run goes on: the zero is refined over the latest window.
    for (int i = 0; i < 50; ++i) EXPECT_EQ(feed.still(*det).event, ZeroPoseEvent::refined);
    EXPECT_EQ(det->zero_pose().samples, 75U);
    EXPECT_EQ(det->zero_pose().last_sample_index, 124U);
    expect_zero_matches(det->zero_pose(), feed.pose);
  }
}

TEST(ZeroPose, MotionBeforeHoldTimeRestarts) {
  for (uint64_t seed = 11; seed <= 20; ++seed) {
    auto det = make_detector();
    Feed feed(seed);
    const Pose first = feed.pose;
    for (int i = 0; i < 80; ++i) ASSERT_EQ(feed.still(*det).event, ZeroPoseEvent::none);
    const ZeroPoseStatus moving = feed.move(*det, 50);
    EXPECT_TRUE(moving.check == StillCheck::upper_rotating || moving.check == StillCheck::fore_rotating);
    EXPECT_EQ(moving.window_samples, 0U);
    EXPECT_FALSE(det->has_zero());
    ASSERT_GT(rotation_angle(first.q_upper_from_fore(), feed.pose.q_upper_from_fore()), 5.0 * kRadPerDeg);
    // The gyro average still holds motion for up to gyro_average_samples after the motion ends.
    const int lag = static_cast<int>(det->coefficients().gyro_average_samples);
    int captured_at = -1;
    for (int i = 0; i < 200 && captured_at < 0; ++i) {
      if (feed.still(*det).event == ZeroPoseEvent::captured) captured_at = i;
    }
    EXPECT_GE(captured_at, 99) << "seed " << seed;
    EXPECT_LE(captured_at, 99 + lag) << "seed " << seed;
    ASSERT_TRUE(det->has_zero());
    // The newest averaged sample: 25 before the capture (the window's newest 0.25 s is left out).
    EXPECT_EQ(det->zero_pose().last_sample_index, static_cast<uint64_t>(80 + 50 + captured_at - lag));
    expect_zero_matches(det->zero_pose(), feed.pose);  // nothing of the first pose in it
  }
}

TEST(ZeroPose, NaNSampleIsSkippedAndNotCounted) {
  for (uint64_t seed = 21; seed <= 28; ++seed) {
    auto det = make_detector();
    Feed feed(seed);
    for (int i = 0; i < 40; ++i) feed.still(*det);
    // One bad sample, in a different input per seed.
    Vec3 g(0.0, 0.0, 0.0);
    Vec3 a = feed.pose.up_upper() * kGravity_m_s2;
    Vec3 a2 = feed.pose.up_fore() * kGravity_m_s2;
    Quat q = feed.pose.q_upper_from_fore();
    const int which = static_cast<int>(seed % 4);
    Vec3 g_bad = g;
    if (which == 0) g_bad.y() = kNaN;
    if (which == 1) a.x() = std::numeric_limits<double>::infinity();
    if (which == 2) a2.z() = kNaN;
    if (which == 3) q.w() = kNaN;
    const ZeroPoseStatus bad = det->update(which == 0 ? g_bad : g, a, g, a2, q);
    EXPECT_EQ(bad.check, StillCheck::bad_sample);
    EXPECT_EQ(bad.window_samples, 40U);  // not counted, run not restarted
    int captured_at = -1;
    for (int i = 0; i < 100 && captured_at < 0; ++i) {
      if (feed.still(*det).event == ZeroPoseEvent::captured) captured_at = i;
    }
    EXPECT_EQ(captured_at, 59) << "seed " << seed;  // 40 + 60 still samples, the NaN not among them
    ASSERT_TRUE(det->has_zero());
    EXPECT_EQ(det->zero_pose().last_sample_index, 75U);  // 100 less the window's newest 25
    EXPECT_EQ(det->zero_pose().samples, 75U);
    EXPECT_TRUE(det->zero_pose().r_upper_from_fore.allFinite());
    expect_zero_matches(det->zero_pose(), feed.pose);
  }
}

TEST(ZeroPose, LongNaNBurstRestartsTheRun) {
  for (uint64_t seed = 31; seed <= 35; ++seed) {
    for (uint32_t burst : {10U, 11U}) {
      auto det = make_detector();  // max_consecutive_bad_samples = 10
      Feed feed(seed);
      for (int i = 0; i < 40; ++i) feed.still(*det);
      ZeroPoseStatus s;
      for (uint32_t i = 0; i < burst; ++i) {
        s = det->update(Vec3::Constant(kNaN), Vec3::Constant(kNaN), Vec3::Zero(), Vec3::Zero(),
                        Quat::Identity());
        EXPECT_EQ(s.check, StillCheck::bad_sample);
      }
      EXPECT_EQ(s.window_samples, burst > 10U ? 0U : 40U);
      int captured_at = -1;
      for (int i = 0; i < 200 && captured_at < 0; ++i) {
        if (feed.still(*det).event == ZeroPoseEvent::captured) captured_at = i;
      }
      EXPECT_EQ(captured_at, burst > 10U ? 99 : 59) << "seed " << seed << " burst " << burst;
    }
  }
}

TEST(ZeroPose, RezeroRequestMakesTheNextStillPeriodTheZero) {
  for (uint64_t seed = 41; seed <= 48; ++seed) {
    auto det = make_detector();
    Feed feed(seed);
    for (int i = 0; i < 150; ++i) feed.still(*det);
    ASSERT_TRUE(det->has_zero());
    const Pose first = feed.pose;
    const Quat first_zero = det->zero_pose().q_upper_from_fore;
    feed.move(*det, 150, 40.0 * kRadPerDeg, /*upper_moves=*/false);  // changes R(1<-2) by ~35 deg
    ASSERT_GT(rotation_angle(first.q_upper_from_fore(), feed.pose.q_upper_from_fore()), 10.0 * kRadPerDeg);
    // Still again in a new pose: without a request the zero must not change.
    for (int i = 0; i < 300; ++i) {
      const ZeroPoseStatus s = feed.still(*det);
      ASSERT_EQ(s.event, ZeroPoseEvent::none);
      if (i >= static_cast<int>(det->coefficients().gyro_average_samples)) {
        ASSERT_EQ(s.check, StillCheck::still) << i;
      }
    }
    EXPECT_EQ(det->zero_pose().q_upper_from_fore.coeffs(), first_zero.coeffs());
    expect_zero_matches(det->zero_pose(), first);
    // A request while still: the hold restarts at the request.
    det->request_rezero();
    EXPECT_TRUE(det->rezero_pending());
    EXPECT_TRUE(det->has_zero());  // the old zero stays usable meanwhile
    int captured_at = -1;
    for (int i = 0; i < 150 && captured_at < 0; ++i) {
      const ZeroPoseStatus s = feed.still(*det);
      if (s.event == ZeroPoseEvent::captured) captured_at = i;
      if (captured_at < 0) {
        ASSERT_TRUE(s.rezero_pending);
        ASSERT_EQ(det->zero_pose().q_upper_from_fore.coeffs(), first_zero.coeffs());
      }
    }
    EXPECT_EQ(captured_at, 99) << "seed " << seed;
    EXPECT_FALSE(det->rezero_pending());
    expect_zero_matches(det->zero_pose(), feed.pose);
    EXPECT_GT(rotation_angle(det->zero_pose().q_upper_from_fore, first_zero), 5.0 * kRadPerDeg);
    // A request, then motion, then stillness: the still period after the motion is the zero.
    det->request_rezero();
    for (int i = 0; i < 30; ++i) feed.still(*det);
    feed.move(*det, 60);
    for (int i = 0; i < 130; ++i) feed.still(*det);
    EXPECT_FALSE(det->rezero_pending());
    expect_zero_matches(det->zero_pose(), feed.pose);
  }
}

TEST(ZeroPose, NoFalseRestartsUnderMtwNoiseWithMaximumBias) {
  for (uint64_t seed = 51; seed <= 60; ++seed) {
    auto det = make_detector();
    Feed feed(seed);
    // Worst case for the gyro check: 0.5 deg/s on every axis (0.87 deg/s norm), doubled noise.
    feed.gyro_noise_rad_s = 0.2 * kRadPerDeg;
    feed.acc_noise_m_s2 = 0.06;
    for (int i = 0; i < 6000; ++i) {  // 60 s
      const ZeroPoseStatus s = feed.still(*det);
      ASSERT_EQ(s.check, StillCheck::still) << "seed " << seed << " sample " << i;
      ASSERT_EQ(s.run_samples, static_cast<uint32_t>(i + 1));
    }
    expect_zero_matches(det->zero_pose(), feed.pose, 0.1 * kRadPerDeg, 0.2 * kRadPerDeg);
  }
}

TEST(ZeroPose, SlowMotionIsNotStill) {
  for (uint64_t seed = 61; seed <= 66; ++seed) {
    // A slow 4 deg/s rotation of one segment.
    auto det = make_detector();
    Feed feed(seed);
    const ZeroPoseStatus s = feed.move(*det, 1000, 4.0 * kRadPerDeg);
    EXPECT_FALSE(det->has_zero());
    EXPECT_NE(s.check, StillCheck::still);

    // Gyros still but the upper arm's accel steps by 1 m/s^2 every 0.5 s (a disturbance the
    // gyro does not see): every step restarts the run, nothing is captured.
    auto det2 = make_detector();
    Feed feed2(seed);
    int restarts = 0;
    for (int i = 0; i < 1000; ++i) {
      const Vec3 step = Vec3::UnitX() * (((i / 50) % 2 == 0) ? 0.0 : 1.0);
      const ZeroPoseStatus s2 = det2->update(
          Vec3::Zero(), feed2.pose.up_upper() * kGravity_m_s2 + step + feed2.noise3(0.03),
          Vec3::Zero(), feed2.pose.up_fore() * kGravity_m_s2 + feed2.noise3(0.03),
          feed2.pose.q_upper_from_fore());
      if (s2.check == StillCheck::upper_acc_changing) ++restarts;
      ASSERT_NE(s2.event, ZeroPoseEvent::captured) << i;
    }
    EXPECT_EQ(restarts, 19);

    // Gyros and accels still but R(1<-2) drifting at 5 deg/s (a filter not converged yet).
    auto det3 = make_detector();
    Feed feed3(seed);
    const Vec3 drift_axis = feed3.random_unit();
    int rotation_restarts = 0;
    for (int i = 0; i < 1000; ++i) {
      const Quat drift(test::angle_axis(5.0 * kRadPerDeg * 0.01 * i, drift_axis));
      const ZeroPoseStatus s3 = feed3.still(*det3, drift);
      if (s3.check == StillCheck::relative_rotation_changing) ++rotation_restarts;
      ASSERT_NE(s3.event, ZeroPoseEvent::captured) << i;
    }
    EXPECT_GT(rotation_restarts, 10);
    EXPECT_FALSE(det3->has_zero());

    // A shock: the forearm's accel norm far from g.
    auto det4 = make_detector();
    const ZeroPoseStatus s4 = det4->update(Vec3::Zero(), Vec3(0, 0, 9.81), Vec3::Zero(),
                                           Vec3(0, 0, 13.0), Quat::Identity());
    EXPECT_EQ(s4.check, StillCheck::fore_acc_norm);
  }
}

// A standing wearer's upper arm: gyro oscillating by +-6 deg/s at 5 Hz around zero (tremor, as on
// the shared real recording) is still; the same tremor around a 4 deg/s drift is not (the 0.25 s
// mean leaks up to ~1.1 deg/s of a 5 Hz tremor); one 25 deg/s sample ends the run.
TEST(ZeroPose, TremorIsStillButDriftAndSpikesAreNot) {
  for (uint64_t seed = 141; seed <= 146; ++seed) {
    Feed feed(seed);
    const Vec3 tremor_axis = feed.random_unit();
    auto tremor = [&](int i) {
      return tremor_axis * (6.0 * kRadPerDeg * test::portable_sin(2.0 * kPi * 5.0 * 0.01 * i + 0.3));
    };
    auto feed_one = [&](ZeroPoseDetector& det, int i, const Vec3& extra_upper) {
      return det.update(tremor(i) + extra_upper + feed.noise3(0.1 * kRadPerDeg),
                        feed.pose.up_upper() * kGravity_m_s2 + feed.noise3(0.03),
                        feed.noise3(0.1 * kRadPerDeg),
                        feed.pose.up_fore() * kGravity_m_s2 + feed.noise3(0.03),
                        feed.pose.q_upper_from_fore() * feed.small_rotation(0.1 * kRadPerDeg));
    };
    auto det = make_detector();
    int captured_at = -1;
    for (int i = 0; i < 200 && captured_at < 0; ++i) {
      if (feed_one(*det, i, Vec3::Zero()).event == ZeroPoseEvent::captured) captured_at = i;
    }
    // Until the gyro average has filled, a partial average of the tremor may exceed the threshold.
    const int lag = static_cast<int>(det->coefficients().gyro_average_samples);
    EXPECT_GE(captured_at, 99) << "seed " << seed;
    EXPECT_LE(captured_at, 99 + lag) << "seed " << seed;
    expect_zero_matches(det->zero_pose(), feed.pose);

    // A steady rate beyond the bias allowance (15 deg/s: at least 8.7 deg/s on one axis) is motion.
    auto drifting = make_detector();
    const Vec3 drift = feed.random_unit() * (15.0 * kRadPerDeg);
    for (int i = 0; i < 300; ++i) {
      const ZeroPoseStatus s = feed_one(*drifting, i, drift);
      if (i >= lag) {
        ASSERT_EQ(s.check, StillCheck::upper_rotating) << i;
      }
      ASSERT_NE(s.event, ZeroPoseEvent::captured);
    }
    EXPECT_FALSE(drifting->has_zero());

    auto spiky = make_detector();
    for (int i = 0; i < 80; ++i) {
      const ZeroPoseStatus s = feed_one(*spiky, i, Vec3::Zero());
      if (i >= lag) {
        ASSERT_EQ(s.check, StillCheck::still) << i;
      }
    }
    ASSERT_GT(spiky->state().window_count, 40U);
    const ZeroPoseStatus spike = feed_one(*spiky, 80, feed.random_unit() * (25.0 * kRadPerDeg));
    EXPECT_EQ(spike.check, StillCheck::upper_rotating);
    EXPECT_EQ(spike.window_samples, 0U);
  }
}

TEST(ZeroPose, QuaternionSignFlipsDoNotCancelTheAverage) {
  for (uint64_t seed = 71; seed <= 80; ++seed) {
    auto det = make_detector();
    Feed feed(seed);
    feed.flip_signs = true;
    // Include a pose near 180 deg relative rotation (w ~ 0), where naive averaging also fails.
    if (seed % 2 == 0) {
      const Vec3 axis = feed.random_unit();
      feed.pose.r_fore_to_earth =
          feed.pose.r_upper_to_earth * test::angle_axis(kPi - 1e-3, axis).toRotationMatrix();
    }
    for (int i = 0; i < 100; ++i) feed.still(*det);
    ASSERT_TRUE(det->has_zero());
    expect_zero_matches(det->zero_pose(), feed.pose);
    EXPECT_LT(det->zero_pose().rotation_spread_rad, 0.3 * kRadPerDeg);
  }
}

// The sign-aligned normalised sum against Markley's average (eigenvector of sum q q^T with the
// largest eigenvalue), on skewed clusters as wide as the rotation check lets through.
TEST(ZeroPose, AverageAgreesWithMarkleyEigenvectorAverage) {
  for (uint64_t seed = 111; seed <= 120; ++seed) {
    auto det = make_detector();
    Feed feed(seed);
    feed.rel_noise_rad = 0.2 * kRadPerDeg;
    std::mt19937_64 gen(seed);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    const Vec3 skew_axis = feed.random_unit();
    Eigen::Matrix4d scatter = Eigen::Matrix4d::Zero();
    for (int i = 0; i < 100; ++i) {
      // One-sided offsets up to 0.8 deg about a fixed axis: a skewed distribution.
      const double x = u(gen);
      const double one_sided = 0.8 * kRadPerDeg * (x * x * x);
      const Quat offset(test::angle_axis(one_sided, skew_axis));
      const Quat q = feed.pose.q_upper_from_fore() * offset * feed.small_rotation(feed.rel_noise_rad);
      const Eigen::Vector4d v(q.w(), q.x(), q.y(), q.z());
      if (i < 75) scatter += v * v.transpose();  // the zero leaves out the newest 25 samples
      const ZeroPoseStatus s =
          det->update(Vec3::Zero(), feed.pose.up_upper() * kGravity_m_s2, Vec3::Zero(),
                      feed.pose.up_fore() * kGravity_m_s2, q);
      ASSERT_EQ(s.check, StillCheck::still) << i;
    }
    ASSERT_TRUE(det->has_zero());
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d> eig(scatter);
    const Eigen::Vector4d m = eig.eigenvectors().col(3);
    const Quat markley(m(0), m(1), m(2), m(3));
    EXPECT_LT(rotation_angle(det->zero_pose().q_upper_from_fore, markley), 1e-3 * kRadPerDeg)
        << "seed " << seed;
    EXPECT_GT(det->zero_pose().rotation_spread_rad, 0.3 * kRadPerDeg);
  }
}

TEST(ZeroPose, RefinementFollowsASettlingFilterUnlessDisabled) {
  for (uint64_t seed = 81; seed <= 86; ++seed) {
    for (bool refine : {true, false}) {
      ZeroPoseParams p = one_second_hold();
      p.refine_while_still = refine;
      auto det = make_detector(p);
      Feed feed(seed);
      // R(1<-2) starts 1.5 deg off and settles exponentially (tau 1 s), slow enough to be still.
      const Vec3 axis = feed.random_unit();
      Quat captured = Quat::Identity();
      for (int i = 0; i < 800; ++i) {
        const double off = 1.5 * kRadPerDeg * test::exp(-0.01 * i / 1.0);
        const ZeroPoseStatus s = feed.still(*det, Quat(test::angle_axis(off, axis)));
        ASSERT_EQ(s.check, StillCheck::still) << i;
        if (s.event == ZeroPoseEvent::captured) captured = det->zero_pose().q_upper_from_fore;
        ASSERT_EQ(s.event, i < 99 ? ZeroPoseEvent::none
                           : i == 99 ? ZeroPoseEvent::captured
                           : refine  ? ZeroPoseEvent::refined
                                     : ZeroPoseEvent::none);
      }
      const double capture_err = rotation_angle(captured, feed.pose.q_upper_from_fore());
      const double final_err =
          rotation_angle(det->zero_pose().q_upper_from_fore, feed.pose.q_upper_from_fore());
      EXPECT_GT(capture_err, 0.7 * kRadPerDeg);
      if (refine) {
        EXPECT_LT(final_err, 0.05 * kRadPerDeg);
      } else {
        EXPECT_EQ(final_err, capture_err);
      }
    }
  }
}

TEST(ZeroPose, MatrixInputAndPairedSampleOverloadsAgree) {
  for (uint64_t seed = 91; seed <= 94; ++seed) {
    auto det_q = make_detector();
    auto det_m = make_detector();
    auto det_p = make_detector();
    Feed feed(seed);
    const Quat q = feed.pose.q_upper_from_fore();
    PairedSample ps;
    ps.upper.acc_m_s2 = feed.pose.up_upper() * kGravity_m_s2;
    ps.fore.acc_m_s2 = feed.pose.up_fore() * kGravity_m_s2;
    for (int i = 0; i < 100; ++i) {
      det_q->update(ps.upper.gyr_rad_s, ps.upper.acc_m_s2, ps.fore.gyr_rad_s, ps.fore.acc_m_s2, q);
      det_m->update(ps.upper.gyr_rad_s, ps.upper.acc_m_s2, ps.fore.gyr_rad_s, ps.fore.acc_m_s2,
                    q.toRotationMatrix());
      det_p->update(ps, q);
    }
    ASSERT_TRUE(det_q->has_zero() && det_m->has_zero() && det_p->has_zero());
    EXPECT_LT(rotation_angle(det_q->zero_pose().q_upper_from_fore, q), 1e-12);
    EXPECT_LT(rotation_angle(det_m->zero_pose().q_upper_from_fore, q), 1e-12);
    EXPECT_EQ(det_p->zero_pose().q_upper_from_fore.coeffs(), det_q->zero_pose().q_upper_from_fore.coeffs());
    Mat3 bad = q.toRotationMatrix();
    bad(1, 2) = kNaN;
    EXPECT_EQ(det_m->update(Vec3::Zero(), ps.upper.acc_m_s2, Vec3::Zero(), ps.fore.acc_m_s2, bad).check,
              StillCheck::bad_sample);
    EXPECT_EQ(det_q->update(Vec3::Zero(), ps.upper.acc_m_s2, Vec3::Zero(), ps.fore.acc_m_s2,
                            Quat(0.0, 0.0, 0.0, 0.0)).check,
              StillCheck::bad_sample);
  }
}

TEST(ZeroPose, ParametersAreSanitised) {
  ZeroPoseParams p;
  p.hold_time_s = 100.0;
  EXPECT_EQ(ZeroPoseDetector(p).coefficients().hold_samples, kZeroPoseMaxHoldSamples);
  p.hold_time_s = 1e-6;
  EXPECT_EQ(ZeroPoseDetector(p).coefficients().hold_samples, 1U);
  p.hold_time_s = kNaN;
  p.sample_rate_hz = -5.0;
  p.gyro_still_threshold_rad_s = 0.0;
  p.acc_deviation_threshold_m_s2 = kNaN;
  auto det = make_detector(p);
  EXPECT_EQ(det->coefficients().hold_samples, 50U);  // the default 0.5 s at the default 100 Hz
  EXPECT_EQ(det->params().gyro_still_threshold_rad_s, ZeroPoseParams{}.gyro_still_threshold_rad_s);
  EXPECT_EQ(det->params().acc_deviation_threshold_m_s2, ZeroPoseParams{}.acc_deviation_threshold_m_s2);
  EXPECT_EQ(det->coefficients().gyro_average_samples, 25U);
  ZeroPoseParams fast;
  fast.sample_rate_hz = 400.0;
  fast.hold_time_s = 0.5;
  fast.gyro_average_time_s = 1.0;
  EXPECT_EQ(ZeroPoseDetector(fast).coefficients().hold_samples, 200U);
  EXPECT_EQ(ZeroPoseDetector(fast).coefficients().gyro_average_samples, kZeroPoseMaxGyroAverageSamples);
}

// Real data: ../shared/data/arm/qmt_right_arm.csv (6D, 100 Hz, t = 40..140 s). The wearer stands
// still until about 44.5 s, then moves. With R(1<-2) from the project's 6D orientation filters the
// detector must capture a zero in that first still phase, refine it while it lasts, and keep it fixed
// once the motion starts.
TEST(ZeroPose, RealRecordingStandingStillGivesAZero) {
  const std::string path = std::string(ELBOWCAL_SHARED_DATA_DIR) + "/arm/qmt_right_arm.csv";
  std::ifstream in(path);
  if (!in) GTEST_SKIP() << "shared recording not found: " << path;
  std::string line;
  ASSERT_TRUE(static_cast<bool>(std::getline(in, line)));
  std::vector<std::string> names;
  {
    std::stringstream ss(line);
    std::string name;
    while (std::getline(ss, name, ',')) names.push_back(name);
  }
  auto column = [&](const std::string& name) {
    for (size_t i = 0; i < names.size(); ++i) {
      if (names[i] == name) return static_cast<int>(i);
    }
    return -1;
  };
  const char* wanted[] = {"t",      "gyr1_x", "gyr1_y", "gyr1_z", "acc1_x", "acc1_y", "acc1_z",
                          "gyr2_x", "gyr2_y", "gyr2_z", "acc2_x", "acc2_y", "acc2_z"};
  int idx[13];
  for (int k = 0; k < 13; ++k) {
    idx[k] = column(wanted[k]);
    ASSERT_GE(idx[k], 0) << path << ": no column " << wanted[k];
  }

  OrientationFilter<double> filter_upper(OrientationFilterParams{}, 0.01);
  OrientationFilter<double> filter_fore(OrientationFilterParams{}, 0.01);
  auto det = make_detector();
  double first_capture_t = -1.0;
  double last_zero_update_t = -1.0;
  double first_motion_after_capture_t = -1.0;
  int rows = 0;
  Vec3 acc_fore_sum = Vec3::Zero();
  int acc_fore_n = 0;
  std::vector<double> v(names.size());
  while (std::getline(in, line)) {
    std::stringstream ss(line);
    std::string field;
    for (size_t i = 0; i < names.size(); ++i) {
      ASSERT_TRUE(static_cast<bool>(std::getline(ss, field, ','))) << path << ":" << rows + 2;
      v[i] = std::strtod(field.c_str(), nullptr);
    }
    ++rows;
    const double t = v[idx[0]];
    const Vec3 gyr1(v[idx[1]], v[idx[2]], v[idx[3]]);
    const Vec3 acc1(v[idx[4]], v[idx[5]], v[idx[6]]);
    const Vec3 gyr2(v[idx[7]], v[idx[8]], v[idx[9]]);
    const Vec3 acc2(v[idx[10]], v[idx[11]], v[idx[12]]);
    filter_upper.update(gyr1, acc1);
    filter_fore.update(gyr2, acc2);
    const Quat q_rel = (filter_upper.orientation().conjugate() * filter_fore.orientation()).normalized();
    const ZeroPoseStatus s = det->update(gyr1, acc1, gyr2, acc2, q_rel);
    if (s.event == ZeroPoseEvent::captured && first_capture_t < 0.0) first_capture_t = t;
    if (s.event != ZeroPoseEvent::none) last_zero_update_t = t;
    if (first_capture_t >= 0.0 && first_motion_after_capture_t < 0.0 &&
        (s.check == StillCheck::upper_rotating || s.check == StillCheck::fore_rotating)) {
      first_motion_after_capture_t = t;
    }
    if (t < 44.0) {
      acc_fore_sum += acc2;
      ++acc_fore_n;
    }
    ASSERT_TRUE(!det->has_zero() || det->zero_pose().r_upper_from_fore.allFinite());
  }
  std::printf("rows %d, first capture t=%.2f s, last zero update t=%.2f s, first motion t=%.2f s\n",
              rows, first_capture_t, last_zero_update_t, first_motion_after_capture_t);
  EXPECT_EQ(rows, 10000);
  ASSERT_TRUE(det->has_zero());
  EXPECT_GE(first_capture_t, 40.99);
  EXPECT_LT(first_capture_t, 43.0);
  // Refined while the wearer stays still, fixed from the motion on.
  EXPECT_GT(last_zero_update_t, 44.0);
  EXPECT_LT(last_zero_update_t, 45.0);
  EXPECT_GT(first_motion_after_capture_t, 44.0);
  EXPECT_LT(first_motion_after_capture_t, 45.0);
  EXPECT_LT(vector_angle(det->zero_pose().acc_dir_fore, acc_fore_sum / acc_fore_n), 1.0 * kRadPerDeg);
  EXPECT_LT(det->zero_pose().rotation_spread_rad, 0.5 * kRadPerDeg);
}

// Bit-identical zero poses on every platform (see the decomposition digest in test_elbow_angles):
// integer-only inputs (splitmix64, uniform noise), every output hashed.
uint64_t splitmix64(uint64_t& state) {
  uint64_t z = (state += 0x9E3779B97F4A7C15ULL);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}
double symmetric_unit(uint64_t& state) {  // exact: 53 random bits, in [-1, 1)
  return 2.0 * (static_cast<double>(splitmix64(state) >> 11) * (1.0 / 9007199254740992.0)) - 1.0;
}
void hash_double(uint64_t& h, double v) {
  uint64_t bits = 0;
  std::memcpy(&bits, &v, sizeof bits);
  for (int i = 0; i < 8; ++i) {
    h ^= (bits >> (8 * i)) & 0xFFU;
    h *= 0x100000001B3ULL;  // FNV-1a
  }
}

uint64_t zero_pose_digest(int& captures, int& refines) {
  captures = 0;
  refines = 0;
  uint64_t state = 42;
  uint64_t h = 0xCBF29CE484222325ULL;
  auto det = make_detector();
  auto noise = [&](double amplitude) {  // one draw per statement: argument order is unspecified
    Vec3 v;
    for (int k = 0; k < 3; ++k) v(k) = amplitude * symmetric_unit(state);
    return v;
  };
  auto unit_quat = [&] {
    double c[4];
    for (double& x : c) x = symmetric_unit(state);
    const double n = std::sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2] + c[3] * c[3]);
    return Quat(c[0] / n, c[1] / n, c[2] / n, c[3] / n);
  };
  for (int phase = 0; phase < 12; ++phase) {
    const Quat q_rel = unit_quat();
    const Vec3 up1 = noise(1.0);
    const Vec3 up2 = noise(1.0);
    const double n1 = std::sqrt(up1(0) * up1(0) + up1(1) * up1(1) + up1(2) * up1(2));
    const double n2 = std::sqrt(up2(0) * up2(0) + up2(1) * up2(1) + up2(2) * up2(2));
    const bool moving = phase % 3 == 2;
    if (phase == 7) det->request_rezero();
    for (int i = 0; i < 180; ++i) {
      const Vec3 g1 = noise(moving ? 1.0 : 0.01);
      const Vec3 g2 = noise(0.01);
      const Vec3 a1 = up1 * (kGravity_m_s2 / n1) + noise(0.05);
      const Vec3 a2 = up2 * (kGravity_m_s2 / n2) + noise(0.05);
      const Vec3 jitter = noise(0.001);
      Quat q(q_rel.w(), q_rel.x() + jitter(0), q_rel.y() + jitter(1), q_rel.z() + jitter(2));
      if (i % 7 == 3) q = Quat(-q.w(), -q.x(), -q.y(), -q.z());
      const ZeroPoseStatus s = det->update(g1, a1, g2, a2, q);
      h ^= static_cast<uint64_t>(s.check) | (static_cast<uint64_t>(s.event) << 8);
      h *= 0x100000001B3ULL;
      if (s.event == ZeroPoseEvent::captured) ++captures;
      if (s.event == ZeroPoseEvent::refined) ++refines;
      if (s.event != ZeroPoseEvent::none) {
        const ZeroPose& z = det->zero_pose();
        for (int k = 0; k < 4; ++k) hash_double(h, z.q_upper_from_fore.coeffs()(k));
        for (int k = 0; k < 9; ++k) hash_double(h, z.r_upper_from_fore(k / 3, k % 3));
        for (int k = 0; k < 3; ++k) hash_double(h, z.acc_dir_upper(k));
        for (int k = 0; k < 3; ++k) hash_double(h, z.acc_dir_fore(k));
        hash_double(h, z.acc_norm_upper_m_s2);
        hash_double(h, z.acc_norm_fore_m_s2);
        hash_double(h, z.rotation_spread_rad);
      }
    }
  }
  return h;
}

TEST(ZeroPose, ZeroPoseIsBitIdenticalAcrossPlatforms) {
  int captures = 0;
  int refines = 0;
  const uint64_t digest = zero_pose_digest(captures, refines);
  EXPECT_EQ(captures, 2);  // the first still phase, and the first one after the re-zero
  EXPECT_GT(refines, 100);
  int c2 = 0;
  int r2 = 0;
  EXPECT_EQ(digest, zero_pose_digest(c2, r2));
  std::printf("zero-pose digest 0x%016llx\n", static_cast<unsigned long long>(digest));
  EXPECT_EQ(digest, 0x71cf310b7e8bfa8fULL) << "the arithmetic differs from the reference platform's";
}

TEST(ZeroPose, DefaultHoldIsHalfASecond) {
  for (uint64_t seed = 201; seed <= 204; ++seed) {
    auto det = std::make_unique<ZeroPoseDetector>(ZeroPoseParams{});
    Feed feed(seed);
    int captured_at = -1;
    for (int i = 0; i < 100 && captured_at < 0; ++i) {
      if (feed.still(*det).event == ZeroPoseEvent::captured) captured_at = i;
    }
    EXPECT_EQ(captured_at, 49) << "seed " << seed;
    EXPECT_EQ(det->zero_pose().samples, 25U);  // the 0.5 s window less its newest 0.25 s
    expect_zero_matches(det->zero_pose(), feed.pose, 0.1 * kRadPerDeg, 0.2 * kRadPerDeg);
  }
}

TEST(ZeroPose, BiasedGyrosUpToFiveDegreesPerSecondAreStill) {
  for (uint64_t seed = 211; seed <= 218; ++seed) {
    auto det = std::make_unique<ZeroPoseDetector>(ZeroPoseParams{});
    Feed feed(seed, 5.0 * kRadPerDeg);
    if (seed == 211) {  // the corner of the allowance, opposite signs on the two IMUs
      feed.set_bias(Vec3::Constant(5.0 * kRadPerDeg), Vec3::Constant(-5.0 * kRadPerDeg));
    }
    int captured_at = -1;
    for (int i = 0; i < 150; ++i) {
      const ZeroPoseStatus s = feed.still(*det);
      ASSERT_EQ(s.check, StillCheck::still) << "seed " << seed << " sample " << i;
      if (s.event == ZeroPoseEvent::captured) captured_at = i;
    }
    EXPECT_EQ(captured_at, 49) << "seed " << seed;
    expect_zero_matches(det->zero_pose(), feed.pose, 0.07 * kRadPerDeg, 0.15 * kRadPerDeg);
    // The still run's mean gyro is the bias (0.1 deg/s noise over 125 samples: 0.009 deg/s).
    EXPECT_LT((det->zero_pose().gyro_bias_upper_rad_s - feed.bias_upper()).norm(), 0.05 * kRadPerDeg);
    EXPECT_LT((det->zero_pose().gyro_bias_fore_rad_s - feed.bias_fore()).norm(), 0.05 * kRadPerDeg);
  }
}

TEST(ZeroPose, BiasBeyondTheAllowanceIsNotStill) {
  auto det = std::make_unique<ZeroPoseDetector>(ZeroPoseParams{});
  Feed feed(221);
  feed.set_bias(Vec3(7.5 * kRadPerDeg, 0.0, 0.0), Vec3::Zero());  // 5 + 2 deg/s is the limit
  for (int i = 0; i < 200; ++i) EXPECT_EQ(feed.still(*det).check, StillCheck::upper_rotating) << i;
  EXPECT_FALSE(det->has_zero());
}

// Both segments turn together about a horizontal axis at a steady 3 deg/s: the gyros read a
// constant that the gyro test alone would take for a bias, R(1<-2) stays constant; only the
// accelerometers' tilt shows the motion.
TEST(ZeroPose, SlowSteadyTiltIsNotStillThoughItLooksLikeABias) {
  for (uint64_t seed = 231; seed <= 234; ++seed) {
    auto det = std::make_unique<ZeroPoseDetector>(ZeroPoseParams{});
    Feed feed(seed, 0.0);
    const Vec3 axis_earth = Vec3(feed.random_unit().x(), feed.random_unit().y(), 0.0).normalized();
    const double rate_rad_s = 3.0 * kRadPerDeg;
    int tilted = 0;
    for (int i = 0; i < 300; ++i) {
      const Mat3 turn = test::angle_axis(rate_rad_s * Feed::kDt * i, axis_earth).toRotationMatrix();
      const Mat3 r1 = turn * feed.pose.r_upper_to_earth;
      const Mat3 r2 = turn * feed.pose.r_fore_to_earth;
      const ZeroPoseStatus s =
          det->update(r1.transpose() * axis_earth * rate_rad_s + feed.noise3(0.1 * kRadPerDeg),
                      r1.transpose() * Vec3::UnitZ() * kGravity_m_s2 + feed.noise3(0.03),
                      r2.transpose() * axis_earth * rate_rad_s + feed.noise3(0.1 * kRadPerDeg),
                      r2.transpose() * Vec3::UnitZ() * kGravity_m_s2 + feed.noise3(0.03),
                      Quat(r1.transpose() * r2));
      if (s.check == StillCheck::upper_acc_changing || s.check == StillCheck::fore_acc_changing) ++tilted;
      ASSERT_NE(s.event, ZeroPoseEvent::captured) << "seed " << seed << " sample " << i;
    }
    EXPECT_GT(tilted, 5) << "seed " << seed;
  }
}

TEST(ZeroPose, RequestedCaptureTakesTheStillWindowOrTheSingleSample) {
  ZeroPoseParams p;
  p.automatic_capture = false;
  auto det = std::make_unique<ZeroPoseDetector>(p);
  Feed feed(241);
  for (int i = 0; i < 200; ++i) ASSERT_EQ(feed.still(*det).event, ZeroPoseEvent::none) << i;
  EXPECT_FALSE(det->has_zero());
  det->request_capture();
  ZeroPoseStatus s = feed.still(*det);
  EXPECT_EQ(s.event, ZeroPoseEvent::captured);
  EXPECT_EQ(det->zero_pose().samples, 25U);  // the still window less its newest 0.25 s, refined
  expect_zero_matches(det->zero_pose(), feed.pose, 0.1 * kRadPerDeg, 0.2 * kRadPerDeg);
  EXPECT_EQ(feed.still(*det).event, ZeroPoseEvent::refined);

  // In motion: the single sample of the request's tick.
  feed.move(*det, 50);
  det->request_capture();
  s = feed.move(*det, 1);
  EXPECT_EQ(s.event, ZeroPoseEvent::captured);
  EXPECT_NE(s.check, StillCheck::still);
  EXPECT_EQ(det->zero_pose().samples, 1U);
  EXPECT_EQ(feed.move(*det, 1).event, ZeroPoseEvent::none);
}

TEST(ZeroPose, UpdateDoesNotAllocateAndResetForgets) {
  auto det = make_detector();
  Feed feed(101);
  feed.still(*det);
  const test::AllocationCounter allocations;  // update() must not allocate
  for (int round = 0; round < 5; ++round) {
    for (int i = 0; i < 700; ++i) feed.still(*det);  // wraps the ring several times
    feed.move(*det, 30);
  }
  EXPECT_EQ(allocations.count(), 0u);
  EXPECT_TRUE(det->has_zero());
  det->reset();
  EXPECT_FALSE(det->has_zero());
  EXPECT_EQ(det->state().window_count, 0U);
}

TEST(ZeroPose, JointModeTakesTheZeroWhileTheArmTurnsAsAWhole) {
  ZeroPoseParams joint_params;
  joint_params.joint_only = true;
  for (uint64_t seed : {1u, 2u, 3u, 4u}) {
    Feed feed(seed, 3.0 * kRadPerDeg);  // biased gyros: a bias difference is still
    ZeroPoseDetector segments;
    ZeroPoseDetector joint(joint_params);
    const Quat held = feed.pose.q_upper_from_fore();
    int segments_captures = 0;
    int joint_capture_sample = -1;
    for (int i = 0; i < 150; ++i) {
      Feed copy = feed;  // the same samples for both detectors
      const ZeroPoseStatus a = feed.turn_together(segments, 1, 40.0 * kRadPerDeg);
      const ZeroPoseStatus b = copy.turn_together(joint, 1, 40.0 * kRadPerDeg);
      segments_captures += a.event == ZeroPoseEvent::captured ? 1 : 0;
      if (b.event == ZeroPoseEvent::captured && joint_capture_sample < 0) joint_capture_sample = i;
    }
    EXPECT_EQ(segments_captures, 0) << "seed " << seed;  // the segments move: not still
    EXPECT_EQ(joint_capture_sample, 49) << "seed " << seed;  // 0.5 s of a held joint
    ASSERT_TRUE(joint.has_zero());
    EXPECT_LT(rotation_angle(joint.zero_pose().q_upper_from_fore, held), 0.05 * kRadPerDeg) << "seed " << seed;
    EXPECT_FALSE(joint.zero_pose().gyro_bias_valid);
    EXPECT_EQ(joint.zero_pose().gyro_bias_upper_rad_s, Vec3::Zero());
    EXPECT_TRUE(segments.zero_pose().gyro_bias_valid);
  }
}

TEST(ZeroPose, JointModeRejectsAJointThatMovesSlowlyOrAtAll) {
  ZeroPoseParams joint_params;
  joint_params.joint_only = true;
  for (uint64_t seed : {1u, 2u, 3u}) {
    // 3 deg/s of flexion while the arm turns: a steady relative rate, which the rate test takes for a
    // bias difference; R(1<-2) drifts 0.5 deg in 0.17 s, so no 0.5 s run.
    Feed slow(seed);
    ZeroPoseDetector joint_slow(joint_params);
    slow.turn_together(joint_slow, 300, 40.0 * kRadPerDeg, 3.0 * kRadPerDeg);
    EXPECT_FALSE(joint_slow.has_zero()) << "seed " << seed;
    // 30 deg/s of flexion: not still at all.
    Feed fast(seed);
    ZeroPoseDetector joint_fast(joint_params);
    const ZeroPoseStatus s = fast.turn_together(joint_fast, 300, 40.0 * kRadPerDeg, 30.0 * kRadPerDeg);
    EXPECT_FALSE(joint_fast.has_zero()) << "seed " << seed;
    EXPECT_TRUE(s.check == StillCheck::joint_rotating || s.check == StillCheck::relative_rotation_changing);
  }
}

TEST(ZeroPose, JointModeAllowsTheFiltersBiasDriftGivenABiasEstimate) {
  // A short rest (0.3 s, under the 0.5 s hold), then the arm turning as a whole with the joint held.
  // The gyros carry a constant bias of 2 or 5 deg/s per axis, signs differing per axis and IMU, and
  // R(1<-2) is what filters integrating them give: it drifts at -b1 + R b2 (4 to 17 deg/s), which
  // the R(1<-2) checks alone take for a slow joint motion. With the bias the segments' rest gives,
  // the joint-still zero is taken; a joint flexing at 3 deg/s is still not still.
  ZeroPoseParams joint_params;
  joint_params.joint_only = true;
  const double signs[4][6] = {{1, -1, 1, -1, -1, 1}, {-1, 1, 1, 1, -1, -1}, {1, 1, -1, -1, 1, 1}, {-1, -1, -1, 1, 1, 1}};
  for (double bias_deg_s : {2.0, 5.0}) {
    for (uint64_t seed : {1u, 2u, 3u, 4u}) {
      const double* sg = signs[seed - 1];
      const Vec3 bias_upper = Vec3(sg[0], sg[1], sg[2]) * (bias_deg_s * kRadPerDeg);
      const Vec3 bias_fore = Vec3(sg[3], sg[4], sg[5]) * (bias_deg_s * kRadPerDeg);
      const std::string what = "bias " + std::to_string(bias_deg_s) + " deg/s, seed " + std::to_string(seed);
      Feed feed(seed);
      feed.set_bias(bias_upper, bias_fore);
      auto segments = make_detector(ZeroPoseParams{});
      for (int i = 0; i < 30; ++i) EXPECT_EQ(feed.still(*segments).check, StillCheck::still) << what;
      ASSERT_FALSE(segments->has_zero()) << what;  // the rest is too short for the segments' zero
      Vec3 estimate_upper = Vec3::Zero();
      Vec3 estimate_fore = Vec3::Zero();
      ASSERT_TRUE(segments->gyro_bias_candidate(estimate_upper, estimate_fore)) << what;
      EXPECT_LT((estimate_upper - bias_upper).norm(), 0.1 * kRadPerDeg) << what;
      EXPECT_LT((estimate_fore - bias_fore).norm(), 0.1 * kRadPerDeg) << what;

      auto with_estimate = std::make_unique<ZeroPoseDetector>(joint_params);
      auto without_estimate = std::make_unique<ZeroPoseDetector>(joint_params);
      with_estimate->set_gyro_bias_estimate(estimate_upper, estimate_fore);
      const Quat held = feed.pose.q_upper_from_fore();
      int capture_sample = -1;
      Quat captured = Quat::Identity();
      for (int i = 0; i < 150; ++i) {
        Feed copy = feed;  // the same samples for both detectors
        const ZeroPoseStatus a = feed.turn_together_drifting(*with_estimate, 1, 40.0 * kRadPerDeg);
        copy.turn_together_drifting(*without_estimate, 1, 40.0 * kRadPerDeg);
        if (a.event == ZeroPoseEvent::captured && capture_sample < 0) {
          capture_sample = i;
          captured = with_estimate->zero_pose().q_upper_from_fore;
        }
      }
      EXPECT_FALSE(without_estimate->has_zero()) << what;  // the drift taken for a joint motion
      EXPECT_EQ(capture_sample, 49) << what;               // 0.5 s of a held joint
      ASSERT_TRUE(with_estimate->has_zero()) << what;
      EXPECT_FALSE(with_estimate->zero_pose().gyro_bias_valid) << what;
      // The zero is the mean of the drifting R(1<-2) over its window (then refined with the run):
      // at the capture, within the drift of 0.5 s.
      const double drift_rad = (Quat(held) * bias_fore - bias_upper).norm() * 0.5;
      EXPECT_LT(rotation_angle(captured, held), drift_rad) << what;

      // The same with the joint flexing at 3 deg/s: the gyros less the bias see the turn.
      Feed slow(seed);
      slow.set_bias(bias_upper, bias_fore);
      auto slow_segments = make_detector(ZeroPoseParams{});
      for (int i = 0; i < 30; ++i) slow.still(*slow_segments);
      ASSERT_TRUE(slow_segments->gyro_bias_candidate(estimate_upper, estimate_fore)) << what;
      auto joint_slow = std::make_unique<ZeroPoseDetector>(joint_params);
      joint_slow->set_gyro_bias_estimate(estimate_upper, estimate_fore);
      slow.turn_together_drifting(*joint_slow, 300, 40.0 * kRadPerDeg, 3.0 * kRadPerDeg);
      EXPECT_FALSE(joint_slow->has_zero()) << what;
    }
  }
  // Segment mode has no bias estimate to take (and gives its bias candidate only from 0.25 s on).
  Feed feed(5);
  auto segments = make_detector(ZeroPoseParams{});
  Vec3 u = Vec3::Zero();
  Vec3 f = Vec3::Zero();
  for (int i = 0; i < 24; ++i) feed.still(*segments);
  EXPECT_FALSE(segments->gyro_bias_candidate(u, f));
  feed.still(*segments);
  EXPECT_TRUE(segments->gyro_bias_candidate(u, f));
  auto joint = std::make_unique<ZeroPoseDetector>(joint_params);
  EXPECT_FALSE(joint->gyro_bias_candidate(u, f));
  joint->set_gyro_bias_estimate(Vec3::Constant(kNaN), f);
  EXPECT_FALSE(joint->state().bias_estimate_valid);
  joint->set_gyro_bias_estimate(u, f);
  EXPECT_TRUE(joint->state().bias_estimate_valid);
  joint->reset();
  EXPECT_FALSE(joint->state().bias_estimate_valid);
}

}  // namespace
}  // namespace elbowcal
