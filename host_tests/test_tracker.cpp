// ElbowTracker end to end on the project's simulator: states, convergence, accuracy guards, signs,
// bad samples, re-zero, stillness, and no heap on the tick path.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <limits>
#include <memory>
#include <new>
#include <vector>

#include "elbowcal/sim/arm_simulator.hpp"
#include "elbowcal/tracker.hpp"
#include "counting_operator_new.hpp"

namespace elbowcal {
namespace {

struct RunResult {
  std::vector<TrackerOutput> outputs;
  std::vector<sim::PhysicalState> truth;
  Vec3 true_flexion_axis;
  Vec3 true_pronation_axis;
  TrackerSummary summary;
};

double axis_error_deg(const Vec3& estimate, const Vec3& truth) {
  return std::acos(std::min(1.0, std::abs(estimate.normalized().dot(truth)))) * kDegPerRad;
}

RunResult run(const sim::SimParams& sim_params, const TrackerParams& tracker_params = {}) {
  sim::ArmSimulator simulator(sim_params);
  EXPECT_TRUE(simulator.valid());
  auto tracker = std::make_unique<ElbowTracker>(tracker_params);
  RunResult r;
  r.true_flexion_axis = simulator.flexion_axis_imu1();
  r.true_pronation_axis = simulator.pronation_axis_imu2();
  sim::SimSample s;
  while (simulator.next(s)) {
    r.outputs.push_back(tracker->tick(s.imu));
    r.truth.push_back(s.truth);
  }
  r.summary = tracker->summary();
  return r;
}

void expect_no_nan(const TrackerOutput& o) {
  ASSERT_TRUE(std::isfinite(o.t_s));
  ASSERT_TRUE(std::isfinite(o.quality));
  ASSERT_GE(o.quality, 0.0);
  ASSERT_LE(o.quality, 1.0);
  if (o.angles_valid) {
    ASSERT_TRUE(std::isfinite(o.flexion_deg) && std::isfinite(o.pronation_deg) && std::isfinite(o.carrying_deg));
  }
  if (o.axes_valid) {
    ASSERT_TRUE(o.flexion_axis_upper.allFinite() && o.pronation_axis_fore.allFinite());
    ASSERT_NEAR(o.flexion_axis_upper.norm(), 1.0, 1e-9);
    ASSERT_NEAR(o.pronation_axis_fore.norm(), 1.0, 1e-9);
  }
}

/// RMSE of flexion and pronation over the rows from `from_s` on (all must have angles).
void angle_rmse(const RunResult& r, double from_s, double& flexion_rmse, double& pronation_rmse) {
  double sf = 0.0, sp = 0.0;
  int n = 0;
  for (std::size_t i = 0; i < r.outputs.size(); ++i) {
    if (r.outputs[i].t_s < from_s) continue;
    EXPECT_TRUE(r.outputs[i].angles_valid) << "no angles at t = " << r.outputs[i].t_s;
    if (!r.outputs[i].angles_valid) continue;
    const double ef = r.outputs[i].flexion_deg - r.truth[i].flexion_true_deg;
    const double ep = r.outputs[i].pronation_deg - r.truth[i].pronation_true_deg;
    sf += ef * ef;
    sp += ep * ep;
    ++n;
  }
  ASSERT_GT(n, 100);
  flexion_rmse = std::sqrt(sf / n);
  pronation_rmse = std::sqrt(sp / n);
}

TEST(Tracker, FindsAxesAndTracksAnglesOnSeveralSeeds) {
  for (uint64_t seed : {11u, 12u, 13u}) {
    SCOPED_TRACE(seed);
    sim::SimParams p;
    p.seed = seed;
    p.duration_s = 30.0;
    const RunResult r = run(p);
    // States only move forward: zeroing -> calibrating -> tracking.
    int previous = 0;
    for (const auto& o : r.outputs) {
      expect_no_nan(o);
      const int now = static_cast<int>(o.state);
      ASSERT_GE(now, previous) << "state went back at t = " << o.t_s;
      previous = now;
      if (o.state != TrackerState::tracking) {
        ASSERT_FALSE(o.angles_valid);
      }
    }
    ASSERT_TRUE(r.summary.zero_pose_taken);
    ASSERT_TRUE(r.summary.motion_started);
    ASSERT_TRUE(r.summary.converged);
    EXPECT_LT(r.summary.converged_t_s - r.summary.motion_onset_t_s, 5.0);
    // Captured after the detector's 0.5 s hold, inside the rest (then refined until motion).
    EXPECT_GE(r.summary.zero_pose_t_s, 0.45);
    EXPECT_LT(r.summary.zero_pose_t_s, p.rest_s);
    const TrackerOutput& last = r.outputs.back();
    EXPECT_LT(axis_error_deg(last.flexion_axis_upper, r.true_flexion_axis), 2.0);
    EXPECT_LT(axis_error_deg(last.pronation_axis_fore, r.true_pronation_axis), 2.0);
    // Signs: the output axes equal the true, anatomically signed axes (not their negatives).
    EXPECT_GT(last.flexion_axis_upper.dot(r.true_flexion_axis), 0.9);
    EXPECT_GT(last.pronation_axis_fore.dot(r.true_pronation_axis), 0.9);
    double flexion_rmse = 0.0, pronation_rmse = 0.0;
    angle_rmse(r, r.summary.motion_onset_t_s + 10.0, flexion_rmse, pronation_rmse);
    // Regression guards, looser than the documented figures (docs/accuracy.md).
    EXPECT_LT(flexion_rmse, 2.0);
    EXPECT_LT(pronation_rmse, 3.0);
  }
}

// A constant gyro bias up to 5 deg/s per axis: the still pose is still found, and its mean gyro
// seeds the filters' bias, so the angles keep the unbiased accuracy. Fails without the seeding
// (pronation 9-17 deg RMSE at 2 deg/s) or with a magnitude-based stillness test (no zero pose).
TEST(Tracker, BiasedGyrosStillGiveAZeroPoseAndAccurateAngles) {
  for (double bias_dps : {2.0, 5.0}) {
    for (uint64_t seed : {1u, 2u, 3u}) {
      SCOPED_TRACE(testing::Message() << "bias " << bias_dps << " deg/s, seed " << seed);
      sim::SimParams p;
      p.seed = seed;
      p.duration_s = 30.0;
      p.noise.gyro_bias_max_rad_s = bias_dps * kRadPerDeg;
      const RunResult r = run(p);
      ASSERT_TRUE(r.summary.zero_pose_taken);
      EXPECT_LT(r.summary.zero_pose_t_s, p.rest_s);
      ASSERT_TRUE(r.summary.converged);
      EXPECT_LT(r.summary.converged_t_s - r.summary.motion_onset_t_s, 5.0);
      double flexion_rmse = 0.0, pronation_rmse = 0.0;
      angle_rmse(r, r.summary.motion_onset_t_s + 10.0, flexion_rmse, pronation_rmse);
      EXPECT_LT(flexion_rmse, 2.0);
      EXPECT_LT(pronation_rmse, 3.0);
    }
  }
}

// The zero pose's inclination comes from the accelerometers: the filters integrate a 5 deg/s bias for
// the half second before the zero pose seeds it, and their R(1<-2) then carries that tilt; the
// accelerometers do not. Mean angle error (the zero's offset) after convergence, with and without
// the alignment; and unbiased, the alignment changes little.
TEST(Tracker, TheZeroPoseInclinationComesFromGravityNotFromTheBiasedFilters) {
  const auto offsets = [](double bias_dps, uint64_t seed, bool aligned, double& flexion_deg, double& pronation_deg) {
    sim::SimParams p;
    p.seed = seed;
    p.duration_s = 30.0;
    p.noise.gyro_bias_max_rad_s = bias_dps * kRadPerDeg;
    p.rest_s = 0.8;  // as short as the real rigs' (0.7-1.2 s): no time for the filters to level off
    TrackerParams tp;
    tp.zero_pose_gravity_aligned = aligned;
    const RunResult r = run(p, tp);
    ASSERT_TRUE(r.summary.converged);
    double sf = 0.0, sp = 0.0;
    int n = 0;
    for (std::size_t i = 0; i < r.outputs.size(); ++i) {
      if (r.outputs[i].t_s < r.summary.converged_t_s + 5.0 || !r.outputs[i].angles_valid) continue;
      sf += r.outputs[i].flexion_deg - r.truth[i].flexion_true_deg;
      sp += r.outputs[i].pronation_deg - r.truth[i].pronation_true_deg;
      ++n;
    }
    ASSERT_GT(n, 1000);
    flexion_deg = sf / n;
    pronation_deg = sp / n;
  };
  double worst_aligned = 0.0, worst_unaligned = 0.0;
  for (uint64_t seed : {1u, 2u, 3u}) {
    SCOPED_TRACE(testing::Message() << "seed " << seed);
    double fa = 0.0, pa = 0.0, fu = 0.0, pu = 0.0, f0 = 0.0, p0 = 0.0;
    offsets(5.0, seed, true, fa, pa);
    offsets(5.0, seed, false, fu, pu);
    offsets(0.0, seed, true, f0, p0);
    std::printf("seed %d: offsets aligned %.3f / %.3f, not aligned %.3f / %.3f, unbiased %.3f / %.3f deg\n",
                static_cast<int>(seed), fa, pa, fu, pu, f0, p0);
    worst_aligned = std::max({worst_aligned, std::abs(fa - f0), std::abs(pa - p0)});
    worst_unaligned = std::max({worst_unaligned, std::abs(fu - f0), std::abs(pu - p0)});
  }
  // Measured: aligned within 0.37 deg of the unbiased offsets, not aligned up to 1.13 deg off.
  EXPECT_LT(worst_aligned, 0.5);
  EXPECT_GT(worst_unaligned, worst_aligned + 0.5);
}

// Any constant rate from 25 to 400 Hz: every time-like parameter is in seconds (or scaled to the
// rate), so the zero pose comes after 0.5 s and the axes converge within a few seconds; only the
// window (M = 500 samples) spans a rate-dependent time (docs/axis-estimator.md, "Any sample rate").
TEST(Tracker, AnyRateFrom25To400HzTracks) {
  for (double rate_hz : {25.0, 40.0, 125.0, 200.0, 400.0}) {
    SCOPED_TRACE(testing::Message() << rate_hz << " Hz");
    sim::SimParams p;
    p.seed = 1;
    p.duration_s = 30.0;
    p.rate_hz = rate_hz;
    TrackerParams tp;
    tp.sample_rate_hz = rate_hz;
    const RunResult r = run(p, tp);
    ASSERT_TRUE(r.summary.zero_pose_taken);
    EXPECT_NEAR(r.summary.zero_pose_t_s, 0.5, 1.5 / rate_hz + 0.01);
    ASSERT_TRUE(r.summary.converged);
    // Above 200 Hz the window takes averaged groups (WindowDecimator), so 400 Hz converges like 100 Hz
    // (before: its 1.25 s window took 15.9 s on this seed in the sanitiser build).
    const double max_convergence_s = rate_hz < 30.0 ? 10.0 : 7.0;
    EXPECT_LT(r.summary.converged_t_s - r.summary.motion_onset_t_s, max_convergence_s);
    double flexion_rmse = 0.0, pronation_rmse = 0.0;
    angle_rmse(r, r.summary.converged_t_s + 5.0, flexion_rmse, pronation_rmse);
    EXPECT_LT(flexion_rmse, rate_hz < 30.0 ? 3.0 : 2.0);
    EXPECT_LT(pronation_rmse, rate_hz < 30.0 ? 5.0 : 3.0);
  }
}

// An explicit zero-pose time: no zero before it (so no angles), the zero taken at it, and the
// angles referenced to the pose there, even though a still pose came earlier.
TEST(Tracker, ZeroAtTimeTakesTheZeroPoseThere) {
  sim::SimParams p;
  p.seed = 14;
  p.duration_s = 30.0;
  TrackerParams tp;
  tp.zero_at_t_s = 2.0;  // inside the 3 s rest
  const RunResult r = run(p, tp);
  ASSERT_TRUE(r.summary.zero_pose_taken);
  EXPECT_GE(r.summary.zero_pose_t_s, 2.0);
  EXPECT_LT(r.summary.zero_pose_t_s, 2.02);
  for (std::size_t i = 0; i < r.outputs.size() && r.outputs[i].t_s < 2.0; ++i) {
    ASSERT_EQ(r.outputs[i].state, TrackerState::zeroing) << r.outputs[i].t_s;
  }
  ASSERT_TRUE(r.summary.converged);
  double flexion_rmse = 0.0, pronation_rmse = 0.0;
  angle_rmse(r, r.summary.motion_onset_t_s + 10.0, flexion_rmse, pronation_rmse);
  EXPECT_LT(flexion_rmse, 2.0);
  EXPECT_LT(pronation_rmse, 3.0);

  // In motion (10 s): that single sample is the zero, so the angles there are 0 (bar smoothing).
  tp.zero_at_t_s = 10.0;
  const RunResult moving = run(p, tp);
  ASSERT_TRUE(moving.summary.zero_pose_taken);
  EXPECT_GE(moving.summary.zero_pose_t_s, 10.0);
  EXPECT_LT(moving.summary.zero_pose_t_s, 10.02);
}

TEST(Tracker, LeftArmPronationIsAnatomical) {
  sim::SimParams p;
  p.seed = 21;
  p.duration_s = 25.0;
  p.side = ArmSide::left;
  TrackerParams t;
  t.side = ArmSide::left;
  const RunResult r = run(p, t);
  ASSERT_TRUE(r.summary.converged);
  double flexion_rmse = 0.0, pronation_rmse = 0.0;
  angle_rmse(r, r.summary.motion_onset_t_s + 10.0, flexion_rmse, pronation_rmse);
  EXPECT_LT(pronation_rmse, 3.0);
  // The same recording read as a right arm flips the pronation sign only.
  TrackerParams wrong_side;
  wrong_side.side = ArmSide::right;
  const RunResult w = run(p, wrong_side);
  double wf = 0.0, wp = 0.0;
  angle_rmse(w, w.summary.motion_onset_t_s + 10.0, wf, wp);
  EXPECT_NEAR(wf, flexion_rmse, 1e-9);
  EXPECT_GT(wp, 10.0);
}

TEST(Tracker, SixDimensionalHeadingFromTheConstraint) {
  // No magnetometer: the filters' headings are unrelated; delta comes from the joint constraint.
  for (uint64_t seed : {71u, 72u}) {
    SCOPED_TRACE(seed);
    sim::SimParams p;
    p.seed = seed;
    p.duration_s = 30.0;
    p.mag_enabled = false;
    TrackerParams t;
    t.heading = HeadingMode::imu_6d;
    const RunResult r = run(p, t);
    ASSERT_TRUE(r.summary.converged);
    for (const auto& o : r.outputs) {
      expect_no_nan(o);
      ASSERT_TRUE(o.heading_valid);
      ASSERT_TRUE(std::isfinite(o.heading_offset_deg) && std::isfinite(o.heading_rating));
    }
    double flexion_rmse = 0.0, pronation_rmse = 0.0;
    angle_rmse(r, r.summary.converged_t_s + 10.0, flexion_rmse, pronation_rmse);
    EXPECT_LT(flexion_rmse, 2.5);
    EXPECT_LT(pronation_rmse, 5.0);
    // auto on a recording without magnetometers resolves to the same 6d run, bit for bit.
    TrackerParams automatic;
    automatic.heading = HeadingMode::automatic;
    const RunResult a = run(p, automatic);
    ASSERT_EQ(a.outputs.size(), r.outputs.size());
    for (std::size_t i = 0; i < r.outputs.size(); ++i) {
      ASSERT_EQ(a.outputs[i].flexion_deg, r.outputs[i].flexion_deg);
      ASSERT_EQ(a.outputs[i].heading_offset_deg, r.outputs[i].heading_offset_deg);
    }
  }
}

TEST(Tracker, WobblingMountsConvergeThroughTheWindowLowPass) {
  // Soft tissue: each sensor wobbles on its segment (0.5 deg RMS per axis, 8-13 Hz; about a tenth of
  // the gyro power, RING's foam has a fifth). Without the low-pass the fit never converges (residual
  // ratio ~0.2); with it (engaged by the wobble) the angles are within the 6D figures' reach.
  for (uint64_t seed : {1u, 2u, 3u}) {
    SCOPED_TRACE(seed);
    sim::SimParams p;
    p.seed = seed;
    p.duration_s = 40.0;
    p.mag_enabled = false;
    p.soft_tissue.amplitude_deg = 0.5;
    p.soft_tissue.centre_hz = 10.0;
    const RunResult r = run(p);
    ASSERT_TRUE(r.summary.window_low_pass_engaged);
    EXPECT_GT(r.summary.window_high_frequency_share, 0.05);
    EXPECT_LT(r.summary.window_low_pass_engaged_t_s, p.rest_s + 3.0) << "decided within 3 s of motion";
    ASSERT_TRUE(r.summary.converged);
    EXPECT_LT(r.summary.converged_t_s - r.summary.motion_onset_t_s, 12.0);
    for (const auto& o : r.outputs) expect_no_nan(o);
    double flexion_rmse = 0.0, pronation_rmse = 0.0;
    angle_rmse(r, r.summary.converged_t_s + 5.0, flexion_rmse, pronation_rmse);
    EXPECT_LT(flexion_rmse, 2.0);
    EXPECT_LT(pronation_rmse, 2.5);
    TrackerParams off;
    off.window_low_pass_hz = 0.0;
    const RunResult unfiltered = run(p, off);
    EXPECT_FALSE(unfiltered.summary.window_low_pass_engaged);
    EXPECT_FALSE(unfiltered.summary.converged) << "the wobble keeps the unfiltered fit from converging";
  }
  // Rigid mounts (the same seeds) never engage it: the output is the low-pass-off output, bit for bit.
  sim::SimParams rigid;
  rigid.seed = 1;
  rigid.duration_s = 20.0;
  const RunResult with = run(rigid);
  TrackerParams off;
  off.window_low_pass_hz = 0.0;
  const RunResult without = run(rigid, off);
  EXPECT_FALSE(with.summary.window_low_pass_engaged);
  EXPECT_LT(with.summary.window_high_frequency_share, 0.02);
  ASSERT_EQ(with.outputs.size(), without.outputs.size());
  for (std::size_t i = 0; i < with.outputs.size(); ++i) {
    ASSERT_EQ(with.outputs[i].flexion_deg, without.outputs[i].flexion_deg) << i;
    ASSERT_EQ(with.outputs[i].pronation_deg, without.outputs[i].pronation_deg) << i;
  }
}

TEST(Tracker, SixDimensionalAxesWithinTwoDegreesByFiveSecondsAndNeverConfidentlyWrong) {
  // Issue 6: the output axes stay within 2 deg of the truth from 5 s after motion onset, and no
  // tracking row shows an axis more than 2.5 deg off. Seeds 12 and 18 at speed 1 fitted the flexion
  // axis 3-5 deg off for seconds when the window paired each gyro sample with the end of its
  // filter step; seeds 1 and 5 at half speed converged 7 deg off with the raw (biased) gyro rates.
  struct Case {
    uint64_t seed;
    double speed;
  };
  for (const Case c : {Case{12, 1.0}, Case{18, 1.0}, Case{1, 0.5}, Case{5, 0.5}}) {
    SCOPED_TRACE(::testing::Message() << "seed " << c.seed << " speed " << c.speed);
    sim::SimParams p;
    p.seed = c.seed;
    p.duration_s = 25.0;
    p.mag_enabled = false;
    p.motion.speed = c.speed;
    TrackerParams t;
    t.heading = HeadingMode::imu_6d;
    const RunResult r = run(p, t);
    ASSERT_TRUE(r.summary.converged);
    const double settle_s = c.speed < 1.0 ? 10.0 : 5.0;  // half speed: half the excitation per second
    for (const auto& o : r.outputs) {
      const double ef = axis_error_deg(o.flexion_axis_upper, r.true_flexion_axis);
      const double ep = axis_error_deg(o.pronation_axis_fore, r.true_pronation_axis);
      if (o.state == TrackerState::tracking) {
        ASSERT_LT(std::max(ef, ep), 2.5) << "tracking with a wrong axis at t = " << o.t_s;
      }
      if (o.t_s >= r.summary.motion_onset_t_s + settle_s) {
        ASSERT_TRUE(o.axes_valid);
        ASSERT_LT(std::max(ef, ep), 2.0) << "axes not within 2 deg at t = " << o.t_s;
      }
    }
  }
}

TEST(Tracker, NaNSamplesAreSkippedAndCounted) {
  sim::SimParams p;
  p.seed = 31;
  p.duration_s = 25.0;
  sim::ArmSimulator simulator(p);
  auto tracker = std::make_unique<ElbowTracker>();
  sim::SimSample s;
  int k = 0, injected = 0;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  TrackerOutput last;
  std::vector<TrackerOutput> outputs;
  std::vector<double> flex_truth;
  while (simulator.next(s)) {
    PairedSample in = s.imu;
    if (k % 37 == 5) {
      (k % 2 ? in.upper.gyr_rad_s.x() : in.fore.acc_m_s2.z()) = (k % 3 ? nan : inf);
      ++injected;
    }
    last = tracker->tick(in);
    expect_no_nan(last);
    if (k % 37 == 5) {
      EXPECT_EQ(last.hold, HoldReason::bad_sample);
      EXPECT_FALSE(last.angles_valid);
    }
    outputs.push_back(last);
    flex_truth.push_back(s.truth.flexion_true_deg);
    ++k;
  }
  EXPECT_EQ(tracker->summary().skipped_samples, static_cast<uint64_t>(injected));
  ASSERT_TRUE(tracker->summary().converged);
  double sf = 0.0;
  int n = 0;
  for (std::size_t i = 0; i < outputs.size(); ++i) {
    if (!outputs[i].angles_valid || outputs[i].t_s < 15.0) continue;
    sf += std::pow(outputs[i].flexion_deg - flex_truth[i], 2);
    ++n;
  }
  ASSERT_GT(n, 500);
  EXPECT_LT(std::sqrt(sf / n), 2.0);
}

TEST(Tracker, StillnessNeverTracksAndNeverPrintsAngles) {
  sim::SimParams p;
  p.seed = 41;
  p.duration_s = 20.0;
  p.rest_s = 20.0;  // the wearer never moves
  const RunResult r = run(p);
  ASSERT_TRUE(r.summary.zero_pose_taken);
  EXPECT_FALSE(r.summary.converged);
  for (const auto& o : r.outputs) {
    expect_no_nan(o);
    EXPECT_NE(o.state, TrackerState::tracking);
    EXPECT_FALSE(o.angles_valid);
  }
  EXPECT_EQ(r.outputs.back().state, TrackerState::calibrating);
}

TEST(Tracker, RezeroTakesTheNextStillPoseAsZero) {
  sim::SimParams p;
  p.seed = 51;
  p.duration_s = 25.0;
  sim::ArmSimulator simulator(p);
  auto tracker = std::make_unique<ElbowTracker>();
  sim::SimSample s;
  while (simulator.next(s)) tracker->tick(s.imu);
  ASSERT_TRUE(tracker->summary().converged);
  // Hold the last true pose still for 3 s (gravity and field only), after asking for a re-zero.
  tracker->request_rezero();
  const sim::PhysicalState hold = s.truth;
  TrackerOutput o;
  for (int k = 1; k <= 300; ++k) {
    PairedSample still;
    still.t_s = hold.t_s + 0.01 * k;
    for (auto [out, truth] : {std::pair{&still.upper, &hold.upper}, std::pair{&still.fore, &hold.fore}}) {
      out->gyr_rad_s = Vec3::Zero();
      out->acc_m_s2 = truth->orientation.conjugate() * Vec3(0.0, 0.0, kGravity_m_s2);
      out->mag = truth->orientation.conjugate() * p.earth_field_uT;
      out->has_mag = true;
    }
    o = tracker->tick(still);
    expect_no_nan(o);
  }
  ASSERT_TRUE(o.angles_valid);
  EXPECT_NEAR(tracker->summary().zero_pose_t_s, hold.t_s + 1.0, 0.5);
  EXPECT_NEAR(o.flexion_deg, 0.0, 0.5);
  EXPECT_NEAR(o.pronation_deg, 0.0, 0.5);
  EXPECT_NEAR(o.carrying_deg, 0.0, 0.5);
}

TEST(Tracker, AbsurdInputNeverProducesNaN) {
  auto tracker = std::make_unique<ElbowTracker>();
  PairedSample s;
  for (int k = 0; k < 2000; ++k) {
    s.t_s = 0.01 * k;
    const double big = (k % 3 == 0) ? 1e30 : (k % 3 == 1 ? -1e-300 : 1e6);
    s.upper.gyr_rad_s = Vec3(big, -big, 0.5 * big);
    s.upper.acc_m_s2 = Vec3(0.0, 0.0, 0.0);  // free fall / zero vector
    s.fore.gyr_rad_s = Vec3(0.0, big, 0.0);
    s.fore.acc_m_s2 = Vec3(big, big, big);
    expect_no_nan(tracker->tick(s));
  }
}

void expect_ticks_do_not_allocate(const TrackerParams& params) {
  sim::SimParams p;
  p.seed = 61;
  p.duration_s = 25.0;
  sim::ArmSimulator simulator(p);
  std::vector<PairedSample> samples;
  sim::SimSample s;
  while (simulator.next(s)) samples.push_back(s.imu);
  auto tracker = std::make_unique<ElbowTracker>(params);
  samples[700].upper.gyr_rad_s.x() = std::numeric_limits<double>::quiet_NaN();
  const test::AllocationCounter allocations;
  for (const auto& sample : samples) tracker->tick(sample);
  tracker->request_rezero();
  for (int k = 0; k < 100; ++k) tracker->tick(samples.back());
  EXPECT_EQ(allocations.count(), 0u) << "heap allocations on the tick path";
  EXPECT_TRUE(tracker->summary().converged);  // the ticks did real work
  EXPECT_TRUE(tracker->summary().magnetometer_handover);  // auto's start phase and its hand-over too
}

TEST(Tracker, TickDoesNotAllocate) { expect_ticks_do_not_allocate(TrackerParams{}); }

TEST(Tracker, TickDoesNotAllocateWithTheSoftTissueLowPass) {
  TrackerParams params;
  params.window_wobble_share = 0.0;  // engaged from the start, on both windows, through the hand-over
  expect_ticks_do_not_allocate(params);
}

// auto (9D recordings, the start phase estimates delta from the joint): on seeds 5 and 10 delta is
// not rated during the first 4-5 s of motion, after the estimator has converged. The flexion sign
// used to wait for 1 s of rated samples from then on (first angle 6.01 s and 5.28 s after onset);
// now it takes every tick since the motion started, turned by the delta rated at the decision
// (5.02 s, 4.29 s). On seed 2 the estimator's hold ran after the moving samples sufficed (2.85 s);
// now it runs meanwhile (2.36 s). The sign must still be right: flexion within 3 deg RMS.
TEST(Tracker, TheFirstAngleWaitsNeitherForRatedSignSamplesNorForAHoldAfterTheMotionSuffices) {
  struct Case {
    uint64_t seed;
    double first_angle_after_onset_max_s;
  };
  for (const Case c : {Case{2, 2.6}, Case{5, 5.5}, Case{10, 4.8}}) {
    SCOPED_TRACE(c.seed);
    sim::SimParams p;
    p.seed = c.seed;
    p.duration_s = 14.0;
    const RunResult r = run(p);
    ASSERT_TRUE(r.summary.converged);
    EXPECT_LT(r.summary.converged_t_s - r.summary.motion_onset_t_s, c.first_angle_after_onset_max_s);
    double sf = 0.0;
    int n = 0;
    for (std::size_t i = 0; i < r.outputs.size(); ++i) {
      if (!r.outputs[i].angles_valid) continue;
      const double ef = r.outputs[i].flexion_deg - r.truth[i].flexion_true_deg;
      sf += ef * ef;
      ++n;
    }
    ASSERT_GT(n, 500);
    EXPECT_LT(std::sqrt(sf / n), 3.0) << "the flexion sign";
  }
}

// A rig recording of ../shared/data/rig (columns t, gyr1_*, acc1_*, gyr2_*, acc2_*, then the truth):
// its samples, or none when the file is absent. A short row fails the test.
std::vector<PairedSample> read_rig_recording(const std::string& path) {
  std::vector<PairedSample> samples;
  std::ifstream in(path);
  std::string line;
  int line_number = 0;
  while (std::getline(in, line)) {
    ++line_number;
    if (line.empty() || line[0] == '#' || line[0] == 't') continue;  // comments, header
    std::stringstream ss(line);
    std::string field;
    double v[13];
    for (double& x : v) {
      if (!std::getline(ss, field, ',')) {
        ADD_FAILURE() << path << ":" << line_number << ": fewer than 13 columns";
        return {};
      }
      x = std::strtod(field.c_str(), nullptr);
    }
    PairedSample p;
    p.t_s = v[0];
    p.upper.gyr_rad_s = Vec3(v[1], v[2], v[3]);
    p.upper.acc_m_s2 = Vec3(v[4], v[5], v[6]);
    p.fore.gyr_rad_s = Vec3(v[7], v[8], v[9]);
    p.fore.acc_m_s2 = Vec3(v[10], v[11], v[12]);
    samples.push_back(p);
  }
  return samples;
}

// OpenAXES circle-150 (../shared/data/rig, docs/real-rigs.md): a 0.41 s rest, shorter than the 0.5 s
// hold, then the robot turns the whole arm with the hinge still; its joint-still zero is at 0.49 s.
// With a constant gyro bias of 1.5-2.5 deg/s per axis added (another per IMU), the filters' R(1<-2)
// drifts at 4.4 deg/s; the joint detector allows that drift against the bias of the short rest and
// takes the zero at the same time (before, only after all motion, at 31.9 s).
TEST(Tracker, JointStillZeroPoseWithBiasedGyrosOnARealRig) {
  const std::string path = std::string(ELBOWCAL_SHARED_DATA_DIR) + "/rig/openaxes_circle-150.csv";
  const std::vector<PairedSample> samples = read_rig_recording(path);
  if (samples.empty()) GTEST_SKIP() << "no " << path;
  ASSERT_EQ(samples.size(), 4282U);
  TrackerParams params;
  params.sample_rate_hz = 125.0;
  const Vec3 bias_upper = Vec3(2.0, -1.5, 2.5) * kRadPerDeg;
  const Vec3 bias_fore = Vec3(-2.5, -2.0, 1.5) * kRadPerDeg;
  for (bool biased : {false, true}) {
    auto tracker = std::make_unique<ElbowTracker>(params);
    for (PairedSample p : samples) {
      if (biased) {
        p.upper.gyr_rad_s += bias_upper;
        p.fore.gyr_rad_s += bias_fore;
      }
      tracker->tick(p);
    }
    const TrackerSummary& s = tracker->summary();
    ASSERT_TRUE(s.zero_pose_taken) << "biased " << biased;
    EXPECT_TRUE(s.zero_pose_joint_still) << "biased " << biased;
    EXPECT_GT(s.zero_pose_t_s, 0.45) << "biased " << biased;
    EXPECT_LT(s.zero_pose_t_s, 0.55) << "biased " << biased;
    EXPECT_TRUE(s.motion_started) << "biased " << biased;
  }
}

// RING rigid s2s4 (docs/real-rigs.md): a rigid 2-DoF joint whose first hinge has ~3 deg of play,
// which no motion removes from the fit's residual (ratio ~0.1 against ~0.015 on s3s5). The formal
// std-devs grow with that residual and stayed above the 0.79 deg gate all 63 s: no angle at all.
// On rigid mounts the gate widens with the misfit (converged_std_misfit_ratio): it converges, with
// the axes within 4 deg of the optical fit's (the .ref.json's axis1_imu_est, axis2_imu_est). The
// same joint on foam (nonrigid s2s4: 27% of the gyro power above 5.5 Hz) keeps the strict gate:
// widened, it gave 4 confident rows 15-20 deg off, the foam's overshoot in fast flexions.
TEST(Tracker, AJointWithPlayConvergesOnRigidMountsButNotOnWobblingOnes) {
  const std::string dir = std::string(ELBOWCAL_SHARED_DATA_DIR) + "/rig/";
  const std::vector<PairedSample> rigid = read_rig_recording(dir + "ring_t1_rigid_s2s4_6d.csv");
  const std::vector<PairedSample> foam = read_rig_recording(dir + "ring_t1_nonrigid_s2s4_6d.csv");
  if (rigid.empty() || foam.empty()) GTEST_SKIP() << "no RING s2s4 recordings in " << dir;
  TrackerParams params;
  params.sample_rate_hz = 40.0;

  auto tracker = std::make_unique<ElbowTracker>(params);
  int tracking_rows = 0;
  for (const PairedSample& p : rigid) tracking_rows += tracker->tick(p).state == TrackerState::tracking;
  EXPECT_TRUE(tracker->summary().converged);
  EXPECT_GT(tracking_rows, static_cast<int>(rigid.size()) / 2);
  EXPECT_LT(axis_error_deg(tracker->axis_estimator().flexion_axis(), Vec3(0.999995, -0.002697, 0.00132).normalized()), 4.0);
  EXPECT_LT(axis_error_deg(tracker->axis_estimator().pronation_axis(), Vec3(-0.018875, 0.999623, -0.019917).normalized()),
            4.0);
  EXPECT_GT(tracker->axis_estimator().residual_ratio(), 0.05);  // the misfit that widened the gate

  tracker = std::make_unique<ElbowTracker>(params);
  for (const PairedSample& p : foam) tracker->tick(p);
  EXPECT_TRUE(tracker->summary().window_low_pass_engaged);
  EXPECT_GT(tracker->summary().window_high_frequency_share, params.window_wobble_share);
  EXPECT_FALSE(tracker->summary().converged);
}

}  // namespace
}  // namespace elbowcal
