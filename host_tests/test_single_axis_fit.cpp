// Tests of the single-axis fit (elbowcal/single_axis_fit.hpp) on a synthetic hinge: the upper arm
// turns in the world, the forearm follows it through one hinge, the gyros are the exact body rates.
#include "elbowcal/single_axis_fit.hpp"

#include "elbowcal/tracker.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>
#include <vector>

#include "test_portable_inputs.hpp"

namespace elbowcal {
namespace {

constexpr double kDt = 0.01;

struct HingeSample {
  Vec3 gyr_upper = Vec3::Zero();
  Vec3 gyr_fore = Vec3::Zero();
  Quat q_upper = Quat::Identity();  ///< as a 6D filter would give it (its own frame)
  Quat q_fore = Quat::Identity();   ///< turned by -delta about the vertical against IMU1's frame
  double hinge_rad = 0.0;
};

struct HingeMotion {
  Vec3 hinge_axis_upper = Vec3(0.3, -0.5, 0.81).normalized();
  Vec3 pronation_axis_fore = Vec3(0.9, 0.2, -0.38).normalized();
  double delta_rad = 40.0 * kRadPerDeg;  ///< relative heading of the two filter frames
  double pronation_amplitude_rad = 0.0;  ///< > 0: a second DoF moves too
  bool upper_still = false;
  /// > 0: until then both segments turn together about one fixed, tilted axis with the hinge still
  /// (a robot turning the whole arm), after it the upper arm stays put and the hinge moves [s].
  double common_turn_until_s = 0.0;
  static constexpr double kCommonTurnRadS = 0.65;  // 37 deg/s, as OpenAXES circle-100
  /// Gyro noise, per axis [rad/s]: a deterministic pseudo-random sequence (0: exact rates).
  double gyro_noise_rad_s = 0.0;
  int noise_seed = 0;
  Vec3 noise(int i, int imu) const {
    Vec3 n;
    for (int k = 0; k < 3; ++k) {
      n(k) = test::portable_sin(12.9898 * i + 78.233 * (3 * imu + k) + 0.5 * i * i + 37.719 * noise_seed);
    }
    return gyro_noise_rad_s * n;
  }

  Quat upper(double t) const {
    if (upper_still) return test::angle_axis(0.7, Vec3(0.0, 0.6, 0.8));
    if (common_turn_until_s > 0.0) {
      return test::angle_axis(kCommonTurnRadS * std::min(t, common_turn_until_s), Vec3(0.6, 0.0, 0.8));
    }
    return test::angle_axis(0.5 * test::portable_sin(2.0 * kPi * 0.3 * t), Vec3(1.0, 0.0, 0.0)) *
           test::angle_axis(0.4 * test::portable_sin(2.0 * kPi * 0.17 * t + 1.0), Vec3(0.0, 0.6, 0.8)) *
           test::angle_axis(0.9 * test::portable_sin(2.0 * kPi * 0.05 * t), Vec3(0.0, 0.0, 1.0));
  }
  double hinge(double t) const {
    if (t < common_turn_until_s) return 0.0;
    return 0.8 * test::portable_sin(2.0 * kPi * 0.5 * (t - common_turn_until_s));
  }
  Quat fore(double t) const {
    const Quat zero_relative = test::angle_axis(1.1, Vec3(0.2, 0.9, -0.4).normalized());
    const Quat pronation =
        test::angle_axis(pronation_amplitude_rad * test::portable_sin(2.0 * kPi * 0.37 * t + 0.5), pronation_axis_fore);
    return upper(t) * test::angle_axis(hinge(t), hinge_axis_upper) * zero_relative * pronation;
  }
  static Vec3 body_rate(const Quat& a, const Quat& b) {  // over one step, in the body frame
    double angle = 0.0;
    Vec3 axis = Vec3::UnitX();
    test::to_angle_axis(a.conjugate() * b, angle, axis);
    return axis * (angle / kDt);
  }
  HingeSample at(int i) const {
    const double t = i * kDt;
    HingeSample s;
    s.q_upper = upper(t);
    const Quat turn = test::angle_axis(-delta_rad, Vec3::UnitZ());
    s.q_fore = turn * fore(t);
    s.gyr_upper = body_rate(upper(t - 0.5 * kDt), upper(t + 0.5 * kDt));
    s.gyr_fore = body_rate(fore(t - 0.5 * kDt), fore(t + 0.5 * kDt));
    if (gyro_noise_rad_s > 0.0) {
      s.gyr_upper += noise(i, 0);
      s.gyr_fore += noise(i, 1);
    }
    s.hinge_rad = hinge(t);
    return s;
  }
};

double axis_error_deg(const Vec3& u, const Vec3& v) {
  return std::acos(std::min(1.0, std::abs(u.normalized().dot(v.normalized())))) * kDegPerRad;
}

struct FitRun {
  bool converged = false;
  double max_angle_error_deg = 0.0;  ///< over the converged ticks, against the hinge up to sign
};

FitRun run(SingleAxisFit& fit, const HingeMotion& m, int ticks) {
  const HingeSample zero = m.at(0);
  const Mat3 zero_raw = zero.q_upper.toRotationMatrix().transpose() * zero.q_fore.toRotationMatrix();
  const Vec3 zero_up = zero.q_upper.toRotationMatrix().transpose() * Vec3::UnitZ();
  FitRun r;
  double sign = 0.0;
  for (int i = 0; i < ticks; ++i) {
    const HingeSample s = m.at(i);
    fit.push(s.gyr_upper, s.gyr_fore, s.q_upper, s.q_fore);
    fit.fit();
    if (!fit.converged()) continue;
    r.converged = true;
    const double angle = fit.angle_rad(fit.upper_from_fore(s.q_upper, s.q_fore), zero_raw, zero_up, false);
    if (sign == 0.0 && std::abs(s.hinge_rad) > 0.2) sign = angle * s.hinge_rad > 0.0 ? 1.0 : -1.0;
    if (sign != 0.0) {
      r.max_angle_error_deg = std::max(r.max_angle_error_deg, std::abs(sign * angle - s.hinge_rad) * kDegPerRad);
    }
  }
  return r;
}

TEST(SingleAxisFit, FindsTheHingeAxisAndTheRelativeHeadingIn6D) {
  SingleAxisFitParams p;
  p.estimate_heading = true;
  for (double delta_deg : {40.0, -125.0, 170.0}) {
    SCOPED_TRACE(delta_deg);
    auto fit = std::make_unique<SingleAxisFit>(p);
    HingeMotion m;
    m.delta_rad = delta_deg * kRadPerDeg;
    const FitRun r = run(*fit, m, 1000);
    ASSERT_TRUE(r.converged);
    EXPECT_LT(axis_error_deg(fit->axis_upper(), m.hinge_axis_upper), 0.5);
    EXPECT_LT(std::abs(wrap_pi(fit->delta_rad() - m.delta_rad)) * kDegPerRad, 1.0);
    EXPECT_LT(fit->residual_ratio(), 0.05);
    EXPECT_LT(r.max_angle_error_deg, 1.0);
  }
}

TEST(SingleAxisFit, HeadingFixedIn9D) {
  SingleAxisFitParams p;  // estimate_heading false: delta = 0
  auto fit = std::make_unique<SingleAxisFit>(p);
  HingeMotion m;
  m.delta_rad = 0.0;
  const FitRun r = run(*fit, m, 800);
  ASSERT_TRUE(r.converged);
  EXPECT_EQ(fit->delta_rad(), 0.0);
  EXPECT_LT(axis_error_deg(fit->axis_upper(), m.hinge_axis_upper), 0.5);
  EXPECT_LT(r.max_angle_error_deg, 1.0);

  // The wrong relative heading (the magnetometers 40 deg off): the motion is no longer one axis.
  auto wrong = std::make_unique<SingleAxisFit>(p);
  m.delta_rad = 40.0 * kRadPerDeg;
  EXPECT_FALSE(run(*wrong, m, 800).converged);
  EXPECT_GT(wrong->residual_ratio(), 0.2);
}

TEST(SingleAxisFit, AStillUpperArmLeavesTheHeadingFreeButTheAngleRight) {
  SingleAxisFitParams p;
  p.estimate_heading = true;
  auto fit = std::make_unique<SingleAxisFit>(p);
  HingeMotion m;
  m.upper_still = true;
  const FitRun r = run(*fit, m, 800);
  ASSERT_TRUE(r.converged);
  EXPECT_LT(r.max_angle_error_deg, 1.0);
}

TEST(SingleAxisFit, SegmentsTurningTogetherAreNotJointMotion) {
  // Both segments turn together about a fixed axis, the hinge still (a robot turning the whole arm,
  // OpenAXES circle-100): w_r(delta) is one-dimensional at every delta (twice the common rate at
  // delta + pi) and zero only at the right one, so the off-axis residual alone leaves the choice to
  // small errors. Over 16 noise sequences the fit must keep the right delta and not converge. (This
  // white noise happens to favour the right delta even without the energy candidates; the real
  // recording whose errors did not is ReplayCli.AWholeArmTurnIsNotHingeMotionWithBiasedGyros.)
  SingleAxisFitParams p;
  p.estimate_heading = true;
  int wrong_heading = 0, converged = 0;
  for (double delta_deg : {40.0, -125.0}) {
    for (int seed = 0; seed < 8; ++seed) {
      auto fit = std::make_unique<SingleAxisFit>(p);
      HingeMotion m;
      m.delta_rad = delta_deg * kRadPerDeg;
      m.common_turn_until_s = 3.0;
      m.gyro_noise_rad_s = 0.02;
      m.noise_seed = seed;
      if (run(*fit, m, 300).converged) ++converged;
      if (std::abs(wrap_pi(fit->delta_rad() - m.delta_rad)) * kDegPerRad > 20.0) ++wrong_heading;
    }
  }
  EXPECT_EQ(converged, 0);
  EXPECT_EQ(wrong_heading, 0);
}

TEST(SingleAxisFit, AfterACommonTurnTheHingeConvergesWithTheRightAngle) {
  SingleAxisFitParams p;
  p.estimate_heading = true;
  for (double delta_deg : {40.0, -125.0}) {
    SCOPED_TRACE(delta_deg);
    auto fit = std::make_unique<SingleAxisFit>(p);
    HingeMotion m;
    m.delta_rad = delta_deg * kRadPerDeg;
    m.common_turn_until_s = 3.0;
    // The hinge moves after the turn, the upper arm still: converged, with the axis and the angle
    // right while the turn, which fixes delta, is in the 4 s window.
    const FitRun r = run(*fit, m, 650);
    ASSERT_TRUE(r.converged);
    EXPECT_LT(axis_error_deg(fit->axis_upper(), m.hinge_axis_upper), 0.5);
    EXPECT_LT(r.max_angle_error_deg, 1.0);
  }
}

TEST(SingleAxisFit, TwoMovingAxesDoNotConverge) {
  SingleAxisFitParams p;
  p.estimate_heading = true;
  auto fit = std::make_unique<SingleAxisFit>(p);
  HingeMotion m;
  m.pronation_amplitude_rad = 0.6;
  EXPECT_FALSE(run(*fit, m, 1000).converged);
  EXPECT_GT(fit->residual_ratio(), 0.2);
}

TEST(SingleAxisFit, RestAndAShortWindowGiveNoFit) {
  auto fit = std::make_unique<SingleAxisFit>(SingleAxisFitParams{});
  const Quat q = test::angle_axis(0.3, Vec3::UnitY());
  for (int i = 0; i < 99; ++i) {
    fit->push(Vec3::Zero(), Vec3::Zero(), q, q);
    fit->fit();
    ASSERT_FALSE(fit->has_fit()) << i;  // min_window_s = 1 s at 100 Hz
  }
  for (int i = 0; i < 400; ++i) {
    fit->push(Vec3(1e-3, 0.0, 0.0), Vec3::Zero(), q, q);
    fit->fit();
  }
  EXPECT_TRUE(fit->has_fit());
  EXPECT_FALSE(fit->converged());  // far below min_rate_rad_s
  const double nan = std::numeric_limits<double>::quiet_NaN();
  fit->push(Vec3(nan, 0.0, 0.0), Vec3::Zero(), q, q);  // ignored
  fit->fit();
  EXPECT_TRUE(std::isfinite(fit->residual_ratio()));
  EXPECT_TRUE(fit->axis_upper().allFinite());
}

// The whole tracker on a one-DoF arm: 1.5 s still, then only one axis moves, with gravity on the
// accelerometers (no magnetometers: 6D). The axis is horizontal at the zero pose (flexion) or
// vertical (the forearm's long axis: pronation); the other angle must stay empty.
struct TrackedHinge {
  int tracking_rows = 0;
  int moving_rows = 0;
  int other_angle_given = 0;
  double rmse_deg = 0.0;  ///< of the given angle against the hinge, up to sign
};

TrackedHinge track_hinge(const Vec3& axis_world_at_zero, bool expect_pronation) {
  HingeMotion m;
  m.delta_rad = 0.0;  // the sensors' own frames; the 6D filters make their own
  // IMU1 mounted so that the hinge axis points along axis_world_at_zero at the zero pose.
  const Quat mount = Quat::FromTwoVectors(m.hinge_axis_upper, axis_world_at_zero);
  auto tracker = std::make_unique<ElbowTracker>(TrackerParams{});
  const double rest_s = 1.5;
  TrackedHinge r;
  double sum_plus = 0.0, sum_minus = 0.0;
  const int n = 3000;
  for (int i = 0; i < n; ++i) {
    const double t = i * kDt;
    const int k = t < rest_s ? 0 : static_cast<int>(std::lround((t - rest_s) / kDt));
    HingeSample h = m.at(k);
    // Relative to the start, both segments rotated so that IMU1 starts at "mount".
    const Quat to_world = mount * m.upper(0.0).conjugate();
    PairedSample s;
    s.t_s = t;
    const Quat q1 = to_world * m.upper(k * kDt);
    const Quat q2 = to_world * m.fore(k * kDt);
    s.upper.gyr_rad_s = k == 0 ? Vec3::Zero() : h.gyr_upper;
    s.fore.gyr_rad_s = k == 0 ? Vec3::Zero() : h.gyr_fore;
    s.upper.acc_m_s2 = q1.conjugate() * Vec3(0.0, 0.0, kGravity_m_s2);
    s.fore.acc_m_s2 = q2.conjugate() * Vec3(0.0, 0.0, kGravity_m_s2);
    const TrackerOutput o = tracker->tick(s);
    if (k == 0) continue;
    ++r.moving_rows;
    if (o.state != TrackerState::tracking || !o.angles_valid) continue;
    ++r.tracking_rows;
    const bool other = expect_pronation ? o.flexion_observed : o.pronation_observed;
    if (other) ++r.other_angle_given;
    const double angle = expect_pronation ? o.pronation_deg : o.flexion_deg;
    const double truth = h.hinge_rad * kDegPerRad;
    sum_plus += (angle - truth) * (angle - truth);
    sum_minus += (angle + truth) * (angle + truth);
    EXPECT_EQ(o.hold, expect_pronation ? HoldReason::flexion_not_observed : HoldReason::pronation_not_observed);
  }
  if (r.tracking_rows > 0) r.rmse_deg = std::sqrt(std::min(sum_plus, sum_minus) / r.tracking_rows);
  std::printf("tracking %d of %d moving rows, other angle given %d, RMSE %.3f deg\n", r.tracking_rows,
              r.moving_rows, r.other_angle_given, r.rmse_deg);
  return r;
}

TEST(SingleAxisTracker, FlexionOnlyGivesFlexionAndNoPronation) {
  const TrackedHinge r = track_hinge(Vec3(1.0, 0.0, 0.0), false);
  EXPECT_GT(r.tracking_rows, r.moving_rows * 8 / 10);
  EXPECT_EQ(r.other_angle_given, 0);
  EXPECT_LT(r.rmse_deg, 1.5);
}

TEST(SingleAxisTracker, PronationOnlyGivesPronationAndNoFlexion) {
  const TrackedHinge r = track_hinge(Vec3(0.1, 0.0, 1.0).normalized(), true);
  EXPECT_GT(r.tracking_rows, r.moving_rows * 8 / 10);
  EXPECT_EQ(r.other_angle_given, 0);
  EXPECT_LT(r.rmse_deg, 1.5);
}

TEST(SingleAxisTracker, AnAmbiguousAxisGivesNoAngle) {
  // 55 deg from the vertical: between the pronation (45) and flexion (65) bands.
  const double tilt = 55.0 * kRadPerDeg;
  HingeMotion m;
  const TrackedHinge r = track_hinge(Vec3(std::sin(tilt), 0.0, std::cos(tilt)), false);
  EXPECT_EQ(r.tracking_rows, 0);
}

}  // namespace
}  // namespace elbowcal
