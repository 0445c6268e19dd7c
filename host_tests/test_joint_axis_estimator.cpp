// JointAxisEstimator: analytic derivatives against finite differences, convergence on several seeds
// at slow, normal and fast motion, the degenerate inputs (stillness, one DoF only, a x R b ~ 0,
// NaN/Inf, local minima) and no heap on the tick path. Data: test_joint_axis_estimator_synth.hpp.
#define EIGEN_RUNTIME_NO_MALLOC
#include <gtest/gtest.h>

#include <array>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <memory>
#include <new>

#include "axis_gradient_descent.hpp"
#include "elbowcal/joint_axis_estimator.hpp"
#include "counting_operator_new.hpp"
#include "test_joint_axis_estimator_synth.hpp"
#include "test_portable_inputs.hpp"

namespace {

using namespace elbowcal;
using axis_synth::axis_error_deg;
using Estimator = JointAxisEstimator<500>;

struct RunResult {
  double converged_after_onset_s = std::numeric_limits<double>::infinity();  ///< last time error >= 2 deg, + dt
  double max_error_after_5s_deg = 0.0;
  double final_flexion_error_deg = 180.0;
  double final_pronation_error_deg = 180.0;
  bool any_nan = false;
  bool converged_flag = false;
  double converged_flag_after_onset_s = std::numeric_limits<double>::infinity();
  int updates = 0;
  std::array<int, 7> holds{};
};

template <class Est>
RunResult run(Est& est, axis_synth::Arm& arm, double duration_s) {
  RunResult r;
  const auto& cfg = arm.config();
  const double dt = 1.0 / cfg.rate_hz;
  const long n = std::lround(duration_s * cfg.rate_hz);
  double last_bad = cfg.rest_s;
  for (long k = 0; k < n; ++k) {
    const auto s = arm.next();
    est.push(s.gyr_upper_rad_s, s.gyr_fore_rad_s, s.q_upper, s.q_fore);
    const auto rep = est.step();
    if (rep.updated) ++r.updates;
    ++r.holds[static_cast<int>(rep.hold)];
    const Vec3& a = est.flexion_axis();
    const Vec3& b = est.pronation_axis();
    if (!a.allFinite() || !b.allFinite() || !std::isfinite(est.rms_residual_rad_s()) ||
        !std::isfinite(est.flexion_axis_std_deg()) || !std::isfinite(est.pronation_axis_std_deg())) {
      r.any_nan = true;
    }
    const double ea = axis_error_deg(a, arm.flexion_axis());
    const double eb = axis_error_deg(b, arm.pronation_axis());
    const double e = std::max(ea, eb);
    if (s.t_s >= cfg.rest_s && e >= 2.0) last_bad = s.t_s + dt;
    if (s.t_s >= cfg.rest_s + 5.0) r.max_error_after_5s_deg = std::max(r.max_error_after_5s_deg, e);
    if (est.converged() && !r.converged_flag) {
      r.converged_flag = true;
      r.converged_flag_after_onset_s = s.t_s - cfg.rest_s;
    }
    r.final_flexion_error_deg = ea;
    r.final_pronation_error_deg = eb;
  }
  r.converged_after_onset_s = last_bad - cfg.rest_s;
  return r;
}

// Fill an estimator's window with data from a seed (used by the derivative tests).
template <class Est>
void fill(Est& est, axis_synth::Arm& arm, int samples) {
  for (int k = 0; k < samples; ++k) {
    const auto s = arm.next();
    est.push(s.gyr_upper_rad_s, s.gyr_fore_rad_s, s.q_upper, s.q_fore);
  }
}

Vec3 random_unit(std::mt19937_64& rng) {
  test::Normal g(0.0, 1.0);
  return elbowcal::test::draw3(g, rng).normalized();
}

// ---------------------------------------------------------------------------------------------
// Derivatives

TEST(JointAxisEstimatorDerivatives, GradientMatchesCentralDifferences) {
  for (uint64_t seed : {1u, 2u, 3u, 4u}) {
    axis_synth::Config cfg;
    cfg.seed = seed;
    cfg.rest_s = 0.0;
    axis_synth::Arm arm(cfg);
    Estimator est;
    fill(est, arm, 500);
    std::mt19937_64 rng(seed * 77);
    for (int trial = 0; trial < 5; ++trial) {
      const Vec3 a = random_unit(rng);
      const Vec3 b = random_unit(rng);
      const auto ev = est.evaluate(a, b);
      ASSERT_EQ(ev.degenerate_samples, 0) << "pick another point";
      // h trades truncation (h^2) against the float per-sample rounding (eps_float * J / h).
      const double h = 1e-3;
      Eigen::Vector4d fd;
      for (int i = 0; i < 4; ++i) {
        Eigen::Vector2d u = Eigen::Vector2d::Zero();
        u[i % 2] = h;
        const auto plus = i < 2 ? est.evaluate(axis_detail::retract(a, ev.flexion_tangent, u), b)
                                : est.evaluate(a, axis_detail::retract(b, ev.pronation_tangent, u));
        const auto minus = i < 2 ? est.evaluate(axis_detail::retract(a, ev.flexion_tangent, -u), b)
                                 : est.evaluate(a, axis_detail::retract(b, ev.pronation_tangent, -u));
        fd[i] = (plus.cost - minus.cost) / (2.0 * h);
      }
      // Float per-sample arithmetic: relative agreement to ~1e-3 of the gradient's size.
      const Eigen::Vector4d analytic = ev.gradient.head<4>();
      EXPECT_EQ(ev.gradient[4], 0.0) << "fixed heading: no delta derivative";
      const double scale = std::max(analytic.norm(), 1e-3 * ev.cost);
      EXPECT_LT((fd - analytic).norm(), 1e-3 * scale)
          << "seed " << seed << " trial " << trial << "\nanalytic " << analytic.transpose() << "\nfd " << fd.transpose();
    }
  }
}

TEST(JointAxisEstimatorDerivatives, GaussNewtonMatrixIsHalfHessianAtExactFit) {
  // Noise-free data: J = 0 at the true axes, where the Hessian of J is exactly 2 J^T J.
  for (uint64_t seed : {5u, 6u, 7u}) {
    axis_synth::Config cfg;
    cfg.seed = seed;
    cfg.rest_s = 0.0;
    cfg.gyro_noise_deg_s = 0.0;
    cfg.orientation_error_deg = 0.0;
    cfg.orientation_white_deg = 0.0;
    axis_synth::Arm arm(cfg);
    Estimator est;
    fill(est, arm, 500);
    const Vec3 a = arm.flexion_axis();
    const Vec3 b = arm.pronation_axis();
    const auto ev = est.evaluate(a, b);
    EXPECT_LT(ev.cost / ev.samples, 1e-8) << "truth must fit noise-free data";
    const double h = 1e-3;
    Eigen::Matrix4d hess;
    for (int i = 0; i < 4; ++i) {
      Eigen::Vector2d u = Eigen::Vector2d::Zero();
      u[i % 2] = h;
      const auto plus = i < 2 ? est.evaluate(axis_detail::retract(a, ev.flexion_tangent, u), b)
                              : est.evaluate(a, axis_detail::retract(b, ev.pronation_tangent, u));
      const auto minus = i < 2 ? est.evaluate(axis_detail::retract(a, ev.flexion_tangent, -u), b)
                               : est.evaluate(a, axis_detail::retract(b, ev.pronation_tangent, -u));
      // Gradients at the displaced points are in their own tangent bases; at this step size the
      // bases differ from ev's by O(h), which enters only at O(h * |gradient|) ~ O(h^2).
      hess.col(i) = (plus.gradient - minus.gradient).head<4>() / (2.0 * h);
    }
    const Eigen::Matrix4d gn2 = 2.0 * ev.gauss_newton.topLeftCorner<4, 4>();
    EXPECT_LT((0.5 * (hess + hess.transpose()) - gn2).norm(), 2e-2 * gn2.norm()) << "seed " << seed << "\nhess\n"
                                                                                  << hess << "\n2 JtJ\n" << gn2;
  }
}

// ---------------------------------------------------------------------------------------------
// Convergence

void expect_converges(double speed, std::initializer_list<uint64_t> seeds) {
  for (uint64_t seed : seeds) {
    axis_synth::Config cfg;
    cfg.seed = seed;
    cfg.speed = speed;
    axis_synth::Arm arm(cfg);
    Estimator est;
    const RunResult r = run(est, arm, cfg.rest_s + 30.0);
    EXPECT_FALSE(r.any_nan) << "seed " << seed;
    EXPECT_LE(r.converged_after_onset_s, 5.0) << "speed " << speed << " seed " << seed;
    EXPECT_LT(r.max_error_after_5s_deg, 2.0) << "speed " << speed << " seed " << seed;
    EXPECT_TRUE(r.converged_flag) << "speed " << speed << " seed " << seed;
    std::printf("speed %.2f seed %2llu: within 2 deg after %.2f s, max error after 5 s %.3f deg, final %.3f / %.3f deg, "
                "converged() after %.2f s, rms residual %.4f rad/s, std %.3f / %.3f deg\n",
                speed, static_cast<unsigned long long>(seed), r.converged_after_onset_s, r.max_error_after_5s_deg,
                r.final_flexion_error_deg, r.final_pronation_error_deg, r.converged_flag_after_onset_s,
                est.rms_residual_rad_s(), est.flexion_axis_std_deg(), est.pronation_axis_std_deg());
  }
}

TEST(JointAxisEstimatorConvergence, NormalSpeedSeveralSeeds) { expect_converges(1.0, {11, 12, 13, 14, 15, 16, 17, 18}); }
TEST(JointAxisEstimatorConvergence, SlowMotion) { expect_converges(0.4, {21, 22, 23, 24}); }
TEST(JointAxisEstimatorConvergence, FastMotion) { expect_converges(2.5, {31, 32, 33, 34}); }

TEST(JointAxisEstimatorConvergence, ConvergedFlagImpliesAccuracy) {
  for (uint64_t seed : {41u, 42u, 43u}) {
    axis_synth::Config cfg;
    cfg.seed = seed;
    axis_synth::Arm arm(cfg);
    Estimator est;
    for (int k = 0; k < 2500; ++k) {
      const auto s = arm.next();
      est.push(s.gyr_upper_rad_s, s.gyr_fore_rad_s, s.q_upper, s.q_fore);
      est.step();
      if (est.converged()) {
        ASSERT_LT(axis_error_deg(est.flexion_axis(), arm.flexion_axis()), 2.0) << "seed " << seed << " k " << k;
        ASSERT_LT(axis_error_deg(est.pronation_axis(), arm.pronation_axis()), 2.0) << "seed " << seed << " k " << k;
      }
    }
    EXPECT_TRUE(est.converged());
  }
}

TEST(JointAxisEstimatorConvergence, AllNineStartsReachTheTruthOrLoseTheSearch) {
  // Each single start from e_x/e_y/e_z combinations: report where it ends; the multi-start search
  // (default) must pick the truth on every seed.
  int wrong_single = 0;
  for (uint64_t seed : {51u, 52u, 53u, 54u}) {
    for (int i = 0; i < 9; ++i) {
      axis_synth::Config cfg;
      cfg.seed = seed;
      axis_synth::Arm arm(cfg);
      Estimator est;
      Vec3 a, b;
      axis_detail::start_pair(i, a, b);
      est.start_from(a, b);
      const RunResult r = run(est, arm, cfg.rest_s + 15.0);
      EXPECT_FALSE(r.any_nan);
      if (std::max(r.final_flexion_error_deg, r.final_pronation_error_deg) > 2.0) {
        ++wrong_single;
        std::printf("seed %llu single start %d ends %.1f / %.1f deg from the truth (cost/n %.3g)\n",
                    static_cast<unsigned long long>(seed), i, r.final_flexion_error_deg, r.final_pronation_error_deg,
                    est.rms_residual_rad_s());
      }
    }
    axis_synth::Config cfg;
    cfg.seed = seed;
    axis_synth::Arm arm(cfg);
    Estimator est;
    const RunResult r = run(est, arm, cfg.rest_s + 15.0);
    EXPECT_LT(std::max(r.final_flexion_error_deg, r.final_pronation_error_deg), 2.0) << "multi-start, seed " << seed;
  }
  std::printf("single starts ending away from the truth: %d of 36\n", wrong_single);
}

TEST(JointAxisEstimatorConvergence, GradientDescentOptionRunsWithoutNaN) {
  for (uint64_t seed : {61u, 62u}) {
    axis_synth::Config cfg;
    cfg.seed = seed;
    axis_synth::Arm arm(cfg);
    GradientDescentAxisEstimator<500> est;
    const RunResult r = run(est, arm, cfg.rest_s + 30.0);
    EXPECT_FALSE(r.any_nan);
    EXPECT_GT(r.updates, 2000);
    // The fixed step is tuned for normal speed: it must get there, just more slowly than LM.
    EXPECT_LT(std::max(r.final_flexion_error_deg, r.final_pronation_error_deg), 2.0) << "seed " << seed;
  }
}

// ---------------------------------------------------------------------------------------------
// Degenerate input

TEST(JointAxisEstimatorDegenerate, StillnessNeverUpdates) {
  axis_synth::Config cfg;
  cfg.seed = 71;
  cfg.rest_s = 1e9;  // never moves
  axis_synth::Arm arm(cfg);
  Estimator est;
  const RunResult r = run(est, arm, 20.0);
  EXPECT_FALSE(r.any_nan);
  EXPECT_EQ(r.updates, 0);
  EXPECT_FALSE(est.has_estimate());
  EXPECT_FALSE(est.converged());
  EXPECT_EQ(est.last_hold(), HoldReason::at_rest);
  EXPECT_GT(r.holds[static_cast<int>(HoldReason::at_rest)], 1500);
}

TEST(JointAxisEstimatorDegenerate, RestAfterMotionFreezesTheEstimate) {
  axis_synth::Config cfg;
  cfg.seed = 72;
  axis_synth::Arm arm(cfg);
  Estimator est;
  run(est, arm, cfg.rest_s + 10.0);
  ASSERT_TRUE(est.converged());
  const Vec3 a = est.flexion_axis();
  const Vec3 b = est.pronation_axis();
  // Hold still at the last pose: the gyros see only noise.
  Quat qu;
  Quat qf;
  arm.truth(cfg.rest_s + 10.0, qu, qf);
  std::mt19937_64 rng(5);
  test::Normal g(0.0, 0.1 * kRadPerDeg);
  int holds_at_rest = 0;
  for (int k = 0; k < 1000; ++k) {
    const Vec3 gyr_fore = elbowcal::test::draw3(g, rng);  // sequenced, the last argument first (x86-64's order)
    const Vec3 gyr_upper = elbowcal::test::draw3(g, rng);
    est.push(gyr_upper, gyr_fore, qu, qf);
    const auto rep = est.step();
    if (k >= 30) {
      EXPECT_FALSE(rep.updated);
      holds_at_rest += rep.hold == HoldReason::at_rest ? 1 : 0;
    }
  }
  EXPECT_EQ(holds_at_rest, 970);
  EXPECT_LT(axis_error_deg(est.flexion_axis(), a), 0.05);
  EXPECT_LT(axis_error_deg(est.pronation_axis(), b), 0.05);
  EXPECT_TRUE(est.converged()) << "rest keeps the converged estimate";
}

void expect_one_dof_holds(bool flexion, uint64_t seed) {
  axis_synth::Config cfg;
  cfg.seed = seed;
  cfg.flexion_moves = flexion;
  cfg.pronation_moves = !flexion;
  axis_synth::Arm arm(cfg);
  Estimator est;
  const RunResult r = run(est, arm, cfg.rest_s + 20.0);
  EXPECT_FALSE(r.any_nan);
  EXPECT_EQ(r.updates, 0) << (flexion ? "flexion" : "pronation") << " only, seed " << seed;
  EXPECT_FALSE(est.converged());
  EXPECT_GT(r.holds[static_cast<int>(HoldReason::low_excitation)], 1500);
  EXPECT_LT(std::min(est.minor_rate_upper_rad_s(), est.minor_rate_fore_rad_s()), est.params().min_minor_rate_rad_s);
}

TEST(JointAxisEstimatorDegenerate, FlexionOnlyIsLowExcitation) {
  for (uint64_t seed : {81u, 82u, 83u}) expect_one_dof_holds(true, seed);
}
TEST(JointAxisEstimatorDegenerate, PronationOnlyIsLowExcitation) {
  for (uint64_t seed : {84u, 85u, 86u}) expect_one_dof_holds(false, seed);
}

TEST(JointAxisEstimatorDegenerate, OneDofAfterConvergenceKeepsTheEstimate) {
  axis_synth::Config cfg;
  cfg.seed = 87;
  axis_synth::Arm arm(cfg);
  Estimator est;
  run(est, arm, cfg.rest_s + 8.0);
  ASSERT_TRUE(est.converged());
  // Now only flexion for 15 s (window fully replaced): the estimate must freeze, not drift.
  axis_synth::Config c2 = cfg;
  c2.pronation_moves = false;
  c2.rest_s = 0.0;
  axis_synth::Arm arm2(c2);  // same seed: same axes and mounting
  const RunResult r = run(est, arm2, 15.0);
  EXPECT_FALSE(r.any_nan);
  EXPECT_LT(r.final_flexion_error_deg, 2.0);
  EXPECT_LT(r.final_pronation_error_deg, 2.0);
  EXPECT_GT(r.holds[static_cast<int>(HoldReason::low_excitation)], 800);
}

TEST(JointAxisEstimatorDegenerate, AxesNearlyParallelAreHeldThenEscaped) {
  // Tiny fast joint motion: R(1<-2) stays within ~3 deg of R0, so a start with a = R0 b makes
  // |a x R b| small for most samples.
  for (uint64_t seed : {91u, 92u}) {
    axis_synth::Config cfg;
    cfg.seed = seed;
    cfg.speed = 3.0;
    cfg.flexion_amplitude_deg = 2.0;
    cfg.pronation_amplitude_deg = 2.0;
    cfg.rest_s = 0.0;
    axis_synth::Arm arm(cfg);
    Estimator est;
    fill(est, arm, 200);
    Quat qu;
    Quat qf;
    arm.truth(0.0, qu, qf);
    const Mat3 r0 = (qu.conjugate() * qf).toRotationMatrix();
    const Vec3 b = Vec3(0.3, -0.5, 0.8).normalized();
    const Vec3 a = r0 * b;
    est.start_from(a, b);
    int degenerate_holds = 0;
    bool any_nan = false;
    Vec3 held = a;
    for (int k = 0; k < 1500; ++k) {
      const auto s = arm.next();
      est.push(s.gyr_upper_rad_s, s.gyr_fore_rad_s, s.q_upper, s.q_fore);
      const auto rep = est.step();
      if (rep.hold == HoldReason::degenerate_axes) {
        ++degenerate_holds;
        if (est.restarts() == 0) {
          EXPECT_LT(axis_error_deg(est.flexion_axis(), held), 1e-9) << "held while degenerate";
        }
      }
      held = est.flexion_axis();
      any_nan = any_nan || !est.flexion_axis().allFinite() || !est.pronation_axis().allFinite() ||
                !std::isfinite(est.rms_residual_rad_s());
    }
    EXPECT_FALSE(any_nan);
    EXPECT_GE(degenerate_holds, est.params().restart_after_degenerate_ticks) << "seed " << seed;
    EXPECT_GE(est.restarts(), 1u) << "a long degenerate hold restarts the search";
  }
}

TEST(JointAxisEstimatorDegenerate, NonFiniteSamplesAreRejectedAndHarmless) {
  for (uint64_t seed : {101u, 102u}) {
    axis_synth::Config cfg;
    cfg.seed = seed;
    axis_synth::Arm arm(cfg);
    Estimator est;
    const double nan = std::numeric_limits<double>::quiet_NaN();
    const double inf = std::numeric_limits<double>::infinity();
    uint64_t injected = 0;
    double max_err_late = 0.0;
    for (int k = 0; k < 3000; ++k) {
      auto s = arm.next();
      if (k % 37 == 5) {
        switch ((k / 37) % 5) {
          case 0: s.gyr_upper_rad_s.x() = nan; break;
          case 1: s.gyr_fore_rad_s.z() = inf; break;
          case 2: s.q_upper.w() = nan; break;
          case 3: s.q_fore = Quat(0.0, 0.0, 0.0, 0.0); break;
          default: s.q_fore.x() = -inf; break;
        }
        ++injected;
        const Vec3 a = est.flexion_axis();
        est.push(s.gyr_upper_rad_s, s.gyr_fore_rad_s, s.q_upper, s.q_fore);
        const auto rep = est.step();
        EXPECT_FALSE(rep.updated);
        EXPECT_EQ(rep.hold, HoldReason::bad_sample);
        EXPECT_EQ(est.flexion_axis(), a) << "a bad sample must not move the estimate";
        continue;
      }
      est.push(s.gyr_upper_rad_s, s.gyr_fore_rad_s, s.q_upper, s.q_fore);
      est.step();
      ASSERT_TRUE(est.flexion_axis().allFinite());
      ASSERT_TRUE(est.pronation_axis().allFinite());
      ASSERT_TRUE(std::isfinite(est.rms_residual_rad_s()));
      if (s.t_s > cfg.rest_s + 6.0) {
        max_err_late = std::max({max_err_late, axis_error_deg(est.flexion_axis(), arm.flexion_axis()),
                                 axis_error_deg(est.pronation_axis(), arm.pronation_axis())});
      }
    }
    EXPECT_EQ(est.rejected_samples(), injected);
    EXPECT_LE(est.window_samples(), 500);
    EXPECT_LT(max_err_late, 2.0) << "seed " << seed;
  }
}

TEST(JointAxisEstimatorDegenerate, GarbageRatesNeverProduceNaN) {
  // Huge, zero and random rates with random orientations: whatever the estimate, it stays finite.
  std::mt19937_64 rng(111);
  test::Normal g(0.0, 1.0);
  Estimator est;
  for (int k = 0; k < 3000; ++k) {
    const double scale = (k / 300) % 3 == 0 ? 1e6 : ((k / 300) % 3 == 1 ? 0.0 : 3.0);
    const Quat qu(elbowcal::test::draw4(g, rng).normalized());
    const Quat qf(elbowcal::test::draw4(g, rng).normalized());
    const Vec3 gyr_fore = elbowcal::test::draw3(g, rng);  // sequenced, the last argument first (x86-64's order)
    const Vec3 gyr_upper = elbowcal::test::draw3(g, rng);
    est.push(scale * gyr_upper, scale * gyr_fore, qu, qf);
    est.step();
    ASSERT_TRUE(est.flexion_axis().allFinite()) << k;
    ASSERT_TRUE(est.pronation_axis().allFinite()) << k;
    ASSERT_NEAR(est.flexion_axis().norm(), 1.0, 1e-9);
    ASSERT_NEAR(est.pronation_axis().norm(), 1.0, 1e-9);
    ASSERT_TRUE(std::isfinite(est.rms_residual_rad_s()));
    ASSERT_TRUE(std::isfinite(est.flexion_axis_std_deg()));
  }
}

TEST(JointAxisEstimatorDegenerate, ABadFitRestartsTheSearchSooner) {
  // Rates no joint explains (independent random rotations): the residual ratio stays over the gate,
  // so the search starts again after restart_bad_fit_after_steps, long before restart_after_steps.
  auto restarts_within = [](int bad_fit_steps, int steps) {
    std::mt19937_64 rng(112);
    test::Normal g(0.0, 1.0);
    JointAxisEstimatorParams p;
    p.restart_bad_fit_after_steps = bad_fit_steps;
    Estimator est(p);
    for (int k = 0; k < steps; ++k) {
      const Quat qu(elbowcal::test::draw4(g, rng).normalized());
      const Quat qf(elbowcal::test::draw4(g, rng).normalized());
      const Vec3 gyr_fore = elbowcal::test::draw3(g, rng);  // sequenced: the same order on every target
      const Vec3 gyr_upper = elbowcal::test::draw3(g, rng);
      est.push(2.0 * gyr_upper, 2.0 * gyr_fore, qu, qf);
      est.step();
    }
    EXPECT_FALSE(est.converged());
    EXPECT_GT(est.residual_ratio(), p.converged_residual_ratio_max);
    return est.restarts();
  };
  EXPECT_EQ(JointAxisEstimatorParams{}.restart_bad_fit_after_steps, 500);
  EXPECT_GE(restarts_within(500, 1400), 1u) << "restarted within 14 s of a bad fit";
  EXPECT_EQ(restarts_within(1000000, 1400), 0u) << "without the rule: only after restart_after_steps";
}

TEST(JointAxisEstimatorApi, ResetForgetsEverything) {
  axis_synth::Config cfg;
  cfg.seed = 121;
  axis_synth::Arm arm(cfg);
  Estimator est;
  run(est, arm, cfg.rest_s + 6.0);
  ASSERT_TRUE(est.has_estimate());
  est.reset();
  EXPECT_FALSE(est.has_estimate());
  EXPECT_FALSE(est.converged());
  EXPECT_EQ(est.window_samples(), 0);
  EXPECT_EQ(est.step().hold, HoldReason::window_filling);
  EXPECT_TRUE(est.searching());
}

TEST(JointAxisEstimatorApi, DeterministicAcrossInstances) {
  axis_synth::Config cfg;
  cfg.seed = 131;
  axis_synth::Arm arm1(cfg);
  axis_synth::Arm arm2(cfg);
  auto e1 = std::make_unique<Estimator>();
  auto e2 = std::make_unique<Estimator>();
  run(*e1, arm1, 8.0);
  run(*e2, arm2, 8.0);
  EXPECT_EQ(e1->flexion_axis(), e2->flexion_axis());
  EXPECT_EQ(e1->pronation_axis(), e2->pronation_axis());
}

// ---------------------------------------------------------------------------------------------
// No heap after construction

template <int kM>
void expect_no_heap(AxisHeadingMode heading = AxisHeadingMode::fixed) {
  axis_synth::Config cfg;
  cfg.seed = 141;
  axis_synth::Arm arm(cfg);
  std::vector<axis_synth::Sample> samples;
  for (int k = 0; k < 1500; ++k) samples.push_back(arm.next());
  samples[700].gyr_upper_rad_s.x() = std::numeric_limits<double>::quiet_NaN();
  JointAxisEstimatorParams params;
  params.heading_mode = heading;
  auto est = std::make_unique<JointAxisEstimator<kM>>(params);
  const test::AllocationCounter allocations;  // push() + step() must not allocate
  Eigen::internal::set_is_malloc_allowed(false);
  for (const auto& s : samples) {
    est->push(s.gyr_upper_rad_s, s.gyr_fore_rad_s, s.q_upper, s.q_fore);
    est->step();
  }
  est->reset();
  est->push(samples[0].gyr_upper_rad_s, samples[0].gyr_fore_rad_s, samples[0].q_upper, samples[0].q_fore);
  est->step();
  Eigen::internal::set_is_malloc_allowed(true);
  EXPECT_EQ(allocations.count(), 0u) << "M = " << kM;
  EXPECT_TRUE(est->flexion_axis().allFinite());
}

TEST(JointAxisEstimatorNoHeap, PushAndStepNeverAllocate) {
  expect_no_heap<100>();
  expect_no_heap<500>();
  expect_no_heap<1000>();
  expect_no_heap<500>(AxisHeadingMode::estimated);
}

}  // namespace
