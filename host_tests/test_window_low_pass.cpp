// WindowLowPass (core/include/elbowcal/window_low_pass.hpp): the axis window's linear-phase low-pass.
// Off (cutoff 0) or not engaged it passes samples on bit for bit; engaged, it keeps a constant rate
// exactly, passes joint motion (below 2 Hz) within about 1%, removes a soft-tissue wobble (8-12 Hz),
// pairs the rates with the orientations of the filter's middle sample, and starts again after
// restart(). It engages on a wobble only, after enough motion, without losing or repeating a sample.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <vector>

#include "elbowcal/window_low_pass.hpp"

namespace elbowcal {
namespace {

constexpr double kPi = 3.14159265358979323846;

Quat about_z(double angle_rad) { return Quat(Eigen::AngleAxisd(angle_rad, Vec3::UnitZ())); }

/// Sample i: rates given, orientations marking i (a turn about z by i mrad) to find the pairing.
WindowSample sample(int i, const Vec3& upper_rad_s, const Vec3& fore_rad_s) {
  WindowSample w;
  w.gyr_upper_rad_s = upper_rad_s;
  w.gyr_fore_rad_s = fore_rad_s;
  w.q_upper = about_z(0.001 * i);
  w.q_fore = about_z(-0.002 * i);
  return w;
}

/// The filter as the tracker makes it, engaged from the start unless `share` > 0.
WindowLowPass make(double rate_hz, double cutoff_hz = 5.5, double span_s = 0.5, double share = 0.0) {
  WindowLowPassParams p;
  p.window_rate_hz = rate_hz;
  p.cutoff_hz = cutoff_hz;
  p.span_s = span_s;
  p.engage_share = share;
  return WindowLowPass(p);
}

/// Amplitude of the filtered sinusoid of `freq_hz` (after the warm-up) over its input amplitude.
double gain_at(double rate_hz, double freq_hz) {
  WindowLowPass lp = make(rate_hz);
  double peak = 0.0;
  const int n = static_cast<int>(20.0 * rate_hz);
  for (int i = 0; i < n; ++i) {
    const double x = std::sin(2.0 * kPi * freq_hz * i / rate_hz);
    WindowSample out;
    if (lp.add(sample(i, Vec3(x, 0.0, 0.0), Vec3(0.0, -x, 0.0)), out) && i > n / 2) {
      peak = std::max(peak, std::abs(out.gyr_upper_rad_s.x()));
      EXPECT_DOUBLE_EQ(out.gyr_fore_rad_s.y(), -out.gyr_upper_rad_s.x());  // both IMUs alike
    }
  }
  return peak;
}

TEST(WindowLowPass, OffPassesEverySampleUnchanged) {
  for (double cutoff : {0.0, -1.0, std::nan("")}) {
    WindowLowPass lp = make(100.0, cutoff);
    EXPECT_EQ(lp.taps(), 1);
    for (int i = 0; i < 10; ++i) {
      const WindowSample in = sample(i, Vec3(0.1 * i, -0.3, 1e-9 * i), Vec3(2.0, 0.5 * i, -7.0));
      WindowSample out;
      ASSERT_TRUE(lp.add(in, out));
      EXPECT_EQ(out.gyr_upper_rad_s, in.gyr_upper_rad_s);
      EXPECT_EQ(out.gyr_fore_rad_s, in.gyr_fore_rad_s);
      EXPECT_EQ(out.q_upper.coeffs(), in.q_upper.coeffs());
      EXPECT_EQ(out.q_fore.coeffs(), in.q_fore.coeffs());
    }
  }
}

TEST(WindowLowPass, TapsSpanTheSameSecondsAtEveryWindowRate) {
  // Odd, span_s * rate rounded, within the capacity for every window rate the tracker uses (< 200 Hz).
  EXPECT_EQ(make(25.0).taps(), 13);
  EXPECT_EQ(make(40.0).taps(), 21);
  EXPECT_EQ(make(100.0).taps(), 51);
  EXPECT_EQ(make(125.0).taps(), 63);
  EXPECT_EQ(make(199.9).taps(), 101);
  EXPECT_LE(make(1000.0).taps(), kWindowLowPassMaxTaps);
  for (double rate : {25.0, 40.0, 100.0, 125.0, 199.9}) {
    const WindowLowPass lp = make(rate);
    double sum = 0.0;
    for (int n = 0; n < lp.taps(); ++n) {
      sum += lp.coefficient(n);
      EXPECT_EQ(lp.coefficient(n), lp.coefficient(lp.taps() - 1 - n)) << "linear phase: symmetric taps";
    }
    EXPECT_NEAR(sum, 1.0, 1e-12) << rate;
  }
}

TEST(WindowLowPass, ConstantRateKeptAndPairedWithTheMiddleOrientation) {
  WindowLowPass lp = make(40.0);  // 21 taps: 10 samples of delay
  const Vec3 upper(0.4, -1.2, 2.5);
  const Vec3 fore(-3.0, 0.25, 0.0);
  int outputs = 0;
  for (int i = 0; i < 60; ++i) {
    WindowSample out;
    const bool ready = lp.add(sample(i, upper, fore), out);
    EXPECT_EQ(ready, i >= 20) << "the first output comes with the 21st sample, i = " << i;
    if (!ready) continue;
    ++outputs;
    EXPECT_NEAR((out.gyr_upper_rad_s - upper).norm(), 0.0, 1e-14);
    EXPECT_NEAR((out.gyr_fore_rad_s - fore).norm(), 0.0, 1e-14);
    EXPECT_EQ(out.q_upper.coeffs(), about_z(0.001 * (i - 10)).coeffs()) << i;
    EXPECT_EQ(out.q_fore.coeffs(), about_z(-0.002 * (i - 10)).coeffs()) << i;
  }
  EXPECT_EQ(outputs, 40);
}

TEST(WindowLowPass, PassesJointMotionAndRemovesAWobble) {
  for (double rate : {40.0, 100.0, 125.0}) {
    EXPECT_NEAR(gain_at(rate, 1.0), 1.0, 0.012) << rate;
    EXPECT_NEAR(gain_at(rate, 2.0), 1.0, 0.012) << rate;
    EXPECT_GT(gain_at(rate, 3.0), 0.95) << rate;
    EXPECT_LT(gain_at(rate, 8.0), 0.05) << rate;
    EXPECT_LT(gain_at(rate, 10.0), 0.01) << rate;
    EXPECT_LT(gain_at(rate, 12.0), 0.01) << rate;
  }
}

TEST(WindowLowPass, RestartWaitsForAFullSpanAgain) {
  WindowLowPass lp = make(100.0);
  WindowSample out;
  int i = 0;
  for (; i < 51; ++i) lp.add(sample(i, Vec3(1.0, 0.0, 0.0), Vec3::Zero()), out);
  ASSERT_TRUE(lp.add(sample(i++, Vec3(1.0, 0.0, 0.0), Vec3::Zero()), out));
  lp.restart();
  // After the restart no sample from before it may reach an output: a step to 5 rad/s comes out as 5.
  for (int k = 0; k < 50; ++k) EXPECT_FALSE(lp.add(sample(i++, Vec3(5.0, 0.0, 0.0), Vec3::Zero()), out)) << k;
  ASSERT_TRUE(lp.add(sample(i++, Vec3(5.0, 0.0, 0.0), Vec3::Zero()), out));
  EXPECT_NEAR(out.gyr_upper_rad_s.x(), 5.0, 1e-12);
}

/// Joint-like motion (1 Hz and 0.6 Hz, about 1 rad/s) plus a 10 Hz wobble of `wobble` rad/s.
WindowSample wobbly(int i, double rate_hz, double wobble) {
  const double t = i / rate_hz;
  const double w = wobble * std::sin(2.0 * kPi * 10.0 * t);
  return sample(i, Vec3(std::sin(2.0 * kPi * t) + w, 0.5 * std::cos(2.0 * kPi * 0.6 * t), -w),
                Vec3(-std::sin(2.0 * kPi * t), w, std::sin(2.0 * kPi * 0.6 * t)));
}

TEST(WindowLowPass, EngagesOnAWobbleOnlyAfterEnoughMotion) {
  const double rate = 100.0;
  // Rigid: the same motion without the wobble never engages, and every sample passes unchanged.
  WindowLowPass rigid = make(rate, 5.5, 0.5, 0.05);
  for (int i = 0; i < 3000; ++i) {
    WindowSample out;
    const WindowSample in = wobbly(i, rate, 0.0);
    ASSERT_TRUE(rigid.add(in, out));
    ASSERT_EQ(out.gyr_upper_rad_s, in.gyr_upper_rad_s);
  }
  EXPECT_FALSE(rigid.engaged());
  EXPECT_LT(rigid.high_frequency_share(), 0.01);
  // Wobbling (0.6 rad/s at 10 Hz: about a third of the power): engaged, but not before 2 s of motion.
  WindowLowPass soft = make(rate, 5.5, 0.5, 0.05);
  int engaged_at = -1;
  for (int i = 0; i < 1000 && engaged_at < 0; ++i) {
    WindowSample out;
    soft.add(wobbly(i, rate, 0.6), out);
    if (soft.engaged()) engaged_at = i;
  }
  EXPECT_GE(engaged_at, 240) << "about 2 s of moving samples (measured on every 4th), the filter full";
  EXPECT_LT(engaged_at, 300);
  EXPECT_GT(soft.high_frequency_share(), 0.2);
  // At rest the same share of a tiny signal decides nothing.
  WindowLowPass still = make(rate, 5.5, 0.5, 0.05);
  for (int i = 0; i < 3000; ++i) {
    WindowSample in = wobbly(i, rate, 0.6);
    in.gyr_upper_rad_s *= 0.01;
    in.gyr_fore_rad_s *= 0.01;
    WindowSample out;
    still.add(in, out);
  }
  EXPECT_FALSE(still.engaged());
}

TEST(WindowLowPass, EngagingNeitherRepeatsNorSkipsASample) {
  // The orientation marks the sample (a turn of i mrad): the window must see 0, 1, 2, ... once each.
  WindowLowPass lp = make(100.0, 5.5, 0.5, 0.05);
  int expected = 0;
  int held = 0;
  for (int i = 0; i < 1500; ++i) {
    WindowSample out;
    if (!lp.add(wobbly(i, 100.0, 0.6), out)) {
      ++held;
      continue;
    }
    const double marked = 2.0 * std::atan2(out.q_upper.z(), out.q_upper.w()) / 0.001;
    ASSERT_NEAR(marked, expected, 1e-6) << "output after input " << i;
    ++expected;
  }
  EXPECT_TRUE(lp.engaged());
  EXPECT_EQ(held, 25) << "the delay of 51 taps, once";
  EXPECT_EQ(expected, 1500 - 25);
}

TEST(WindowLowPass, FollowsAnotherHistoryKeepingItsDecision) {
  WindowLowPass decided = make(100.0, 5.5, 0.5, 0.05);
  WindowLowPass other = make(100.0, 5.5, 0.5, std::numeric_limits<double>::infinity());
  WindowSample out;
  for (int i = 0; i < 600; ++i) {
    decided.add(wobbly(i, 100.0, 0.6), out);
    if (i == 400) {
      EXPECT_FALSE(other.engaged()) << "an infinite share never engages by itself";
      other.engage();  // as the tracker does when `decided` engages
    }
    other.add(sample(i + 10000, Vec3(2.0, 0.0, 0.0), Vec3::Zero()), out);
  }
  ASSERT_TRUE(decided.engaged());
  EXPECT_TRUE(other.engaged());
  decided.take_history_from(other);
  EXPECT_TRUE(decided.engaged());
  ASSERT_TRUE(decided.add(sample(10600, Vec3(2.0, 0.0, 0.0), Vec3::Zero()), out));
  EXPECT_NEAR(out.gyr_upper_rad_s.x(), 2.0, 1e-12) << "the other stream's constant rate";
  EXPECT_EQ(out.q_upper.coeffs(), about_z(0.001 * (10600 - 25)).coeffs());
}

}  // namespace
}  // namespace elbowcal
