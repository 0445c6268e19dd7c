// WindowDecimator (core/include/elbowcal/window_decimator.hpp): the axis window's averaged groups at
// high rates. k = 1 passes samples on bit for bit; k > 1 gives the mean rate with the orientation at
// the middle of the group's interval, for a steady rotation; restart() drops a partial group.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "elbowcal/window_decimator.hpp"

namespace elbowcal {
namespace {

Quat about(const Vec3& axis, double angle_rad) { return Quat(Eigen::AngleAxisd(angle_rad, axis.normalized())); }

/// Tick i of a steady rotation at `rate` about `axis` from `start`: the rate, and the orientation at
/// the step's midpoint (t = i + 0.5 steps), as RelativeHeading's window samples are.
WindowSample steady_tick(int i, const Quat& start, const Vec3& axis, double rate_rad_s, double dt_s) {
  WindowSample w;
  w.gyr_upper_rad_s = axis.normalized() * rate_rad_s + Vec3(0.001 * i, 0.0, 0.0);  // varying: the mean matters
  w.gyr_fore_rad_s = -axis.normalized() * rate_rad_s;
  w.q_upper = start * about(axis, rate_rad_s * dt_s * (i + 0.5));
  w.q_fore = Quat(-w.q_upper.coeffs());  // the sign of a quaternion must not matter
  return w;
}

TEST(WindowDecimator, GroupSizeFromTheRate) {
  EXPECT_EQ(window_decimation_for(25.0, 100.0), 1);
  EXPECT_EQ(window_decimation_for(100.0, 100.0), 1);
  EXPECT_EQ(window_decimation_for(125.0, 100.0), 1);
  EXPECT_EQ(window_decimation_for(199.9, 100.0), 1);
  EXPECT_EQ(window_decimation_for(200.0, 100.0), 2);
  EXPECT_EQ(window_decimation_for(250.0, 100.0), 2);
  EXPECT_EQ(window_decimation_for(400.0, 100.0), 4);
  EXPECT_EQ(window_decimation_for(std::nan(""), 100.0), 1);
  EXPECT_EQ(window_decimation_for(400.0, 0.0), 1);
  EXPECT_EQ(window_decimation_for(1e9, 100.0), 64);
}

TEST(WindowDecimator, OneTickGroupsPassEverySampleUnchanged) {
  WindowDecimator d(1);
  const Quat start = about(Vec3(0.2, -0.5, 0.8), 0.7);
  for (int i = 0; i < 20; ++i) {
    const WindowSample in = steady_tick(i, start, Vec3(1.0, 2.0, -0.5), 1.3, 0.01);
    WindowSample out;
    ASSERT_TRUE(d.add(in, out));
    EXPECT_EQ(out.gyr_upper_rad_s, in.gyr_upper_rad_s);
    EXPECT_EQ(out.gyr_fore_rad_s, in.gyr_fore_rad_s);
    EXPECT_EQ(out.q_upper.coeffs(), in.q_upper.coeffs());
    EXPECT_EQ(out.q_fore.coeffs(), in.q_fore.coeffs());
  }
}

TEST(WindowDecimator, AGroupIsTheMeanRateAtTheMiddleOfItsInterval) {
  const double dt = 1.0 / 400.0;
  const Vec3 axis(0.3, -1.0, 0.4);
  const double rate = 2.0;  // rad/s
  const Quat start = about(Vec3(-0.6, 0.1, 0.7), 1.1);
  WindowDecimator d(4);
  std::vector<WindowSample> groups;
  for (int i = 0; i < 40; ++i) {
    WindowSample out;
    if (d.add(steady_tick(i, start, axis, rate, dt), out)) groups.push_back(out);
  }
  ASSERT_EQ(groups.size(), 10u);
  for (int g = 0; g < 10; ++g) {
    // Ticks 4g .. 4g+3 cover t = 4g .. 4g+4 steps; the middle is 4g + 2.
    const Quat middle = start * about(axis, rate * dt * (4.0 * g + 2.0));
    EXPECT_LT(groups[g].q_upper.angularDistance(middle), 1e-7) << g;
    EXPECT_LT(groups[g].q_fore.angularDistance(middle), 1e-7) << g;
    const Vec3 mean_rate = axis.normalized() * rate + Vec3(0.001 * (4.0 * g + 1.5), 0.0, 0.0);
    EXPECT_LT((groups[g].gyr_upper_rad_s - mean_rate).norm(), 1e-12) << g;
  }
}

TEST(WindowDecimator, RestartDropsAPartialGroup) {
  const Quat start = Quat::Identity();
  WindowDecimator d(4);
  WindowSample out;
  for (int i = 0; i < 3; ++i) EXPECT_FALSE(d.add(steady_tick(i, start, Vec3::UnitZ(), 1.0, 0.0025), out));
  d.restart();
  for (int i = 10; i < 13; ++i) EXPECT_FALSE(d.add(steady_tick(i, start, Vec3::UnitZ(), 1.0, 0.0025), out));
  ASSERT_TRUE(d.add(steady_tick(13, start, Vec3::UnitZ(), 1.0, 0.0025), out));
  // Only ticks 10..13: the middle at t = 12 steps, the mean x-rate 0.001 * 11.5.
  EXPECT_LT(out.q_upper.angularDistance(about(Vec3::UnitZ(), 1.0 * 0.0025 * 12.0)), 1e-7);
  EXPECT_NEAR(out.gyr_upper_rad_s.x(), 0.001 * 11.5, 1e-12);
}

}  // namespace
}  // namespace elbowcal
