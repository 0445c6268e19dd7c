// RelativeHeading on its own, without the tracker or an axis window: which filters run and feed the
// window in 6d, 9d and auto, R(1<-2) with its heading, auto's agreement count and hand-over, and the
// monitor's switch to the constraint during a field disturbance (AxisFit supplied by the test).
#include <gtest/gtest.h>

#include <cmath>

#include "elbowcal/relative_heading.hpp"
#include "elbowcal/sim/arm_simulator.hpp"

namespace elbowcal {
namespace {

Quat about(const Vec3& axis, double angle_rad) { return Quat(Eigen::AngleAxisd(angle_rad, axis.normalized())); }

/// Both segments still, each with its own tilt and its own magnetic field direction.
PairedSample still_sample(double t_s, bool with_mag) {
  PairedSample s;
  s.t_s = t_s;
  s.upper.acc_m_s2 = Vec3(0.5, -0.3, 9.78);
  s.fore.acc_m_s2 = Vec3(-1.2, 2.0, 9.5);
  s.upper.mag = Vec3(18.0, 6.0, -40.0);
  s.fore.mag = Vec3(-4.0, 20.0, -41.0);
  s.upper.has_mag = with_mag;
  s.fore.has_mag = with_mag;
  return s;
}

RelativeHeadingParams params_for(HeadingMode mode) {
  RelativeHeadingParams p;
  p.mode = mode;
  return p;
}

/// A converged fit whose delta (when estimated) is `delta_rad`, rated `rating`.
AxisFit converged_fit(double delta_rad, double rating) {
  AxisFit f;
  f.has_estimate = true;
  f.converged = true;
  f.flexion_axis_upper = Vec3(0.3, 0.9, 0.2).normalized();
  f.pronation_axis_fore = Vec3(-0.2, 0.4, 0.9).normalized();
  f.heading_offset_rad = delta_rad;
  f.heading_rating = rating;
  return f;
}

bool same_bits(const Quat& a, const Quat& b) { return a.coeffs() == b.coeffs(); }

double angle_between(const Mat3& a, const Mat3& b) { return Eigen::AngleAxisd(a.transpose() * b).angle(); }

TEST(RelativeHeading, SixDimensionalIgnoresTheMagnetometersAndAppliesTheWindowsDelta) {
  RelativeHeading heading(params_for(HeadingMode::imu_6d));
  OrientationFilter<double> upper_6d(OrientationFilterParams{}, 0.01), fore_6d(OrientationFilterParams{}, 0.01);
  const double delta_rad = 0.3;
  for (int i = 0; i < 200; ++i) {
    const PairedSample s = still_sample(0.01 * i, true);
    heading.update(s);
    upper_6d.update(s.upper.gyr_rad_s, s.upper.acc_m_s2);
    fore_6d.update(s.fore.gyr_rad_s, s.fore.acc_m_s2);
    ASSERT_TRUE(same_bits(heading.filter_upper().orientation(), upper_6d.orientation()));
    ASSERT_TRUE(same_bits(heading.filter_fore().orientation(), fore_6d.orientation()));
    EXPECT_FALSE(heading.window_paused());
    const RelativeOrientation r = heading.relative_orientation(s, converged_fit(delta_rad, 1.7));
    const Mat3 expected = (upper_6d.orientation().conjugate() * about(Vec3::UnitZ(), delta_rad) *
                           fore_6d.orientation()).toRotationMatrix();
    ASSERT_LT(angle_between(r.upper_from_fore, expected), 1e-9);
    EXPECT_TRUE(r.heading_estimated);
    EXPECT_EQ(r.source, HeadingSource::constraint);
    EXPECT_TRUE(r.heading_valid);
    EXPECT_DOUBLE_EQ(r.heading_offset_deg, delta_rad * kDegPerRad);
    EXPECT_EQ(r.heading_rating, 1.0);  // clamped
  }
  EXPECT_EQ(heading.in_effect(), HeadingMode::imu_6d);
  EXPECT_FALSE(heading.in_start_phase());
  // A delta the window could not estimate: R stays unturned and the heading is not valid.
  const PairedSample s = still_sample(2.0, true);
  heading.update(s);
  const RelativeOrientation r = heading.relative_orientation(s, converged_fit(std::nan(""), 0.5));
  EXPECT_FALSE(r.heading_valid);
  EXPECT_LT(angle_between(r.upper_from_fore, heading.upper_from_fore_unturned().toRotationMatrix()), 1e-12);
}

TEST(RelativeHeading, NineDimensionalTrustsTheMagnetometers) {
  RelativeHeading heading(params_for(HeadingMode::mag_9d));
  OrientationFilter<double> upper_9d(OrientationFilterParams{}, 0.01), fore_9d(OrientationFilterParams{}, 0.01);
  for (int i = 0; i < 200; ++i) {
    const PairedSample s = still_sample(0.01 * i, true);
    heading.update(s);
    upper_9d.update(s.upper.gyr_rad_s, s.upper.acc_m_s2, s.upper.mag);
    fore_9d.update(s.fore.gyr_rad_s, s.fore.acc_m_s2, s.fore.mag);
    ASSERT_TRUE(same_bits(heading.filter_upper().orientation(), upper_9d.orientation()));
    ASSERT_TRUE(same_bits(heading.filter_fore().orientation(), fore_9d.orientation()));
    // The fit's delta is ignored: the magnetometers are trusted (delta = 0).
    const RelativeOrientation r = heading.relative_orientation(s, converged_fit(0.5, 1.0));
    const Mat3 expected = (upper_9d.orientation().conjugate() * fore_9d.orientation()).toRotationMatrix();
    ASSERT_LT(angle_between(r.upper_from_fore, expected), 1e-9);
    EXPECT_FALSE(r.heading_estimated);
    EXPECT_EQ(r.source, HeadingSource::magnetometer);
    EXPECT_TRUE(r.heading_valid);
  }
  // The 9D heading differs from the 6D one here: the test would not see a filter mix-up otherwise.
  OrientationFilter<double> upper_6d(OrientationFilterParams{}, 0.01);
  for (int i = 0; i < 200; ++i) upper_6d.update(still_sample(0.0, false).upper.gyr_rad_s, still_sample(0.0, false).upper.acc_m_s2);
  EXPECT_GT(upper_6d.orientation().angularDistance(upper_9d.orientation()), 0.05);
  EXPECT_FALSE(heading.update_handover(2.0, true, converged_fit(0.0, 1.0)).fill_magnetometer_window);
}

TEST(RelativeHeading, AutoWithoutMagnetometersIsSixDimensional) {
  RelativeHeading heading;  // auto
  EXPECT_FALSE(heading.heading_estimated());  // unresolved
  heading.update(still_sample(0.0, false));
  EXPECT_EQ(heading.in_effect(), HeadingMode::imu_6d);
  EXPECT_TRUE(heading.heading_estimated());
  EXPECT_FALSE(heading.in_start_phase());
  // Resolved once: a later sample with magnetometers changes nothing.
  heading.update(still_sample(0.01, true));
  EXPECT_EQ(heading.in_effect(), HeadingMode::imu_6d);
  const RelativeOrientation r = heading.relative_orientation(still_sample(0.01, true), converged_fit(0.1, 1.0));
  EXPECT_EQ(r.source, HeadingSource::constraint);
}

TEST(RelativeHeading, AutoStartPhaseFeedsTheWindowFromTheReferenceFilters) {
  RelativeHeading heading;  // auto
  Quat previous_reference_upper = Quat::Identity(), previous_upper = Quat::Identity();
  for (int i = 0; i < 100; ++i) {
    PairedSample s = still_sample(0.01 * i, true);
    s.upper.gyr_rad_s = Vec3(0.2, -0.1, 0.4);  // turning: consecutive orientations differ
    s.fore.gyr_rad_s = Vec3(-0.3, 0.2, 0.1);
    heading.update(s);
    ASSERT_TRUE(heading.in_start_phase());
    const WindowSample& w = heading.window_sample();
    const WindowSample& m = heading.magnetometer_window_sample();
    const Quat ref_upper = heading.reference_upper().orientation();
    const Quat ref_fore = heading.reference_fore().orientation();
    EXPECT_TRUE(same_bits(heading.upper_from_fore_unturned(), (ref_upper.conjugate() * ref_fore).normalized()));
    EXPECT_EQ(w.gyr_upper_rad_s, Vec3(s.upper.gyr_rad_s - heading.reference_upper().gyro_bias_rad_s()));
    EXPECT_EQ(m.gyr_fore_rad_s, Vec3(s.fore.gyr_rad_s - heading.filter_fore().gyro_bias_rad_s()));
    if (i == 0) {
      EXPECT_TRUE(same_bits(w.q_upper, ref_upper));
    } else {
      // The midpoint of the reference filter's step, not its end, and not the 9D filter's.
      const Quat mid((previous_reference_upper.coeffs() + ref_upper.coeffs()).normalized());
      EXPECT_LT(w.q_upper.angularDistance(mid), 1e-12);
      EXPECT_GT(w.q_upper.angularDistance(ref_upper), 1e-4);
      const Quat mid_9d((previous_upper.coeffs() + heading.filter_upper().orientation().coeffs()).normalized());
      EXPECT_LT(m.q_upper.angularDistance(mid_9d), 1e-12);
    }
    EXPECT_GT(w.q_fore.angularDistance(m.q_fore), 1e-3);  // the two filter pairs differ (9D heading)
    previous_reference_upper = ref_upper;
    previous_upper = heading.filter_upper().orientation();
    const RelativeOrientation r = heading.relative_orientation(s, converged_fit(0.2, 1.0));
    EXPECT_TRUE(r.heading_estimated);
    EXPECT_EQ(r.source, HeadingSource::constraint);
  }
}

/// auto with magnetometers, still samples; the fit's delta is h + `offset_rad(i)` on tick i.
struct HandoverRun {
  int fill_ticks = 0;
  int handover_tick = -1;
};
template <class Offset, class Rating>
HandoverRun run_handover(RelativeHeading& heading, int ticks, bool tracking, Offset offset_rad, Rating rating) {
  HandoverRun run;
  for (int i = 0; i < ticks && run.handover_tick < 0; ++i) {
    const PairedSample s = still_sample(0.01 * i, true);
    heading.update(s);
    const AxisFit fit = converged_fit(heading.state().mag_relative_heading_rad + offset_rad(i), rating(i));
    heading.relative_orientation(s, fit);
    const HandoverStep step = heading.update_handover(s.t_s, tracking, fit);
    if (step.fill_magnetometer_window) ++run.fill_ticks;
    if (step.handed_over) run.handover_tick = i;
  }
  return run;
}

TEST(RelativeHeading, HandsOverAfterFiveSecondsOfAgreement) {
  RelativeHeading heading;
  const HandoverRun run = run_handover(heading, 2000, true, [](int) { return 0.01; }, [](int) { return 1.0; });
  EXPECT_EQ(run.handover_tick, 499);  // handover_agree_s = 5 s at 100 Hz: the 500th agreeing tick
  EXPECT_EQ(run.fill_ticks, 500);     // the magnetometer window filled on every one of them
  EXPECT_FALSE(heading.in_start_phase());
  EXPECT_FALSE(heading.heading_estimated());
  EXPECT_TRUE(heading.state().handed_over);
  EXPECT_DOUBLE_EQ(heading.state().handover_t_s, 4.99);
  EXPECT_EQ(heading.state().handover_trust_ticks, 500u);
  EXPECT_EQ(heading.monitor().state().reference_ticks, 500u);  // the reference ran on the agreement only
  EXPECT_GE(heading.monitor().state().baseline_samples, 200u);  // armed: switch_back_hold_s at 100 Hz
  // From now on the 9D filters: R unturned, the magnetometer the source.
  const PairedSample s = still_sample(5.0, true);
  heading.update(s);
  const RelativeOrientation r = heading.relative_orientation(s, converged_fit(0.0, 0.0));
  EXPECT_EQ(r.source, HeadingSource::magnetometer);
  EXPECT_TRUE(same_bits(heading.upper_from_fore_unturned(),
                        (heading.filter_upper().orientation().conjugate() * heading.filter_fore().orientation()).normalized()));
  EXPECT_FALSE(heading.update_handover(5.0, true, converged_fit(0.0, 1.0)).fill_magnetometer_window);
}

TEST(RelativeHeading, ARatedDisagreementRestartsTheCountAndUnratedTicksHoldIt) {
  RelativeHeading heading;
  // 3 deg off (over handover_agree_deg = 2) on tick 300; unrated (rating 0.2 < 0.5) on ticks 400-499.
  const HandoverRun run = run_handover(
      heading, 2000, true, [](int i) { return i == 300 ? 3.0 * kRadPerDeg : 0.0; },
      [](int i) { return i >= 400 && i < 500 ? 0.2 : 1.0; });
  EXPECT_EQ(run.handover_tick, 300 + 100 + 500);  // restarted at 300; 100 unrated ticks did not count
  EXPECT_EQ(run.fill_ticks, 300 + 100 + 500);     // but the window filled on them
}

TEST(RelativeHeading, NoHandOverBeforeTracking) {
  RelativeHeading heading;
  const HandoverRun run = run_handover(heading, 1500, false, [](int) { return 0.0; }, [](int) { return 1.0; });
  EXPECT_EQ(run.handover_tick, -1);
  EXPECT_EQ(run.fill_ticks, 0);
  EXPECT_TRUE(heading.in_start_phase());
  EXPECT_EQ(heading.monitor().state().reference_ticks, 0u);  // restarted on every tick
}

/// auto, not yet tracking and the fit not converged: the window delta is h + `offset_rad(i)`. Returns
/// the first tick on which delta is corroborated (-1: never).
template <class Offset>
int first_corroborated_tick(RelativeHeading& heading, int ticks, Offset offset_rad, double rating) {
  for (int i = 0; i < ticks; ++i) {
    const PairedSample s = still_sample(0.01 * i, true);
    heading.update(s);
    AxisFit fit = converged_fit(0.0, rating);
    fit.converged = false;
    fit.heading_window_rad = heading.state().mag_relative_heading_rad + offset_rad(i);
    fit.heading_offset_rad = fit.heading_window_rad + 0.5;  // the smoothed delta lags: not compared
    heading.relative_orientation(s, fit);
    heading.update_handover(s.t_s, false, fit);
    if (heading.heading_corroborated()) return i;
  }
  return -1;
}

TEST(RelativeHeading, MagnetometersAgreeingWithTheWindowsDeltaCorroborateItBeforeConvergence) {
  RelativeHeading agreeing;
  // corroborate_agree_s = 0.5 s at 100 Hz: the 50th rated agreeing tick, though nothing converged.
  EXPECT_EQ(first_corroborated_tick(agreeing, 300, [](int) { return 0.01; }, 1.0), 49);
  EXPECT_FALSE(agreeing.state().handed_over);  // corroboration is not the hand-over
  // A rated disagreement (3 deg > handover_agree_deg) restarts the run.
  RelativeHeading restarted;
  EXPECT_EQ(first_corroborated_tick(restarted, 300, [](int i) { return i == 30 ? 3.0 * kRadPerDeg : 0.0; }, 1.0),
            30 + 50);
  // A field 3 deg off throughout, or an unrated delta, never corroborates.
  RelativeHeading disturbed;
  EXPECT_EQ(first_corroborated_tick(disturbed, 300, [](int) { return 3.0 * kRadPerDeg; }, 1.0), -1);
  RelativeHeading unrated;
  EXPECT_EQ(first_corroborated_tick(unrated, 300, [](int) { return 0.0; }, 0.2), -1);
  // 6d has no magnetometers to corroborate with.
  RelativeHeading six(params_for(HeadingMode::imu_6d));
  EXPECT_EQ(first_corroborated_tick(six, 300, [](int) { return 0.0; }, 1.0), -1);
}

TEST(RelativeHeading, ADisturbedFieldHandsTheHeadingToTheConstraintAndPausesTheWindow) {
  // The simulator with a 40 deg field rotation at the forearm from 15 s; the fit has the true axes
  // (converged) and, in the start phase, the magnetometers' own relative heading as delta, so that
  // the hand-over comes 5 s after "tracking" starts at 3 s.
  sim::SimParams p;
  p.seed = 3;
  p.duration_s = 24.0;
  p.mag_disturbances[0].sensor = sim::Sensor::fore;
  p.mag_disturbances[0].start_s = 15.0;
  p.mag_disturbances[0].duration_s = 8.0;
  p.mag_disturbances[0].angle_deg = 40.0;
  p.mag_disturbance_count = 1;
  sim::ArmSimulator simulator(p);
  RelativeHeading heading;
  AxisFit fit = converged_fit(0.0, 1.0);
  fit.flexion_axis_upper = simulator.flexion_axis_imu1();
  fit.pronation_axis_fore = simulator.pronation_axis_imu2();
  double first_constraint_s = -1.0, max_turn_rad = 0.0;
  sim::SimSample s;
  while (simulator.next(s)) {
    heading.update(s.imu);
    fit.heading_offset_rad = heading.heading_estimated() ? heading.state().mag_relative_heading_rad : 0.0;
    const RelativeOrientation r = heading.relative_orientation(s.imu, fit);
    heading.update_handover(s.imu.t_s, s.imu.t_s >= 3.0, fit);
    if (r.heading_estimated) continue;
    // After the hand-over: the window pauses exactly while the constraint holds the heading, and R
    // is then turned by the monitor's delta.
    ASSERT_EQ(heading.window_paused(), r.source == HeadingSource::constraint) << s.imu.t_s;
    const double turn_rad = angle_between(r.upper_from_fore, heading.upper_from_fore_unturned().toRotationMatrix());
    if (r.source == HeadingSource::constraint) {
      if (first_constraint_s < 0.0) first_constraint_s = s.imu.t_s;
      max_turn_rad = std::max(max_turn_rad, turn_rad);
    } else {
      ASSERT_LT(turn_rad, 1e-12) << s.imu.t_s;
    }
  }
  ASSERT_TRUE(heading.state().handed_over);
  EXPECT_NEAR(heading.state().handover_t_s, 8.0, 0.5);
  EXPECT_GT(first_constraint_s, 15.0);
  EXPECT_LT(first_constraint_s, 18.0);
  EXPECT_GT(max_turn_rad * kDegPerRad, 5.0);
}

}  // namespace
}  // namespace elbowcal
