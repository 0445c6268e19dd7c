// JointAxisEstimator, heading mode (issue 6): R(1<-2) = R1^T Rz(delta) R2 with delta estimated
// with the axes. 5-parameter derivatives against finite differences, recovery of delta from a large
// start-up offset and after a step change, holding delta while it is unobservable (flexion axis
// vertical, rest), no NaN.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <memory>
#include <algorithm>
#include <random>
#include <vector>

#include "elbowcal/joint_axis_estimator.hpp"
#include "test_joint_axis_estimator_synth.hpp"
#include "test_portable_inputs.hpp"

namespace {

using namespace elbowcal;
using axis_synth::axis_error_deg;
using Estimator = JointAxisEstimator<500>;

JointAxisEstimatorParams heading_params() {
  JointAxisEstimatorParams p;
  p.heading_mode = AxisHeadingMode::estimated;
  return p;
}

double angle_diff_deg(double a_rad, double b_rad) {
  return std::abs(std::remainder(a_rad - b_rad, 2.0 * kPi)) * kDegPerRad;
}

template <class Est>
void feed(Est& est, axis_synth::Arm& arm, double seconds, bool& any_nan) {
  const long n = std::lround(seconds * arm.config().rate_hz);
  for (long k = 0; k < n; ++k) {
    const auto s = arm.next();
    est.push(s.gyr_upper_rad_s, s.gyr_fore_rad_s, s.q_upper, s.q_fore);
    est.step();
    any_nan = any_nan || !est.flexion_axis().allFinite() || !est.pronation_axis().allFinite() ||
              !std::isfinite(est.heading_offset_rad()) || !std::isfinite(est.heading_rating()) ||
              !std::isfinite(est.rms_residual_rad_s());
  }
}

TEST(JointAxisEstimatorHeading, GradientMatchesCentralDifferences) {
  for (uint64_t seed : {1u, 2u, 3u}) {
    axis_synth::Config cfg;
    cfg.seed = seed;
    cfg.rest_s = 0.0;
    cfg.heading_offset_rad = 0.4;
    axis_synth::Arm arm(cfg);
    auto est = std::make_unique<Estimator>(heading_params());
    for (int k = 0; k < 500; ++k) {
      const auto s = arm.next();
      est->push(s.gyr_upper_rad_s, s.gyr_fore_rad_s, s.q_upper, s.q_fore);
    }
    std::mt19937_64 rng(seed);
    test::Normal g(0.0, 1.0);
    for (int trial = 0; trial < 4; ++trial) {
      const Vec3 a = elbowcal::test::draw3(g, rng).normalized();
      const Vec3 b = elbowcal::test::draw3(g, rng).normalized();
      const double d = 3.0 * g(rng);
      const auto ev = est->evaluate(a, b, d);
      ASSERT_EQ(ev.degenerate_samples, 0);
      const double h = 1e-3;
      Vec5 fd;
      for (int i = 0; i < 5; ++i) {
        Eigen::Vector2d u = Eigen::Vector2d::Zero();
        u[i % 2] = h;
        double plus = 0.0;
        double minus = 0.0;
        if (i < 2) {
          plus = est->evaluate(axis_detail::retract(a, ev.flexion_tangent, u), b, d).cost;
          minus = est->evaluate(axis_detail::retract(a, ev.flexion_tangent, -u), b, d).cost;
        } else if (i < 4) {
          plus = est->evaluate(a, axis_detail::retract(b, ev.pronation_tangent, u), d).cost;
          minus = est->evaluate(a, axis_detail::retract(b, ev.pronation_tangent, -u), d).cost;
        } else {
          plus = est->evaluate(a, b, d + h).cost;
          minus = est->evaluate(a, b, d - h).cost;
        }
        fd[i] = (plus - minus) / (2.0 * h);
      }
      const double scale = std::max(ev.gradient.norm(), 1e-3 * ev.cost);
      EXPECT_LT((fd - ev.gradient).norm(), 1e-3 * scale)
          << "seed " << seed << "\nanalytic " << ev.gradient.transpose() << "\nfd " << fd.transpose();
    }
  }
}

TEST(JointAxisEstimatorHeading, SameCostAsFixedModeWhenDeltaMatches) {
  // Fixed mode on data with heading error x must equal heading mode at delta = -x.
  axis_synth::Config cfg;
  cfg.seed = 9;
  cfg.rest_s = 0.0;
  axis_synth::Arm arm_fixed(cfg);
  cfg.heading_offset_rad = 0.7;
  axis_synth::Arm arm_head(cfg);
  auto fixed = std::make_unique<Estimator>();
  auto head = std::make_unique<Estimator>(heading_params());
  for (int k = 0; k < 500; ++k) {
    const auto s1 = arm_fixed.next();
    fixed->push(s1.gyr_upper_rad_s, s1.gyr_fore_rad_s, s1.q_upper, s1.q_fore);
    const auto s2 = arm_head.next();
    head->push(s2.gyr_upper_rad_s, s2.gyr_fore_rad_s, s2.q_upper, s2.q_fore);
  }
  const Vec3 a = Vec3(0.3, 0.5, -0.8).normalized();
  const Vec3 b = Vec3(-0.6, 0.2, 0.4).normalized();
  const double c_fixed = fixed->evaluate(a, b).cost;
  const double c_head = head->evaluate(a, b, -0.7).cost;
  EXPECT_NEAR(c_head, c_fixed, 1e-4 * c_fixed);
}

TEST(JointAxisEstimatorHeading, RecoversLargeOffsetAtStartUpAndAfterAStep) {
  for (uint64_t seed : {11u, 12u, 13u, 14u}) {
    axis_synth::Config cfg;
    cfg.seed = seed;
    cfg.heading_offset_rad = (seed % 2 == 0 ? 150.0 : -70.0) * kRadPerDeg;  // includes the pi ambiguity
    cfg.heading_step_time_s = cfg.rest_s + 15.0;
    cfg.heading_step_rad = cfg.heading_offset_rad + 40.0 * kRadPerDeg;
    axis_synth::Arm arm(cfg);
    auto est = std::make_unique<Estimator>(heading_params());
    bool any_nan = false;
    feed(*est, arm, cfg.rest_s + 10.0, any_nan);
    const double t1 = cfg.rest_s + 10.0;
    EXPECT_LT(axis_error_deg(est->flexion_axis(), arm.flexion_axis()), 2.0) << "seed " << seed;
    EXPECT_LT(axis_error_deg(est->pronation_axis(), arm.pronation_axis()), 2.0) << "seed " << seed;
    EXPECT_LT(angle_diff_deg(est->heading_offset_rad(), -arm.heading_error_rad(t1)), 2.0) << "seed " << seed;
    EXPECT_TRUE(est->heading_observable());
    EXPECT_GT(est->heading_rating(), 0.5);
    // Step of 40 deg at 15 s: recovered within 10 s (window 5 s + low pass 1 s; the converged axes'
    // prior resists the step's first, inconsistent windows, which costs seed 13 about 2 s more).
    feed(*est, arm, 5.0 + 10.0, any_nan);
    const double t2 = cfg.rest_s + 25.0;
    EXPECT_LT(angle_diff_deg(est->heading_offset_rad(), -arm.heading_error_rad(t2)), 2.0) << "seed " << seed;
    EXPECT_LT(axis_error_deg(est->flexion_axis(), arm.flexion_axis()), 2.0) << "seed " << seed;
    EXPECT_LT(axis_error_deg(est->pronation_axis(), arm.pronation_axis()), 2.0) << "seed " << seed;
    EXPECT_FALSE(any_nan);
    std::printf("seed %llu: delta %.2f deg (truth %.2f), axes %.2f / %.2f deg, rating %.2f, std %.3f deg\n",
                static_cast<unsigned long long>(seed), est->heading_offset_rad() * kDegPerRad,
                -arm.heading_error_rad(t2) * kDegPerRad, axis_error_deg(est->flexion_axis(), arm.flexion_axis()),
                axis_error_deg(est->pronation_axis(), arm.pronation_axis()), est->heading_rating(),
                est->heading_std_deg());
  }
}

/// Steps until the multi-start search is over (-1: not within `max_ticks`), stepping on `arm`.
template <class Est>
long search_steps(Est& est, axis_synth::Arm& arm, long max_ticks) {
  for (long k = 0; k < max_ticks; ++k) {
    const auto s = arm.next();
    est.push(s.gyr_upper_rad_s, s.gyr_fore_rad_s, s.q_upper, s.q_fore);
    est.step();
    if (est.has_estimate() && !est.searching()) return static_cast<long>(est.steps_total());
  }
  return -1;
}

TEST(JointAxisEstimatorHeading, SearchPruningEndsTheSearchSoonerOnTheSameAxes) {
  // 18 starts (9 pairs x 2 headings), 12 steps each: 216 steps without pruning; keeping the best
  // third after every 4 steps: 18 x 4 + 6 x 4 + 2 x 4 = 104. Both then find the same axes.
  for (uint64_t seed : {1u, 2u, 3u, 4u}) {
    axis_synth::Config cfg;
    cfg.seed = seed;
    cfg.heading_offset_rad = 40.0 * kRadPerDeg;
    axis_synth::Arm arm_pruned(cfg);
    axis_synth::Arm arm_full(cfg);
    JointAxisEstimatorParams full_params = heading_params();
    full_params.search_prune_steps = 0;
    auto pruned = std::make_unique<Estimator>(heading_params());
    auto full = std::make_unique<Estimator>(full_params);
    const long max_ticks = std::lround((cfg.rest_s + 20.0) * cfg.rate_hz);
    EXPECT_EQ(search_steps(*pruned, arm_pruned, max_ticks), 104) << "seed " << seed;
    EXPECT_EQ(search_steps(*full, arm_full, max_ticks), 216) << "seed " << seed;
    bool any_nan = false;
    feed(*pruned, arm_pruned, 10.0, any_nan);
    feed(*full, arm_full, 10.0 - (216 - 104) / cfg.rate_hz, any_nan);  // the same time of the trial
    EXPECT_LT(axis_error_deg(pruned->flexion_axis(), arm_pruned.flexion_axis()), 2.0) << "seed " << seed;
    EXPECT_LT(axis_error_deg(pruned->pronation_axis(), arm_pruned.pronation_axis()), 2.0) << "seed " << seed;
    EXPECT_LT(axis_error_deg(full->flexion_axis(), arm_full.flexion_axis()), 2.0) << "seed " << seed;
    EXPECT_FALSE(any_nan);
  }
}

TEST(JointAxisEstimatorHeading, ACorroboratedDeltaConvergesOnFewerMovingSamples) {
  // heading_converge_min_moving_samples 400 vs heading_corroborated_min_moving_samples 150: with the
  // same data, the corroborated window converges earlier, on the same axes.
  int earlier = 0;
  for (uint64_t seed : {1u, 2u, 3u, 4u}) {
    axis_synth::Config cfg;
    cfg.seed = seed;
    cfg.heading_offset_rad = -25.0 * kRadPerDeg;
    axis_synth::Arm arm_a(cfg);
    axis_synth::Arm arm_b(cfg);
    auto alone = std::make_unique<Estimator>(heading_params());
    auto corroborated = std::make_unique<Estimator>(heading_params());
    corroborated->set_heading_corroborated(true);
    long t_alone = -1, t_corroborated = -1;
    const long n = std::lround((cfg.rest_s + 15.0) * cfg.rate_hz);
    for (long k = 0; k < n; ++k) {
      const auto sa = arm_a.next();
      const auto sb = arm_b.next();
      alone->push(sa.gyr_upper_rad_s, sa.gyr_fore_rad_s, sa.q_upper, sa.q_fore);
      alone->step();
      corroborated->push(sb.gyr_upper_rad_s, sb.gyr_fore_rad_s, sb.q_upper, sb.q_fore);
      corroborated->step();
      if (t_alone < 0 && alone->converged()) t_alone = k;
      if (t_corroborated < 0 && corroborated->converged()) t_corroborated = k;
    }
    ASSERT_GE(t_alone, 0) << "seed " << seed;
    ASSERT_GE(t_corroborated, 0) << "seed " << seed;
    EXPECT_LE(t_corroborated, t_alone) << "seed " << seed;
    earlier += t_corroborated < t_alone ? 1 : 0;
    EXPECT_LT(axis_error_deg(corroborated->flexion_axis(), arm_b.flexion_axis()), 2.0) << "seed " << seed;
    EXPECT_LT(axis_error_deg(corroborated->pronation_axis(), arm_b.pronation_axis()), 2.0) << "seed " << seed;
    std::printf("seed %llu: converged after %ld ticks alone, %ld corroborated\n",
                static_cast<unsigned long long>(seed), t_alone, t_corroborated);
  }
  EXPECT_GE(earlier, 3);
}

TEST(JointAxisEstimatorHeading, ShortWindowsConvergeToo) {
  // The convergence gate asks for 400 moving samples (4 s at 100 Hz); a window that holds fewer
  // must still be able to converge (the gate is capped at 4/5 of the capacity), and on the right axes.
  for (uint64_t seed : {1u, 2u, 3u}) {
    axis_synth::Config cfg;
    cfg.seed = seed;
    cfg.heading_offset_rad = 30.0 * kRadPerDeg;
    axis_synth::Arm arm(cfg);
    auto est = std::make_unique<JointAxisEstimator<250>>(heading_params());
    bool any_nan = false;
    feed(*est, arm, cfg.rest_s + 20.0, any_nan);
    EXPECT_TRUE(est->converged()) << "seed " << seed;
    EXPECT_LT(axis_error_deg(est->flexion_axis(), arm.flexion_axis()), 3.0) << "seed " << seed;
    EXPECT_LT(axis_error_deg(est->pronation_axis(), arm.pronation_axis()), 3.0) << "seed " << seed;
    EXPECT_FALSE(any_nan);
  }
}

TEST(JointAxisEstimatorHeading, TracksASlowDrift) {
  // 0.5 deg/s vertical gyro-bias difference: delta drifts by 20 deg over 40 s. The window estimate
  // lags a drift by about half the window plus the low-pass time constant (0.5 deg/s * 3.5 s ~
  // 1.75 deg), and where the arm's poses make delta weakly observable the error grows (known
  // limitation, docs/axis-estimator.md). Checked: median of the per-seed RMS error after 8 s < 3 deg,
  // every seed's RMS < 6 deg, no NaN. The table is printed.
  std::vector<double> rms_all;
  for (uint64_t seed : {21u, 22u, 23u, 24u, 25u}) {
    axis_synth::Config cfg;
    cfg.seed = seed;
    cfg.heading_drift_rad_s = 0.5 * kRadPerDeg;
    axis_synth::Arm arm(cfg);
    auto est = std::make_unique<Estimator>(heading_params());
    bool any_nan = false;
    double worst = 0.0;
    double sum2 = 0.0;
    int count = 0;
    double worst_axis = 0.0;
    for (int sec = 0; sec < 40; ++sec) {
      feed(*est, arm, 1.0, any_nan);
      const double t = static_cast<double>(sec + 1);
      if (t > cfg.rest_s + 8.0) {
        const double e = angle_diff_deg(est->heading_offset_rad(), -arm.heading_error_rad(t));
        worst = std::max(worst, e);
        sum2 += e * e;
        ++count;
        worst_axis = std::max({worst_axis, axis_error_deg(est->flexion_axis(), arm.flexion_axis()),
                               axis_error_deg(est->pronation_axis(), arm.pronation_axis())});
      }
    }
    const double rms = std::sqrt(sum2 / count);
    rms_all.push_back(rms);
    EXPECT_FALSE(any_nan);
    EXPECT_LT(rms, 6.0) << "seed " << seed;
    std::printf("seed %llu: drift 0.5 deg/s, delta error after 8 s: rms %.2f, worst %.2f deg; worst axis error %.2f deg\n",
                static_cast<unsigned long long>(seed), rms, worst, worst_axis);
  }
  std::sort(rms_all.begin(), rms_all.end());
  EXPECT_LT(rms_all[rms_all.size() / 2], 3.0);
}

TEST(JointAxisEstimatorHeading, HeldWhileUnobservable) {
  for (uint64_t seed : {31u, 32u}) {
    axis_synth::Config cfg;
    cfg.seed = seed;
    cfg.heading_offset_rad = 20.0 * kRadPerDeg;
    axis_synth::Arm arm(cfg);
    auto est = std::make_unique<Estimator>(heading_params());
    bool any_nan = false;
    feed(*est, arm, cfg.rest_s + 10.0, any_nan);
    ASSERT_LT(angle_diff_deg(est->heading_offset_rad(), -20.0 * kRadPerDeg), 2.0);
    const double held = est->heading_offset_rad();
    // Flexion axis vertical, no arm motion: a heading change is indistinguishable from flexion.
    // Meanwhile the true heading error moves by 30 deg; delta must hold, rated 0.
    axis_synth::Config c2 = cfg;
    c2.rest_s = 0.0;
    c2.flexion_axis_vertical = true;
    c2.heading_offset_rad = 50.0 * kRadPerDeg;
    axis_synth::Arm arm2(c2);
    int unobservable = 0;
    const long n = 1500;
    for (long k = 0; k < n; ++k) {
      const auto s = arm2.next();
      est->push(s.gyr_upper_rad_s, s.gyr_fore_rad_s, s.q_upper, s.q_fore);
      est->step();
      if (k > 600) {
        unobservable += est->heading_observable() ? 0 : 1;
        EXPECT_EQ(est->heading_rating(), est->heading_observable() ? est->heading_rating() : 0.0);
      }
      any_nan = any_nan || !std::isfinite(est->heading_offset_rad()) || !est->flexion_axis().allFinite();
    }
    EXPECT_GT(unobservable, 800) << "seed " << seed << ": heading information "
                                 << est->heading_information_rad_s();
    EXPECT_LT(angle_diff_deg(est->heading_offset_rad(), held), 3.0) << "seed " << seed << ": delta must hold";
    EXPECT_FALSE(any_nan);
    // Rest: held too, rated 0.
    Quat qu;
    Quat qf;
    arm2.truth(15.0, qu, qf);
    const double before = est->heading_offset_rad();
    for (int k = 0; k < 300; ++k) {
      est->push(Vec3::Zero(), Vec3::Zero(), qu, qf);
      est->step();
    }
    EXPECT_EQ(est->heading_offset_rad(), before);
    EXPECT_EQ(est->heading_rating(), 0.0);
    EXPECT_FALSE(est->heading_observable());
  }
}

TEST(JointAxisEstimatorHeading, FixedModeReportsZero) {
  axis_synth::Config cfg;
  cfg.seed = 41;
  axis_synth::Arm arm(cfg);
  auto est = std::make_unique<Estimator>();
  bool any_nan = false;
  feed(*est, arm, 8.0, any_nan);
  EXPECT_EQ(est->heading_offset_rad(), 0.0);
  EXPECT_EQ(est->heading_rating(), 0.0);
  EXPECT_FALSE(est->heading_observable());
}

}  // namespace
