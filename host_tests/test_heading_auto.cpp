// Issue 6, auto mode: the HeadingMonitor on synthetic kinematics (recovers delta, holds it when
// unobservable, ignores bad input) and the tracker on the simulator (switches to the constraint
// during a field disturbance at the forearm and back afterwards; identical to 9d in a clean field).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <vector>

#include "elbowcal/heading_monitor.hpp"
#include "elbowcal/sim/arm_simulator.hpp"
#include "elbowcal/tracker.hpp"

namespace elbowcal {
namespace {

Quat about(const Vec3& axis, double angle_rad) { return Quat(Eigen::AngleAxisd(angle_rad, axis.normalized())); }

/// Two-DoF kinematics with both axes excited and the upper arm swinging: orientations and rates.
struct Kinematics {
  Vec3 flexion_axis = Vec3(0.3, 0.9, 0.2).normalized();     // in IMU1
  Vec3 pronation_axis = Vec3(-0.2, 0.4, 0.9).normalized();  // in IMU2
  Quat mount = about(Vec3(1, 2, 3), 0.7);                    // IMU2 relative to IMU1 at zero angles
  Quat upper(double t) const { return about(Vec3(0.2, 0.3, 1), 0.6 * std::sin(0.7 * t)) * about(Vec3(1, 0, 0), 0.3 * std::sin(0.4 * t)); }
  double flexion(double t) const { return 0.8 + 0.7 * std::sin(2.0 * M_PI * 0.9 * t); }
  double pronation(double t) const { return 0.5 * std::sin(2.0 * M_PI * 0.6 * t + 1.0); }
  Quat fore(double t) const { return upper(t) * about(flexion_axis, flexion(t)) * mount * about(pronation_axis, pronation(t)); }
  /// Body rate from two orientations dt apart [rad/s].
  static Vec3 rate(const Quat& q0, const Quat& q1, double dt) {
    const Eigen::AngleAxisd d(q0.conjugate() * q1);
    return d.axis() * d.angle() / dt;
  }
};

TEST(HeadingMonitor, RecoversAConstantOffsetAndHoldsItAtRest) {
  const Kinematics k;
  const double dt = 0.01;
  const double true_delta = 12.0 * kRadPerDeg;  // the forearm filter's frame is off by -delta
  const Quat frame_error = about(Vec3::UnitZ(), -true_delta);
  HeadingMonitor monitor;
  for (int i = 0; i < 1000; ++i) {
    const double t = i * dt;
    const Vec3 w1 = Kinematics::rate(k.upper(t), k.upper(t + dt), dt);
    const Vec3 w2 = Kinematics::rate(k.fore(t), k.fore(t + dt), dt);
    const Quat q2 = frame_error * k.fore(t + 0.5 * dt);
    monitor.update(w1, w2, k.upper(t + 0.5 * dt), q2, k.flexion_axis, k.pronation_axis, true);
    ASSERT_TRUE(std::isfinite(monitor.delta_rad()));
  }
  EXPECT_TRUE(monitor.observable());
  EXPECT_GT(monitor.rating(), 0.5);
  EXPECT_NEAR(monitor.delta_rad() * kDegPerRad, 12.0, 0.2);

  // Rest: no relative motion carries information; delta is held and the rating says so.
  const double held = monitor.delta_rad();
  const Quat q1 = k.upper(10.0);
  const Quat q2 = frame_error * about(Vec3::UnitZ(), 0.2) * k.fore(10.0);  // a heading change it cannot see
  for (int i = 0; i < 500; ++i) monitor.update(Vec3::Zero(), Vec3::Zero(), q1, q2, k.flexion_axis, k.pronation_axis, true);
  EXPECT_FALSE(monitor.observable());
  EXPECT_EQ(monitor.rating(), 0.0);
  EXPECT_NEAR(monitor.delta_rad(), held, 1e-9);  // the decaying sums keep their ratio
}

TEST(HeadingMonitor, FollowsAStepInOneSensorsHeading) {
  const Kinematics k;
  const double dt = 0.01;
  HeadingMonitor monitor;
  double delta_deg = 0.0;
  for (int i = 0; i < 1500; ++i) {
    const double t = i * dt;
    delta_deg = t < 5.0 ? 0.0 : 25.0;
    const Vec3 w1 = Kinematics::rate(k.upper(t), k.upper(t + dt), dt);
    const Vec3 w2 = Kinematics::rate(k.fore(t), k.fore(t + dt), dt);
    const Quat q2 = about(Vec3::UnitZ(), -delta_deg * kRadPerDeg) * k.fore(t + 0.5 * dt);
    monitor.update(w1, w2, k.upper(t + 0.5 * dt), q2, k.flexion_axis, k.pronation_axis, true);
    if (i == 499) {
      EXPECT_NEAR(monitor.delta_rad() * kDegPerRad, 0.0, 0.2);
    }
  }
  EXPECT_NEAR(monitor.delta_rad() * kDegPerRad, 25.0, 0.3);
}

TEST(HeadingMonitor, IgnoresNonFiniteInputAndUntrustedAxes) {
  const Kinematics k;
  HeadingMonitor monitor;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const Vec3 w(0.5, -0.2, 0.8);
  monitor.update(Vec3(nan, 0, 0), w, k.upper(0), k.fore(0), k.flexion_axis, k.pronation_axis, true);
  monitor.update(w, w, Quat(nan, 0, 0, 0), k.fore(0), k.flexion_axis, k.pronation_axis, true);
  monitor.update(w, w, k.upper(0), k.fore(0), Vec3(0, 0, 0), k.pronation_axis, true);
  monitor.update_reference(nan);
  EXPECT_EQ(monitor.state().samples, 0u);
  EXPECT_EQ(monitor.delta_rad(), 0.0);
  EXPECT_EQ(monitor.source(), HeadingSource::magnetometer);
  // Untrusted axes (estimator not converged): nothing is averaged.
  for (int i = 0; i < 100; ++i) monitor.update(w, w, k.upper(0), k.fore(0), k.flexion_axis, k.pronation_axis, false);
  EXPECT_EQ(monitor.state().samples, 0u);
  EXPECT_FALSE(monitor.observable());
}

TEST(HeadingMonitor, APermanentStepEndsTheConstraintEpisodeAfterTheTimeout) {
  // The mag-minus-gyro relation steps by 10 deg and never returns (e.g. a new local field): the
  // constraint takes over at once, and after max_constraint_s the magnetometers take back with the
  // reference re-anchored, so the window does not stay paused for good.
  const Kinematics k;
  const double dt = 0.01;
  HeadingMonitor monitor;
  double switched_at_s = -1.0, back_at_s = -1.0;
  for (int i = 0; i < 9000; ++i) {
    const double t = i * dt;
    monitor.update_reference(t < 10.0 ? 0.0 : 10.0 * kRadPerDeg);
    const Vec3 w1 = Kinematics::rate(k.upper(t), k.upper(t + dt), dt);
    const Vec3 w2 = Kinematics::rate(k.fore(t), k.fore(t + dt), dt);
    monitor.update(w1, w2, k.upper(t + 0.5 * dt), k.fore(t + 0.5 * dt), k.flexion_axis, k.pronation_axis, true);
    if (switched_at_s < 0.0 && monitor.source() == HeadingSource::constraint) switched_at_s = t;
    if (switched_at_s >= 0.0 && back_at_s < 0.0 && monitor.source() == HeadingSource::magnetometer) back_at_s = t;
  }
  EXPECT_NEAR(switched_at_s, 10.0, 0.05);
  EXPECT_NEAR(back_at_s, 10.0 + monitor.params().max_constraint_s, 0.05);
  EXPECT_EQ(monitor.state().timeouts, 1u);
  EXPECT_EQ(monitor.state().switches, 2u);  // and no new episode: the step is the new reference
  EXPECT_EQ(monitor.source(), HeadingSource::magnetometer);
}

TEST(HeadingMonitor, ARestartedReferenceWarmsUpAgainAndAnchorsOnTheNewLevel) {
  // The tracker's start phase restarts the reference while the magnetometers disagree with the
  // constraint: the level inside a disturbance must not become the reference, and no switch may
  // come before a fresh warm-up.
  const Kinematics k;
  const double dt = 0.01;
  const auto tick = [&](HeadingMonitor& m, double t, double h_deg) {
    m.update_reference(h_deg * kRadPerDeg);
    const Vec3 w1 = Kinematics::rate(k.upper(t), k.upper(t + dt), dt);
    const Vec3 w2 = Kinematics::rate(k.fore(t), k.fore(t + dt), dt);
    m.update(w1, w2, k.upper(t + 0.5 * dt), k.fore(t + 0.5 * dt), k.flexion_axis, k.pronation_axis, true);
  };
  HeadingMonitor monitor;
  for (int i = 0; i < 800; ++i) tick(monitor, i * dt, 30.0);  // anchored at 30 deg ("inside a disturbance")
  EXPECT_EQ(monitor.source(), HeadingSource::magnetometer);
  monitor.restart_reference();
  EXPECT_EQ(monitor.state().reference_ticks, 0u);
  EXPECT_FALSE(monitor.state().reference_started);
  // The field clears to 0 deg: after the restart that is the reference, not a 30 deg disagreement.
  for (int i = 800; i < 2000; ++i) {
    tick(monitor, i * dt, 0.0);
    ASSERT_EQ(monitor.source(), HeadingSource::magnetometer) << i;
  }
  EXPECT_NEAR(monitor.state().reference_level_rad * kDegPerRad, 0.0, 1e-6);
  // Without the restart the same history switches at once (this test can fail).
  HeadingMonitor kept;
  for (int i = 0; i < 800; ++i) tick(kept, i * dt, 30.0);
  bool switched = false;
  for (int i = 800; i < 1000 && !switched; ++i) {
    tick(kept, i * dt, 0.0);
    switched = kept.source() == HeadingSource::constraint;
  }
  EXPECT_TRUE(switched);
}

struct AutoRun {
  std::vector<TrackerOutput> outputs;
  std::vector<sim::PhysicalState> truth;
  TrackerSummary summary;
};

AutoRun run(const sim::SimParams& p, HeadingMode mode) {
  sim::ArmSimulator simulator(p);
  EXPECT_TRUE(simulator.valid());
  TrackerParams t;
  t.heading = mode;
  auto tracker = std::make_unique<ElbowTracker>(t);
  AutoRun r;
  sim::SimSample s;
  while (simulator.next(s)) {
    r.outputs.push_back(tracker->tick(s.imu));
    r.truth.push_back(s.truth);
  }
  r.summary = tracker->summary();
  return r;
}

void rmse_from(const AutoRun& r, double from_s, double& flexion, double& pronation) {
  double sf = 0.0, sp = 0.0;
  int n = 0;
  for (std::size_t i = 0; i < r.outputs.size(); ++i) {
    const TrackerOutput& o = r.outputs[i];
    if (o.t_s < from_s) continue;
    EXPECT_TRUE(o.angles_valid) << o.t_s;
    if (!o.angles_valid) continue;
    sf += std::pow(o.flexion_deg - r.truth[i].flexion_true_deg, 2);
    sp += std::pow(o.pronation_deg - r.truth[i].pronation_true_deg, 2);
    ++n;
  }
  flexion = n ? std::sqrt(sf / n) : 1e9;
  pronation = n ? std::sqrt(sp / n) : 1e9;
}

sim::SimParams disturbed(uint64_t seed) {
  sim::SimParams p;
  p.seed = seed;
  p.duration_s = 60.0;
  p.mag_disturbances[0].sensor = sim::Sensor::fore;
  p.mag_disturbances[0].start_s = 15.0;
  p.mag_disturbances[0].duration_s = 8.0;
  p.mag_disturbances[0].angle_deg = 40.0;
  p.mag_disturbance_count = 1;
  return p;
}

TEST(HeadingAuto, SwitchesToTheConstraintDuringADisturbanceAndBackAfterwards) {
  for (uint64_t seed : {3u, 8u}) {
    SCOPED_TRACE(seed);
    const sim::SimParams p = disturbed(seed);
    const AutoRun a = run(p, HeadingMode::automatic);
    ASSERT_TRUE(a.summary.converged);
    // The start phase (6d) hands over to the magnetometers in the clean field before the disturbance.
    ASSERT_TRUE(a.summary.magnetometer_handover);
    ASSERT_LT(a.summary.magnetometer_handover_t_s, 15.0);
    double first_constraint_s = -1.0, last_constraint_s = -1.0;
    for (const TrackerOutput& o : a.outputs) {
      ASSERT_TRUE(std::isfinite(o.heading_offset_deg) && std::isfinite(o.heading_rating));
      ASSERT_TRUE(!o.angles_valid || (std::isfinite(o.flexion_deg) && std::isfinite(o.pronation_deg)));
      if (o.t_s <= a.summary.magnetometer_handover_t_s) continue;
      if (o.heading_source == HeadingSource::constraint) {
        if (first_constraint_s < 0.0) first_constraint_s = o.t_s;
        last_constraint_s = o.t_s;
        EXPECT_EQ(o.hold, HoldReason::field_disturbed);
      }
    }
    // Nothing before the disturbance; the switch within 3 s of its onset; back to the magnetometer
    // once the forearm filter has recovered (its heading converges back over ~10 s), well before the end.
    EXPECT_GT(first_constraint_s, 15.0);
    EXPECT_LT(first_constraint_s, 18.0);
    EXPECT_GT(last_constraint_s, 23.0);
    EXPECT_LT(last_constraint_s, 55.0);
    EXPECT_EQ(a.outputs.back().heading_source, HeadingSource::magnetometer);
    EXPECT_GE(a.summary.heading_source_switches, 2u);

    double af = 0.0, ap = 0.0, nf = 0.0, np = 0.0;
    rmse_from(a, a.summary.motion_onset_t_s + 10.0, af, ap);
    const AutoRun nine = run(p, HeadingMode::mag_9d);
    rmse_from(nine, nine.summary.motion_onset_t_s + 10.0, nf, np);
    EXPECT_LT(af, 2.0);
    EXPECT_LT(ap, 2.5);
    EXPECT_GT(np, ap + 1.0) << "the disturbance should hurt 9d; otherwise this test shows nothing";
  }
}

TEST(HeadingAuto, ADisturbanceThatBeginsAtTheHandOverIsCaught) {
  // The field starts to turn 0.3 s before the hand-over would come: too little for the agreement to
  // fail, so the hand-over happens inside the onset. The monitor must catch it from the first 9d tick
  // (armed baseline, the 6d axes trusted until the 9d window re-converges), not 2.5 s later.
  for (uint64_t seed : {1u, 4u}) {
    SCOPED_TRACE(seed);
    sim::SimParams clean;
    clean.seed = seed;
    clean.duration_s = 60.0;
    const AutoRun c = run(clean, HeadingMode::automatic);
    ASSERT_TRUE(c.summary.magnetometer_handover);
    sim::SimParams p = disturbed(seed);
    p.mag_disturbances[0].start_s = c.summary.magnetometer_handover_t_s - 0.3;
    const AutoRun a = run(p, HeadingMode::automatic);
    ASSERT_TRUE(a.summary.magnetometer_handover);
    EXPECT_NEAR(a.summary.magnetometer_handover_t_s, c.summary.magnetometer_handover_t_s, 0.05);
    double first_constraint_s = -1.0;
    for (const TrackerOutput& o : a.outputs) {
      if (o.t_s > a.summary.magnetometer_handover_t_s && o.heading_source == HeadingSource::constraint) {
        first_constraint_s = o.t_s;
        break;
      }
    }
    ASSERT_GT(first_constraint_s, 0.0);
    EXPECT_LT(first_constraint_s, p.mag_disturbances[0].start_s + 2.5);
    double af = 0.0, ap = 0.0;
    rmse_from(a, a.summary.motion_onset_t_s + 10.0, af, ap);
    EXPECT_LT(af, 1.5);
    EXPECT_LT(ap, 2.0);
  }
}

TEST(HeadingAuto, StartsAsSixDimensionalAndHandsOverInACleanField) {
  sim::SimParams p;
  p.seed = 5;
  p.duration_s = 40.0;
  const AutoRun a = run(p, HeadingMode::automatic);
  const AutoRun six = run(p, HeadingMode::imu_6d);
  const AutoRun nine = run(p, HeadingMode::mag_9d);
  ASSERT_EQ(a.outputs.size(), six.outputs.size());
  ASSERT_TRUE(a.summary.converged);
  ASSERT_TRUE(a.summary.magnetometer_handover);
  // Hands over once the magnetometers have agreed with delta for handover_agree_s after convergence.
  EXPECT_GE(a.summary.magnetometer_handover_t_s, a.summary.converged_t_s + TrackerParams{}.handover_agree_s);
  EXPECT_LT(a.summary.magnetometer_handover_t_s, a.summary.converged_t_s + 10.0);
  EXPECT_EQ(a.summary.heading_source_switches, 0u);
  std::size_t start_ticks = 0;
  for (std::size_t i = 0; i < a.outputs.size(); ++i) {
    const TrackerOutput& o = a.outputs[i];
    if (o.t_s <= a.summary.magnetometer_handover_t_s) {
      // Until the hand-over, auto is 6d bit for bit (the 6D reference filters are 6d's filters).
      ++start_ticks;
      ASSERT_EQ(o.flexion_deg, six.outputs[i].flexion_deg) << i;
      ASSERT_EQ(o.pronation_deg, six.outputs[i].pronation_deg) << i;
      ASSERT_EQ(o.heading_offset_deg, six.outputs[i].heading_offset_deg) << i;
      ASSERT_EQ(o.heading_source, HeadingSource::constraint) << i;
    } else {
      ASSERT_EQ(o.heading_source, HeadingSource::magnetometer) << i;
      ASSERT_TRUE(o.angles_valid) << i;  // no gap at the hand-over
    }
  }
  EXPECT_EQ(a.summary.constraint_heading_ticks, start_ticks);
  double af = 0.0, ap = 0.0, nf = 0.0, np = 0.0;
  rmse_from(a, a.summary.motion_onset_t_s + 10.0, af, ap);
  rmse_from(nine, nine.summary.motion_onset_t_s + 10.0, nf, np);
  EXPECT_LT(af, nf + 0.3);
  EXPECT_LT(ap, np + 0.3);
}

TEST(HeadingAuto, AFieldDisturbedAtTheZeroPoseDoesNotReachTheAngles) {
  // 40 deg at the forearm from 0 s for 10 s: through the zero pose and the first seconds of motion.
  // 9d takes its zero pose and its first axes in the disturbed frame; auto starts on the constraint
  // and hands over only once the 9d filters agree with it again.
  for (uint64_t seed : {2u, 5u}) {
    SCOPED_TRACE(seed);
    sim::SimParams p = disturbed(seed);
    p.mag_disturbances[0].start_s = 0.0;
    p.mag_disturbances[0].duration_s = 10.0;
    const AutoRun a = run(p, HeadingMode::automatic);
    const AutoRun nine = run(p, HeadingMode::mag_9d);
    ASSERT_TRUE(a.summary.converged);
    if (a.summary.magnetometer_handover) {
      EXPECT_GT(a.summary.magnetometer_handover_t_s, 20.0);
    }
    double af = 0.0, ap = 0.0, nf = 0.0, np = 0.0;
    rmse_from(a, a.summary.motion_onset_t_s + 10.0, af, ap);
    EXPECT_LT(af, 1.5);
    EXPECT_LT(ap, 2.0);
    if (nine.summary.converged) {
      rmse_from(nine, std::max(nine.summary.motion_onset_t_s + 10.0, nine.summary.converged_t_s), nf, np);
      EXPECT_GT(np, ap + 5.0) << "the disturbance should hurt 9d; otherwise this test shows nothing";
    }
  }
}

}  // namespace
}  // namespace elbowcal
