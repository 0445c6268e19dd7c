// The accelerometer start-up running into the motion (OrientationFilterParams::
// end_startup_at_rest_end): the forearm filter's tilt against the simulator's truth at double
// speed on a 3 s still pose (6D seed 4, the case docs/accuracy.md names).
#include "elbowcal/orientation_filter.hpp"
#include "elbowcal/sim/arm_simulator.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

using namespace elbowcal;

namespace {

// Largest forearm tilt error [deg] from 0.5 s to 3.5 s after motion onset; the filter's
// orientation is taken at its step midpoint (the instant its gyro sample describes).
double worst_early_tilt_deg(bool end_startup_at_rest_end) {
  sim::SimParams p;
  p.seed = 4;
  p.duration_s = 8.0;
  p.mag_enabled = false;
  p.motion.speed = 2.0;
  sim::ArmSimulator sim(p);
  OrientationFilterParams fp;
  fp.end_startup_at_rest_end = end_startup_at_rest_end;
  OrientationFilter<double> filter(fp, 0.01);
  sim::SimSample s;
  Quat previous = Quat::Identity();
  bool have_previous = false;
  double onset = -1.0;
  double worst = 0.0;
  while (sim.next(s)) {
    filter.update(s.imu.fore.gyr_rad_s, s.imu.fore.acc_m_s2);
    Quat q = filter.orientation();
    Quat a = have_previous ? previous : q;
    if (a.dot(q) < 0.0) a.coeffs() *= -1.0;
    Quat mid;
    mid.coeffs() = a.coeffs() + q.coeffs();
    mid.normalize();
    previous = q;
    have_previous = true;
    if (onset < 0.0 && !s.truth.resting) onset = s.imu.t_s;
    if (onset < 0.0 || s.imu.t_s < onset + 0.5 || s.imu.t_s > onset + 3.5) continue;
    const Vec3 up_filter = mid.conjugate() * Vec3::UnitZ();
    const Vec3 up_true = s.truth.fore.orientation.conjugate() * Vec3::UnitZ();
    worst = std::max(worst, std::atan2(up_filter.cross(up_true).norm(), up_filter.dot(up_true)) / kRadPerDeg);
  }
  return worst;
}

}  // namespace

TEST(FilterStartupMotion, StartUpRunningIntoTheMotionTiltsTheForearm) {
  EXPECT_GT(worst_early_tilt_deg(false), 1.5);
}

TEST(FilterStartupMotion, EndingTheStartUpAtTheRestsEndKeepsTheTilt) {
  EXPECT_LT(worst_early_tilt_deg(true), 1.0);
}
