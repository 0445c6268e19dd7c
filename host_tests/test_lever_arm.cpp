// Tests of the lever-arm compensator (elbowcal/lever_arm.hpp) on a synthetic sensor turning about
// a fixed centre: the fitted lever arm and the compensated accelerometer against the truth.
#include "elbowcal/lever_arm.hpp"

#include <gtest/gtest.h>

#include <cmath>

using namespace elbowcal;

namespace {

// Rate in the sensor frame and its derivative: two-axis multi-sine at elbow-like frequencies.
Vec3 rate_at(double t) {
  return Vec3(3.0 * std::sin(2.0 * M_PI * 1.1 * t), 2.0 * std::sin(2.0 * M_PI * 0.7 * t + 0.4),
              0.5 * std::sin(2.0 * M_PI * 0.3 * t));
}
Vec3 rate_derivative_at(double t) {
  return Vec3(3.0 * 2.0 * M_PI * 1.1 * std::cos(2.0 * M_PI * 1.1 * t),
              2.0 * 2.0 * M_PI * 0.7 * std::cos(2.0 * M_PI * 0.7 * t + 0.4),
              0.5 * 2.0 * M_PI * 0.3 * std::cos(2.0 * M_PI * 0.3 * t));
}
Mat3 cross(const Vec3& v) {
  Mat3 m;
  m << 0.0, -v.z(), v.y(), v.z(), 0.0, -v.x(), -v.y(), v.x(), 0.0;
  return m;
}

}  // namespace

TEST(LeverArm, FitsTheLeverArmAndRemovesTheRotationsAcceleration) {
  const double dt = 0.01;
  const Vec3 lever(0.03, 0.19, -0.04);  // centre -> sensor, sensor frame [m]
  LeverArmCompensator comp(LeverArmParams{}, dt);
  Quat q = Quat::Identity();  // sensor -> world; the centre is at rest
  double worst_late = 0.0;
  double raw_late = 0.0;
  for (int i = 0; i < 2000; ++i) {
    const double t = i * dt;
    const Vec3 w = rate_at(t);
    const Vec3 up = q.conjugate() * Vec3::UnitZ();
    const Vec3 gravity = kGravity_m_s2 * up;
    const Vec3 acc = gravity + cross(w) * cross(w) * lever + cross(rate_derivative_at(t)) * lever;
    const Vec3 out = comp.compensate(w, acc, up);
    if (t > 10.0) {
      worst_late = std::max(worst_late, (out - gravity).norm());
      raw_late = std::max(raw_late, (acc - gravity).norm());
    }
    // Exact enough for the test: integrate with the midpoint rate over the step.
    const Vec3 wm = rate_at(t + 0.5 * dt) * dt;
    q = (q * Quat(Eigen::AngleAxisd(wm.norm(), wm.normalized()))).normalized();
  }
  EXPECT_LT((comp.lever_m() - lever).norm(), 0.005);
  EXPECT_GT(raw_late, 2.0);
  // What is left is the backward difference's lag in dw/dt (|d2w/dt2| dt / 2 |o|).
  EXPECT_LT(worst_late, 0.1 * raw_late);
}

TEST(LeverArm, AtRestAndWhenDisabledTheSampleIsUnchanged) {
  LeverArmCompensator comp(LeverArmParams{}, 0.01);
  const Vec3 up = Vec3(0.1, -0.2, 0.97).normalized();
  const Vec3 acc = kGravity_m_s2 * up + Vec3(0.01, 0.0, -0.02);
  for (int i = 0; i < 300; ++i) {
    const Vec3 out = comp.compensate(Vec3::Zero(), acc, up);
    EXPECT_EQ(out, acc);
  }
  EXPECT_EQ(comp.lever_m(), Vec3::Zero());
  LeverArmParams off;
  off.enabled = false;
  LeverArmCompensator disabled(off, 0.01);
  EXPECT_EQ(disabled.compensate(Vec3(3.0, 1.0, 0.0), acc, up), acc);
}

TEST(LeverArm, TheEstimateIsClippedToTheMaximumLeverArm) {
  LeverArmParams p;
  p.max_lever_m = 0.1;
  LeverArmCompensator comp(p, 0.01);
  const Vec3 lever(0.0, 0.5, 0.0);
  for (int i = 0; i < 500; ++i) {
    const double t = i * 0.01;
    const Vec3 w = rate_at(t);
    const Vec3 acc = kGravity_m_s2 * Vec3::UnitZ() + cross(w) * cross(w) * lever + cross(rate_derivative_at(t)) * lever;
    comp.compensate(w, acc, Vec3::UnitZ());
  }
  EXPECT_LE(comp.lever_m().norm(), 0.1 + 1e-12);
}
